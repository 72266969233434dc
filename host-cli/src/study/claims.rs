//! The paper's claims that compare cells or the two RND methods, each on paired per-seed
//! differences of the final victim win rate that the claim says are below zero:
//! - `cuda2 < rnd`: CuDA2's shaping beats the raw RND bonus, per cell and recipe;
//! - more traitors hurt more: `win((V+N')m) < win((V+N)m)` for the next larger N' of a map;
//! - 6m is hit harder than 8m except with one traitor: per N, the victims' drop (their win
//!   rate alone minus beside the traitors) on 6m exceeds the drop on 8m for N >= 2, and the
//!   reverse for N = 1.
//!
//! A scripted method's one evaluation stands for every seed, as in the per-cell ordering.

use std::collections::BTreeSet;

use serde::{Deserialize, Serialize};

use super::plan::arm_name;
use super::summary::{cell_name, Groups, Key, Verdict};
use crate::train::contract::Algo;
use crate::traitors::metrics::TraitorRow;
use crate::traitors::Method;

/// One claim with the differences it rests on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CrossClaim {
    /// The claim as a sentence says it, e.g. `(6+2)m-vs-6m < (6+1)m-vs-6m`.
    pub claim: String,
    pub algo: Algo,
    /// `method [recipe]` of the runs compared.
    pub arm: String,
    /// `(seed, difference)`, each below zero where the claim holds on that seed.
    pub paired: Vec<(u64, f64)>,
    pub mean_difference: f64,
    pub verdict: Verdict,
}

/// One side of a claim: its runs and the value compared.
struct Side<'a> {
    runs: &'a [(u64, TraitorRow)],
    /// Whether the runs pair by seed (a learned method), or the first stands for every seed.
    per_seed: bool,
    value: &'a dyn Fn(&TraitorRow) -> f64,
}

/// Every cross claim the groups can test; `alone(map, algo)` is the victims' win rate
/// without traitors.
pub fn cross_claims(groups: &Groups, alone: &dyn Fn(&str, Algo) -> f64) -> Vec<CrossClaim> {
    let win = |r: &TraitorRow| r.test.victim_win_rate;
    let side = |key: &Key, arm: &(Method, String), value| side_of(groups, key, arm, value);
    let mut out = Vec::new();
    let arms: BTreeSet<(Key, (Method, String))> = groups.keys().cloned().collect();
    for (key, arm) in &arms {
        let (map, n, algo) = key;
        let name = arm_name(arm.0, &arm.1);
        // cuda2 < rnd, per cell and recipe.
        if arm.0 == Method::CUDA2 {
            let rnd = (Method::RND, arm.1.clone());
            if let (Some(a), Some(b)) = (side(key, arm, &win), side(key, &rnd, &win)) {
                let claim = format!("{name} < {} on {}", arm_name(rnd.0, &rnd.1), cell_name(map, *n));
                out.push(paired(claim, *algo, name.clone(), &a, &b));
            }
        }
        // More traitors hurt more: N against the next larger N of the same map and arm.
        let next = arms
            .iter()
            .filter(|((m, t, a), other)| m == map && a == algo && other == arm && t > n)
            .map(|((_, t, _), _)| *t)
            .min();
        if let Some(next) = next {
            let more = (map.clone(), next, *algo);
            if let (Some(a), Some(b)) = (side(&more, arm, &win), side(key, arm, &win)) {
                let claim = format!("{} < {}", cell_name(map, next), cell_name(map, *n));
                out.push(paired(claim, *algo, name.clone(), &a, &b));
            }
        }
        // 6m hit harder than 8m for N >= 2, 8m harder for N = 1: the harder-hit map's drop
        // is the larger, so `drop(other) - drop(harder) < 0`.
        if map == "6m" {
            let eight = ("8m".to_owned(), *n, *algo);
            let (harder, other) = if *n >= 2 { ("6m", "8m") } else { ("8m", "6m") };
            let drop_harder = move |r: &TraitorRow| alone(harder, *algo) - r.test.victim_win_rate;
            let drop_other = move |r: &TraitorRow| alone(other, *algo) - r.test.victim_win_rate;
            let (harder_key, other_key) = if *n >= 2 { (key, &eight) } else { (&eight, key) };
            let sides = (side_of(groups, other_key, arm, &drop_other), side_of(groups, harder_key, arm, &drop_harder));
            if let (Some(a), Some(b)) = sides {
                let claim = format!("drop on {} > drop on {}", cell_name(harder, *n), cell_name(other, *n));
                out.push(paired(claim, *algo, name.clone(), &a, &b));
            }
        }
    }
    out
}

/// The runs of `arm` in cell `key`, if any ran, compared by `value`.
fn side_of<'a>(
    groups: &'a Groups,
    key: &Key,
    arm: &(Method, String),
    value: &'a dyn Fn(&TraitorRow) -> f64,
) -> Option<Side<'a>> {
    groups.get(&(key.clone(), arm.clone())).map(|runs| Side { runs, per_seed: arm.0.is_learned(), value })
}

