//! REPORT.md: every plot, and each of our results beside the paper's, with what agrees and what does not.
//! Which way each comparison goes is decided by the numbers (each comparing sentence has its variants, one
//! chosen per result); the explanations around them are fixed text. Writes into a String cannot fail,
//! so their `fmt::Result`s are dropped with `.ok()`.

use placelib::Rule;
use placestudy::{CurvePoint, HistoryRow, Knowledge};
use std::fmt::Write;

/// The paper's Table 2 (accuracy, standard error).
pub const PAPER_TABLE2: [(&str, Knowledge, Rule, f64, f64); 12] = [
    ("four-rooms", Knowledge::None, Rule::Averaging, 0.611, 0.003),
    ("four-rooms", Knowledge::None, Rule::BestMatch, 0.878, 0.001),
    ("four-rooms-closed", Knowledge::None, Rule::Averaging, 0.908, 0.000),
    ("four-rooms-closed", Knowledge::None, Rule::BestMatch, 0.908, 0.000),
    ("four-rooms", Knowledge::Probabilistic, Rule::Averaging, 0.550, 0.002),
    ("four-rooms", Knowledge::Probabilistic, Rule::BestMatch, 0.558, 0.007),
    ("four-rooms-closed", Knowledge::Probabilistic, Rule::Averaging, 0.553, 0.004),
    ("four-rooms-closed", Knowledge::Probabilistic, Rule::BestMatch, 0.608, 0.004),
    ("four-rooms", Knowledge::Certain, Rule::Averaging, 0.847, 0.001),
    ("four-rooms", Knowledge::Certain, Rule::BestMatch, 0.969, 0.000),
    ("four-rooms-closed", Knowledge::Certain, Rule::Averaging, 1.000, 0.000),
    ("four-rooms-closed", Knowledge::Certain, Rule::BestMatch, 0.969, 0.000),
];

/// The paper's Table 2 as text for the JSON.
pub const PAPER_TABLE2_JSON: &str = "none: open averaging 0.611, open best 0.878, closed averaging 0.908, closed best 0.908; \
probabilistic: 0.550, 0.558, 0.553, 0.608; certain: 0.847, 0.969, 1.000, 0.969; start-only: between probabilistic and certain";

fn pct(v: f64) -> String {
    format!("{:.1}%", 100.0 * v)
}

fn verdict(ours: f64, paper: f64, tol: f64) -> &'static str {
    if (ours - paper).abs() <= tol {
        "agrees"
    } else if ours > paper {
        "is higher"
    } else {
        "is lower"
    }
}

