//! The library's recognition and the experiments' replay of a score matrix decide alike, on every case:
//! random small grid sets (ternary cells, so that equal scores and equal overlaps are common), random
//! stored subsets in random orders, both rules.

use evgrid::{EvidenceGrid, GridGeometry};
use placelib::{PlaceLibrary, RecognizeConfig, Rule};
use placestudy::{predict, score_matrix};
use proptest::prelude::*;

fn grid(rows: usize, cols: usize, cells: &[u8]) -> EvidenceGrid {
    let p: Vec<f64> = cells.iter().map(|&c| [0.1, 0.5, 0.9][usize::from(c % 3)]).collect();
    let g = GridGeometry { rows, cols, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
    EvidenceGrid::from_probabilities(g, &p).unwrap_or_else(|e| panic!("{e}"))
}

fn grid_strategy() -> impl Strategy<Value = EvidenceGrid> {
    (1usize..5, 1usize..5).prop_flat_map(|(r, c)| {
        prop::collection::vec(any::<u8>(), r * c).prop_map(move |cells| grid(r, c, &cells))
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(150))]

    #[test]
    fn library_and_replay_agree(
        grids in prop::collection::vec((grid_strategy(), 0usize..3), 2..9),
        order in any::<prop::sample::Index>(),
        keep in 1usize..9,
        averaging in any::<bool>(),
    ) {
        let rule = if averaging { Rule::Averaging } else { Rule::BestMatch };
        let places: Vec<String> = ["p", "q", "r"].iter().map(|s| s.to_string()).collect();
        let (gs, labels): (Vec<EvidenceGrid>, Vec<usize>) = grids.into_iter().unzip();
        let cfg = RecognizeConfig { rule, ..RecognizeConfig::default() };
        let m = score_matrix(&gs, &labels, &places, None, &cfg, &|| {}).unwrap_or_else(|e| panic!("{e}"));
        let n = gs.len();
        // A rotation of the grids as the storage order, the first `keep` of the rest stored.
        let start = order.index(n);
        for q in 0..n {
            let stored: Vec<usize> =
                (0..n).map(|k| (start + k) % n).filter(|&j| j != q).take(keep).collect();
            let mut lib = PlaceLibrary::new();
            for &j in &stored {
                lib.insert(&places[labels[j]], gs[j].clone(), Default::default()).unwrap_or_else(|e| panic!("{e}"));
            }
            let r = lib.recognize(&gs[q], &cfg).unwrap_or_else(|e| panic!("{e}"));
            let replayed = predict(&m, q, &stored, rule).map(|p| places[p].clone());
            prop_assert_eq!(Some(r.place.clone()), replayed, "query {} stored {:?}", q, stored);
        }
    }
}
