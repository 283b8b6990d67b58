//! The recognition rules' one decision: from the matches of a query against stored grids to place
//! probabilities, each place's best match, and the places ranked. [`crate::PlaceLibrary::recognize`] and
//! the experiments' replays of score matrices both feed a [`Tally`], so they decide alike.
//!
//! Scores to probabilities: match scores can be negative (LPS) or minus infinity (MB), so a grid's
//! *support* is `max(score, 0)`. Best match (the paper's section 2.2): a place's weight is the largest
//! support of its grids; averaging (section 4.1): the sum of its grids' supports. Probabilities are the
//! weights normalised over the places that have a match; when every weight is 0 they are uniform over
//! those places.
//!
//! Ties: a place's best match is its highest score, then the larger overlap, then the one stored first.
//! Places rank by weight, then by their best match's score, then its overlap, then the place whose best
//! match was stored first. Under best match this predicts the place of the single best stored grid
//! (highest score, larger overlap, stored first).

use serde::{Deserialize, Serialize};

/// How scores become a decision.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Rule {
    /// The place of the best-matching grid.
    #[default]
    BestMatch,
    /// The place whose grids' summed support is largest.
    Averaging,
}

/// One stored grid's match against the query, as a rule sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    /// Place index of the stored grid.
    pub place: usize,
    /// Match score.
    pub score: f64,
    /// Overlapping cells at the best shift.
    pub overlap: u64,
}

/// A place's best match so far: its position in the order matches were added, and the match.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BestMatch {
    /// How many matches were added before this one.
    pub index: usize,
    /// The match.
    pub matched: Match,
}

impl BestMatch {
    /// Whether `self` ranks before `other` by score, then overlap, then storage order.
    pub(crate) fn beats(&self, other: &BestMatch) -> bool {
        let (a, b) = (&self.matched, &other.matched);
        if a.score != b.score {
            return a.score > b.score;
        }
        if a.overlap != b.overlap {
            return a.overlap > b.overlap;
        }
        self.index < other.index
    }
}

/// The state of a decision as matches arrive in storage order.
///
/// ```
/// use placelib::{Match, Rule, Tally};
///
/// let mut t = Tally::new(2, Rule::BestMatch);
/// t.add(Match { place: 0, score: 4.0, overlap: 10 });
/// t.add(Match { place: 1, score: 4.0, overlap: 12 });
/// // Equal scores: the larger overlap wins.
/// assert_eq!(t.predicted(), Some(1));
/// assert_eq!(t.probabilities(), vec![0.5, 0.5]);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Tally {
    rule: Rule,
    weight: Vec<f64>,
    best: Vec<Option<BestMatch>>,
    added: usize,
}

impl Tally {
    /// No match yet, over `places` places.
    pub fn new(places: usize, rule: Rule) -> Self {
        Self { rule, weight: vec![0.0; places], best: vec![None; places], added: 0 }
    }

    /// Adds the next stored grid's match. A place index out of range is a caller's bug.
    pub fn add(&mut self, m: Match) {
        let support = if m.score > 0.0 { m.score } else { 0.0 };
        let p = m.place;
        match self.rule {
            Rule::BestMatch => self.weight[p] = self.weight[p].max(support),
            Rule::Averaging => self.weight[p] += support,
        }
        let candidate = BestMatch { index: self.added, matched: m };
        if self.best[p].is_none_or(|b| candidate.beats(&b)) {
            self.best[p] = Some(candidate);
        }
        self.added += 1;
    }

    /// Each place's best match (`None` for a place without matches).
    pub fn best(&self) -> &[Option<BestMatch>] {
        &self.best
    }

    /// Whether place `a` ranks before place `b` (both with matches).
    fn ranks_before(&self, a: usize, b: usize) -> bool {
        if self.weight[a] != self.weight[b] {
            return self.weight[a] > self.weight[b];
        }
        match (self.best[a], self.best[b]) {
            (Some(x), Some(y)) => x.beats(&y),
            (Some(_), None) => true,
            _ => false,
        }
    }

    /// The predicted place: the first of [`Tally::ranked`], found in one pass.
    pub fn predicted(&self) -> Option<usize> {
        let mut top: Option<usize> = None;
        for p in (0..self.best.len()).filter(|&p| self.best[p].is_some()) {
            if top.is_none_or(|t| self.ranks_before(p, t)) {
                top = Some(p);
            }
        }
        top
    }

    /// The places with matches, predicted first.
    pub fn ranked(&self) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.best.len()).filter(|&p| self.best[p].is_some()).collect();
        order.sort_by(|&a, &b| {
            if self.ranks_before(a, b) {
                std::cmp::Ordering::Less
            } else if self.ranks_before(b, a) {
                std::cmp::Ordering::Greater
            } else {
                std::cmp::Ordering::Equal
            }
        });
        order
    }

    /// Per place, its probability under the rule (0 for a place without matches).
    pub fn probabilities(&self) -> Vec<f64> {
        let present = self.best.iter().filter(|b| b.is_some()).count();
        let total: f64 = self.weight.iter().sum();
        self.weight
            .iter()
            .zip(&self.best)
            .map(|(&w, b)| {
                if b.is_none() {
                    0.0
                } else if total > 0.0 {
                    w / total
                } else {
                    1.0 / present as f64
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tally(rule: Rule, matches: &[(usize, f64, u64)]) -> Tally {
        let mut t = Tally::new(3, rule);
        for &(place, score, overlap) in matches {
            t.add(Match { place, score, overlap });
        }
        t
    }

    #[test]
    fn best_match_by_hand() {
        let t = tally(Rule::BestMatch, &[(0, 3.0, 5), (1, 6.0, 5), (0, -2.0, 9), (2, 6.0, 5)]);
        // Places 1 and 2 tie on score and overlap: 1's best was stored first.
        assert_eq!(t.ranked(), vec![1, 2, 0]);
        assert_eq!(t.predicted(), Some(1));
        assert_eq!(t.probabilities(), vec![0.2, 0.4, 0.4]);
        assert_eq!(t.best()[0].map(|b| b.index), Some(0));
    }

    #[test]
    fn averaging_by_hand() {
        let t = tally(Rule::Averaging, &[(0, 3.0, 5), (1, 5.0, 5), (0, 3.0, 9), (2, -1.0, 5)]);
        assert_eq!(t.ranked(), vec![0, 1, 2]);
        assert_eq!(t.probabilities(), vec![6.0 / 11.0, 5.0 / 11.0, 0.0]);
        // Place 0's best is the later grid: equal score, larger overlap.
        assert_eq!(t.best()[0].map(|b| b.index), Some(2));
    }

    #[test]
    fn no_support_is_uniform_over_present_places_and_ranked_by_score() {
        let t = tally(Rule::BestMatch, &[(2, -1.0, 5), (0, -3.0, 5), (2, f64::NEG_INFINITY, 1)]);
        assert_eq!(t.probabilities(), vec![0.5, 0.0, 0.5]);
        assert_eq!(t.ranked(), vec![2, 0]);
        assert_eq!(Tally::new(2, Rule::Averaging).predicted(), None);
    }
}