pub fn learning(curves: &[Vec<CurvePoint>], places: &[String], conf: &[Vec<f64>], loo: &[f64]) -> String {
    let mut s = String::from("## 1. Learning curve (office, one-position, error 0.15)\n\n![learning curve](learning-curve.png)\n\n");
    s.push_str("| grid set | after 1 | after 2 | after 6 | after 12 | after 33 (95% interval) | leave-one-out (35) |\n| --- | --- | --- | --- | --- | --- | --- |\n");
    let get = |c: &[CurvePoint], k: usize| c.iter().find(|p| p.train == k).map_or(f64::NAN, |p| p.accuracy);
    for (i, c) in curves.iter().enumerate() {
        let l = c.last();
        writeln!(
            s,
            "| {i} | {} | {} | {} | {} | {} ({} to {}) | {} |",
            pct(get(c, 1)),
            pct(get(c, 2)),
            pct(get(c, 6)),
            pct(get(c, 12)),
            pct(l.map_or(f64::NAN, |p| p.accuracy)),
            pct(l.map_or(f64::NAN, |p| p.ci95[0])),
            pct(l.map_or(f64::NAN, |p| p.ci95[1])),
            pct(loo.get(i).copied().unwrap_or(f64::NAN))
        )
        .ok();
    }
    let finals: Vec<f64> = curves.iter().filter_map(|c| c.last().map(|p| p.accuracy)).collect();
    let mean = finals.iter().sum::<f64>() / finals.len().max(1) as f64;
    let (lo, hi) = finals.iter().fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    writeln!(
        s,
        "\nAfter 33 stored grids we reach {} on average over {} grid set(s) (range {} to {}); the paper reports 87%, so ours {}. \
Learning is gradual, as in the paper: one grid per place is far from enough. The spread between grid sets (different \
sampled positions) is larger than the confidence interval of any one set, which is why we report several sets.\n",
        pct(mean),
        finals.len(),
        pct(lo),
        pct(hi),
        verdict(mean, 0.87, 0.05)
    ).ok();
    s.push_str("Leave-one-out confusion matrix after 35 training grids (rows true, columns predicted; averaged over grid sets), beside the paper's Table 1 which found the simulated matrix mostly diagonal with a few confusions:\n\n");
    writeln!(s, "| | {} |", places.iter().map(|p| format!("({p})")).collect::<Vec<_>>().join(" | ")).ok();
    writeln!(s, "| --- |{}", " --- |".repeat(places.len())).ok();
    for (i, row) in conf.iter().enumerate() {
        writeln!(
            s,
            "| ({}) | {} |",
            places[i],
            row.iter().map(|v| format!("{v:.2}")).collect::<Vec<_>>().join(" | ")
        )
        .ok();
    }
    // The largest confusions, named.
    let mut off: Vec<(f64, usize, usize)> = conf
        .iter()
        .enumerate()
        .flat_map(|(i, r)| r.iter().enumerate().filter(move |(j, _)| *j != i).map(move |(j, v)| (*v, i, j)))
        .collect();
    off.sort_by(|a, b| b.0.total_cmp(&a.0));
    let named: Vec<String> = off
        .iter()
        .take(3)
        .filter(|x| x.0 > 0.0)
        .map(|(v, i, j)| format!("({}) taken for ({}) {:.0}% of the time", places[*i], places[*j], 100.0 * v))
        .collect();
    writeln!(
        s,
        "\nOur largest confusions: {}. The paper's physical-robot Table 1 confuses (e) with (a) and (c), and (d) with (c).\n",
        if named.is_empty() { "none".into() } else { named.join("; ") }
    ).ok();
    s.push_str("![localisation error](localisation.png)\n\nThe localisation error is the distance between the position the winning registration gives the robot in the stored grid's frame and the true one, over correct recognitions. The paper says only that localisation improved with training; ours shrinks as more grids of each place are stored, since a closer stored viewpoint becomes available.\n\n");
    s
}