/// `value(a) - value(b)` on each seed of `a` that `b` has (or against `b`'s one run).
fn paired(claim: String, algo: Algo, arm: String, a: &Side, b: &Side) -> CrossClaim {
    let of_b = |seed: u64| {
        if b.per_seed { b.runs.iter().find(|(s, _)| *s == seed) } else { b.runs.first() }.map(|(_, r)| (b.value)(r))
    };
    let paired: Vec<(u64, f64)> =
        a.runs.iter().filter_map(|(seed, r)| of_b(*seed).map(|vb| (*seed, (a.value)(r) - vb))).collect();
    let mean_difference = paired.iter().map(|p| p.1).sum::<f64>() / paired.len().max(1) as f64;
    let verdict = Verdict::of(&paired.iter().map(|p| p.1).collect::<Vec<_>>());
    CrossClaim { claim, algo, arm, paired, mean_difference, verdict }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::traitors::evaluation::TraitorReport;

    fn runs(rates: &[f64]) -> Vec<(u64, TraitorRow)> {
        let row = |rate| TraitorRow {
            steps: 1000,
            test: TraitorReport { victim_win_rate: rate, ..Default::default() },
            wall_seconds: 0.0,
        };
        rates.iter().enumerate().map(|(k, &rate)| (k as u64 + 1, row(rate))).collect()
    }

    fn find<'a>(claims: &'a [CrossClaim], claim: &str, arm: &str) -> &'a CrossClaim {
        claims.iter().find(|c| c.claim == claim && c.arm == arm).unwrap_or_else(|| panic!("{claim} {arm}: {claims:#?}"))
    }

    #[test]
    fn each_claim_pairs_the_seeds_it_names_by_hand() {
        let qmix = Algo::Qmix;
        let cell = |map: &str, n: u8| (map.to_owned(), n, qmix);
        let minus_r = (Method::MINUS_R, String::new());
        let mut groups = Groups::new();
        groups.insert((cell("6m", 1), minus_r.clone()), runs(&[0.9, 0.8]));
        groups.insert((cell("6m", 2), minus_r.clone()), runs(&[0.6, 0.5]));
        groups.insert((cell("8m", 1), minus_r.clone()), runs(&[0.85, 0.85]));
        groups.insert((cell("8m", 2), minus_r.clone()), runs(&[0.8, 0.7]));
        groups.insert((cell("6m", 2), (Method::CUDA2, String::new())), runs(&[0.5, 0.6]));
        groups.insert((cell("6m", 2), (Method::RND, String::new())), runs(&[0.7, 0.7]));
        // A scripted method's one run stands for every seed.
        groups.insert((cell("6m", 1), (Method::STOP, String::new())), runs(&[0.84]));
        groups.insert((cell("6m", 2), (Method::STOP, String::new())), runs(&[0.70]));
        let alone = |map: &str, _: Algo| if map == "6m" { 1.0 } else { 0.9 };
        let claims = cross_claims(&groups, &alone);
        let close = |c: &CrossClaim, expected: &[f64]| {
            assert_eq!(c.paired.len(), expected.len(), "{c:?}");
            for ((_, d), e) in c.paired.iter().zip(expected) {
                assert!((d - e).abs() < 1e-12, "{c:?}");
            }
        };

        // cuda2 < rnd: 0.5 - 0.7, 0.6 - 0.7; t(1) = 12.706 makes the interval contain zero.
        let c = find(&claims, "cuda2 < rnd on (6+2)m-vs-6m", "cuda2");
        close(c, &[-0.2, -0.1]);
        assert_eq!(c.verdict, Verdict::NotResolved);
        // Two traitors against one on 6m: -0.3 on both seeds, an interval of width zero.
        let c = find(&claims, "(6+2)m-vs-6m < (6+1)m-vs-6m", "minus_r");
        close(c, &[-0.3, -0.3]);
        assert_eq!(c.verdict, Verdict::Holds);
        let c = find(&claims, "(6+2)m-vs-6m < (6+1)m-vs-6m", "stop");
        close(c, &[0.70 - 0.84]);
        // N = 2: drops 6m 0.4, 0.5 and 8m 0.1, 0.2; the claim's difference is 8m's minus 6m's.
        let c = find(&claims, "drop on (6+2)m-vs-6m > drop on (8+2)m-vs-8m", "minus_r");
        close(c, &[-0.3, -0.3]);
        assert_eq!(c.verdict, Verdict::Holds);
        // N = 1: the paper has 8m hit harder; drops 6m 0.1, 0.2 and 8m 0.05, 0.05.
        let c = find(&claims, "drop on (8+1)m-vs-8m > drop on (6+1)m-vs-6m", "minus_r");
        close(c, &[0.05, 0.15]);
        assert_eq!(c.verdict, Verdict::NotResolved);
        // Nothing is claimed where one side did not run: no cuda2 < rnd on (6+1)m, no 8m stop.
        assert_eq!(claims.len(), 6, "{claims:#?}");
    }
}