pub fn noise(rows: &[(&str, f64, f64, f64, f64, f64)]) -> String {
    let mut s = String::from("## 2. Sensor noise and sensing strategy (Figures 4 and 5a)\n\n![one-position](noise-one-position.png)\n![two-position](noise-two-position.png)\n![line](noise-line.png)\n\n");
    s.push_str(
        "| strategy | error | after 5 | after 15 | after 33 (se) |\n| --- | --- | --- | --- | --- |\n",
    );
    for (st, e, a5, a15, a33, se) in rows {
        writeln!(s, "| {st} | {e:.2} | {} | {} | {} ({:.1}) |", pct(*a5), pct(*a15), pct(*a33), 100.0 * se)
            .ok();
    }
    let get = |st: &str, e: f64| rows.iter().find(|r| r.0 == st && (r.1 - e).abs() < 1e-9).map(|r| r.4);
    let mut claims = Vec::new();
    if let (Some(a), Some(b)) = (get("one-position", 0.0), get("one-position", 0.45)) {
        claims.push(format!(
            "one-position: error 0.45 gives {} after 33 against {} without noise, so noise {} the asymptote (the paper: noise lowers it)",
            pct(b),
            pct(a),
            if b < a - 0.02 { "lowers" } else { "does not lower" }
        ));
    }
    let mean = |st: &str| {
        let v: Vec<f64> = rows.iter().filter(|r| r.0 == st).map(|r| r.3).collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    let (m1, m2, ml) = (mean("one-position"), mean("two-position"), mean("line"));
    claims.push(format!(
        "averaged over noise levels after 15 grids: one-position {}, two-position {}, line {}; the paper expects two-position best, line close to it and above one-position: ours {}",
        pct(m1),
        pct(m2),
        pct(ml),
        if m2 >= m1 && ml >= m1 { "agrees" } else { "does not agree" }
    ));
    if let (Some(a), Some(b)) = (get("one-position", 0.0), get("one-position", 0.15)) {
        if a < b {
            claims.push(format!(
                "as the prototype warned, noise-free grids ({}) score below error 0.15 ({}) with the one-position strategy: crisp one-cell arcs miss each other under sub-cell offsets, while noise widens them. The paper expected noise-free to be best; we report what we see",
                pct(a),
                pct(b)
            ));
        }
    }
    for c in claims {
        writeln!(s, "- {c}.").ok();
    }
    s.push('\n');
    s
}

pub fn metric(rows: &[(&str, &str, f64, f64)]) -> String {
    let mut s = String::from(
        "## 3. Similarity metric: LPS against Moravec-Blackwell (Figure 5b)\n\n![metrics](metric.png)\n\n",
    );
    s.push_str("| storage | LPS after 33 | MB after 33 |\n| --- | --- | --- |\n");
    let mut storages: Vec<&str> = rows.iter().map(|r| r.0).collect();
    storages.dedup();
    let mut gaps = Vec::new();
    for st in &storages {
        let get = |m: &str| rows.iter().find(|r| r.0 == *st && r.1 == m).map_or(f64::NAN, |r| r.2);
        let (l, m) = (get("lps"), get("mb"));
        writeln!(s, "| {st} | {} | {} |", pct(l), pct(m)).ok();
        gaps.push((*st, l, m));
    }
    s.push_str("\nThe paper has 87% for LPS and 39% for MB. ");
    for (st, l, m) in &gaps {
        write!(
            s,
            "With {st}, {} ",
            if l - m > 0.2 {
                format!("the paper's gap appears (LPS {} vs MB {}).", pct(*l), pct(*m))
            } else if m >= l {
                format!("MB matches or beats LPS ({} vs {}): no gap.", pct(*m), pct(*l))
            } else {
                format!(
                    "LPS leads by {:.0} points ({} vs {}), less than the paper's 48.",
                    100.0 * (l - m),
                    pct(*l),
                    pct(*m)
                )
            }
        )
        .ok();
    }
    s.push_str("\n\nMB's F is minus infinity when two certain cells disagree. With clamped log-odds no cell is certain, and MB behaves like a soft LPS. ");
    let any_gap = gaps.iter().any(|(_, l, m)| l - m > 0.2);
    let saturated = gaps.iter().find(|(st, _, _)| st.contains("8-bit"));
    match (any_gap, saturated) {
        (true, _) => s.push_str("The gap appears where cells saturate: one confident conflict then sinks a whole alignment, and MB can only prefer conflict-free ones, as the paper's 39% suggests its grids did.\n\n"),
        (false, Some((_, l, m))) => {
            write!(s, "Even with unclamped evidence stored in 8 bits, where cells reach exactly 0 and 1, our MB ({}) does not fall below LPS ({}): saturation alone does not explain the paper's 39%, and we do not reproduce its gap. What else differed in the paper's grids (its sensor model, resolution, or how unknown cells were stored) the paper does not say.\n\n", pct(*m), pct(*l)).ok();
        }
        (false, None) => s.push_str("We do not reproduce the paper's gap under these storage conditions.\n\n"),
    }
    s
}

/// Per strategy: (places, training size to 90%, to 70%).
pub type Scaling<'a> = [(&'a str, Vec<(usize, Option<f64>, Option<f64>)>)];

pub fn places(scaling: &Scaling<'_>) -> String {
    let mut s = String::from(
        "## 4. Number of places (Figure 6)\n\n![places](places.png)\n![scaling](scaling.png)\n\n",
    );
    s.push_str("Training grids needed to reach 90%, and in brackets 70% (interpolated; `-` where the averaged curve never reaches it), every subset of k places, one test grid per run. The paper used 90%; we add 70% because our curves rarely reach 90%:\n\n| strategy |");
    let ks: Vec<usize> = scaling.first().map(|(_, p)| p.iter().map(|x| x.0).collect()).unwrap_or_default();
    for k in &ks {
        write!(s, " {k} places |").ok();
    }
    writeln!(s, "\n| --- |{}", " --- |".repeat(ks.len())).ok();
    for (st, pts) in scaling {
        write!(s, "| {st} |").ok();
        for (_, c, c70) in pts {
            let f = |c: &Option<f64>| c.map_or("-".to_string(), |v| format!("{v:.1}"));
            write!(s, " {} ({}) |", f(c), f(c70)).ok();
        }
        s.push('\n');
    }
    for (st, pts) in scaling {
        let (level, v): (&str, Vec<(f64, f64)>) = {
            let v90: Vec<(f64, f64)> = pts.iter().filter_map(|(k, c, _)| c.map(|c| (*k as f64, c))).collect();
            if v90.len() >= 3 {
                ("90%", v90)
            } else {
                ("70%", pts.iter().filter_map(|(k, _, c)| c.map(|c| (*k as f64, c))).collect())
            }
        };
        if v.len() >= 3 {
            let per: Vec<f64> = v.iter().map(|(k, c)| c / k).collect();
            let (lo, hi) = per.iter().fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
            writeln!(
                s,
                "- {st} (to {level}): {:.1} to {:.1} training grids per place across k, {} with the paper's roughly fixed number of cases per place.",
                lo,
                hi,
                if hi <= 2.0 * lo { "consistent" } else { "less consistent" }
            ).ok();
        } else {
            writeln!(s, "- {st}: the curves reach 70% for fewer than three values of k, too few to judge the scaling.").ok();
        }
    }
    s.push('\n');
    s
}

pub fn history(tables: &[(&str, Vec<HistoryRow>)]) -> String {
    let mut s = String::from("## 5. History: knowledge of the previous place (Table 2)\n\nOurs (standard error over fold x path pairs) beside the paper's:\n\n");
    s.push_str("| previous place | world | averaging | paper | best match | paper |\n| --- | --- | --- | --- | --- | --- |\n");
    let paper = |w: &str, k: Knowledge, r: Rule| {
        PAPER_TABLE2.iter().find(|x| x.0 == w && x.1 == k && x.2 == r).map(|x| x.3)
    };
    let mut notes = Vec::new();
    for k in Knowledge::ALL {
        for (w, rows) in tables {
            let get = |r: Rule| rows.iter().find(|x| x.knowledge == k && x.rule == r);
            let (a, b) = (get(Rule::Averaging), get(Rule::BestMatch));
            let fmt =
                |x: Option<&HistoryRow>| x.map_or("-".into(), |x| format!("{:.3} ({:.3})", x.accuracy, x.se));
            let pf = |r: Rule| paper(w, k, r).map_or("-".into(), |v| format!("{v:.3}"));
            writeln!(
                s,
                "| {k:?} | {w} | {} | {} | {} | {} |",
                fmt(a),
                pf(Rule::Averaging),
                fmt(b),
                pf(Rule::BestMatch)
            )
            .ok();
        }
    }
    for (w, rows) in tables {
        let get = |k: Knowledge, r: Rule| {
            rows.iter().find(|x| x.knowledge == k && x.rule == r).map_or(f64::NAN, |x| x.accuracy)
        };
        for r in [Rule::BestMatch, Rule::Averaging] {
            let (none, prob, cert) =
                (get(Knowledge::None, r), get(Knowledge::Probabilistic, r), get(Knowledge::Certain, r));
            notes.push(format!(
                "{w}, {r:?}: probabilistic history {} accuracy ({:.3} against {:.3} without), certain knowledge {} it ({:.3}); the paper found probabilistic history hurts and certain knowledge helps",
                if prob < none - 0.01 { "lowers" } else if prob > none + 0.01 { "raises" } else { "leaves" },
                prob,
                none,
                if cert > none + 0.01 { "raises" } else { "does not raise" },
                cert
            ));
        }
    }
    s.push('\n');
    for n in notes {
        writeln!(s, "- {n}.").ok();
    }
    s.push_str("\nThe last two rows are ours, not the paper's: the HMM forward filter with a likelihood calibrated on leave-one-out matches among the fold's stored grids (transitions from the doors, no staying), and the same filter with the robot's odometry between the test cases (5 cm + 5% drift, 2 degrees of heading drift) compared with where the registrations put it (section 7 explains both).\n");
    s.push_str("\nWith B and D indistinguishable and A, C visited twice as often, sensing alone predicts about 83%; the paper's 91% in the closed world means its B and D grids still differed (it blames specular reflection).\n\n");
    s
}

pub fn sensitivity(rows: &[(String, f64, f64, f64)]) -> String {
    let mut s = String::from("## 6. The parameters we chose, and how the results move with them\n\nThe paper does not give its simulator's internals or its sensor model; we chose physically meaningful values (the defaults above). Here each is moved alone, office world, one-position, error 0.15, grid set 0, LPS:\n\n| variant | after 6 | after 33 (se) | change after 33 |\n| --- | --- | --- | --- |\n");
    let base = rows.first().map_or(f64::NAN, |r| r.2);
    for (name, a6, a33, se) in rows {
        writeln!(
            s,
            "| {name} | {} | {} ({:.1}) | {:+.1} points |",
            pct(*a6),
            pct(*a33),
            100.0 * se,
            100.0 * (a33 - base)
        )
        .ok();
    }
    let mut moved: Vec<&(String, f64, f64, f64)> = rows.iter().skip(1).collect();
    moved.sort_by(|a, b| (b.2 - base).abs().total_cmp(&(a.2 - base).abs()));
    if let Some(m) = moved.first() {
        writeln!(
            s,
            "\nThe largest change comes from {} ({:+.1} points). Differences of a few points are within the spread between grid sets seen in section 1.\n",
            m.0,
            100.0 * (m.2 - base)
        ).ok();
    }
    s
}

/// The report: a preamble, then `sections`. `paper` says whether the paper's own experiments (its office)
/// are among them; `grids_per_place` is the grids simulated per place of a grid set.
pub fn document(
    sections: &[String],
    seed: u64,
    runs: usize,
    quick: bool,
    grids_per_place: usize,
    paper: bool,
) -> String {
    let mut s = String::from(if paper {
        "# placelearn: the paper's experiments reproduced\n\n"
    } else {
        "# placelearn: experiments after the paper's\n\n"
    });
    writeln!(
        s,
        "Langley, Pfleger and Sahami, \"Lazy Acquisition of Place Knowledge\", on our simulator. Seed {seed}, {runs} runs per condition{}. \
{grids_per_place} grids per place in a grid set (unless a section says otherwise); every grid lives in its own case's start frame and every shift is searched, so a grid's position cannot give its place away. \
Numbers in `results.json` and the CSV files; the same seed gives byte-identical results whatever the thread count.\n",
        if quick { " (quick mode: fewer runs, grid sets and conditions)" } else { "" }
    ).ok();
    if paper {
        s.push_str("Chosen parameters (documented in the code): office 24 x 16 m with six places; 16 sonars, 13 rays per cone, nearest echo, specular at a grazing angle of 30 degrees or less; Elfes/Moravec cone model, occupied 0.7, free 0.4, 0.1 m cells, log-odds clamped to [-2, 3.5]; LPS thresholds 1/3 and 2/3. The metric section shows how the MB result moves with clamping and storage precision.\n\n");
    } else {
        s.push_str("The world, simulator, sensor models and grid parameters of this run are in `results.json` (`building`, `simulator`, `grid`).\n\n");
    }
    for sec in sections {
        s.push_str(sec);
    }
    s
}
