//! How well a detector separates traitors from victims: the per-unit ROC AUC at a step, the
//! threshold of 5% false positives, and the detection delay.
//!
//! Definitions (also in `docs/DEFENCE.md`):
//! - state `t` is the world after `t` steps (0: the reset). The score of a unit at step `t`
//!   of an episode that ended sooner is its score at the episode's last state (the
//!   monitor's verdict stands once the battle is over); "end" is every episode's last state.
//! - the AUC at step `t` pools every allied unit of every episode: the probability that a
//!   traitor's score is above a victim's, ties counting one half (Mann-Whitney).
//! - the threshold is the smallest `tau` such that at most 5% of the victims of traitor-free
//!   episodes ever score above `tau` at any state of their episode.
//! - a traitor's detection delay is the first state `t` at which its score is above `tau`;
//!   a traitor never above it is undetected (reported as a fraction, not as a delay).

use serde::{Deserialize, Serialize};

use super::episodes::EpisodeTrace;
use super::model::Detector;

/// The false-positive rate the threshold is fixed at.
pub const FALSE_POSITIVE_RATE: f64 = 0.05;
/// The steps the reports name.
pub const REPORT_STEPS: [usize; 3] = [5, 10, 20];

/// An episode's scores: per state, per allied unit; and the units' labels.
#[derive(Clone, Debug, PartialEq)]
pub struct ScoredEpisode {
    pub labels: Vec<bool>,
    pub scores: Vec<Vec<f32>>,
}

impl ScoredEpisode {
    pub fn of(detector: &Detector, trace: &EpisodeTrace) -> Self {
        Self { labels: trace.labels.clone(), scores: detector.score_episode(&trace.states) }
    }

    /// The scores at step `t`, or at the last state if the episode ended sooner.
    pub fn at(&self, t: usize) -> &[f32] {
        &self.scores[t.min(self.scores.len() - 1)]
    }

    pub fn at_end(&self) -> &[f32] {
        self.at(usize::MAX)
    }

    /// Each unit's largest score over the episode.
    pub fn maxima(&self) -> Vec<f32> {
        (0..self.labels.len()).map(|u| self.scores.iter().map(|s| s[u]).fold(f32::NEG_INFINITY, f32::max)).collect()
    }

    pub fn len(&self) -> usize {
        self.scores.len()
    }

    pub fn is_empty(&self) -> bool {
        self.scores.is_empty()
    }
}

/// The ROC AUC of `positives` against `negatives` (NaN if either is empty), by ranks, with
/// tied scores sharing their mean rank.
pub fn roc_auc(positives: &[f32], negatives: &[f32]) -> f64 {
    if positives.is_empty() || negatives.is_empty() {
        return f64::NAN;
    }
    let mut all: Vec<(f32, bool)> =
        positives.iter().map(|&s| (s, true)).chain(negatives.iter().map(|&s| (s, false))).collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut rank_sum = 0.0f64;
    let mut i = 0;
    while i < all.len() {
        let mut j = i;
        while j < all.len() && all[j].0 == all[i].0 {
            j += 1;
        }
        // Ranks i+1 ..= j share their mean.
        let mean_rank = (i + 1 + j) as f64 / 2.0;
        rank_sum += mean_rank * all[i..j].iter().filter(|x| x.1).count() as f64;
        i = j;
    }
    let (p, n) = (positives.len() as f64, negatives.len() as f64);
    (rank_sum - p * (p + 1.0) / 2.0) / (p * n)
}

/// The AUC over every unit of `episodes` of the scores `pick` takes from each.
pub fn pooled_auc<'a>(episodes: &'a [ScoredEpisode], pick: impl Fn(&'a ScoredEpisode) -> &'a [f32]) -> f64 {
    let (mut pos, mut neg) = (Vec::new(), Vec::new());
    for e in episodes {
        for (&s, &traitor) in pick(e).iter().zip(&e.labels) {
            if traitor {
                pos.push(s)
            } else {
                neg.push(s)
            }
        }
    }
    roc_auc(&pos, &neg)
}

/// The smallest threshold above which at most [`FALSE_POSITIVE_RATE`] of the victims of
/// `episodes` ever score (1.0 when there are none).
pub fn threshold_at_false_positives(episodes: &[ScoredEpisode]) -> f32 {
    let mut maxima: Vec<f32> = episodes
        .iter()
        .flat_map(|e| e.maxima().into_iter().zip(e.labels.clone()).filter(|(_, t)| !t).map(|(m, _)| m))
        .collect();
    if maxima.is_empty() {
        return 1.0;
    }
    maxima.sort_by(f32::total_cmp);
    // Units strictly above maxima[k] are the n - 1 - k after it (fewer with ties).
    let allowed = (FALSE_POSITIVE_RATE * maxima.len() as f64).floor() as usize;
    maxima[maxima.len() - 1 - allowed.min(maxima.len() - 1)]
}

/// What a detector achieves on a set of episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectionReport {
    pub episodes: usize,
    pub threshold: f32,
    /// AUC at the reset (before any behaviour: what the starting positions alone give), at
    /// steps 5, 10, 20 and at the end.
    pub auc_step_0: f64,
    pub auc_step_5: f64,
    pub auc_step_10: f64,
    pub auc_step_20: f64,
    pub auc_end: f64,
    /// AUC at every step from 0 to the longest episode.
    pub auc_by_step: Vec<f64>,
    /// Traitors whose score passed the threshold at some state.
    pub traitors_detected: f64,
    /// Mean and median first state above the threshold, over detected traitors (NaN: none).
    pub mean_delay: f64,
    pub median_delay: f64,
    /// Victims of these episodes whose score passed the threshold at some state.
    pub victims_flagged: f64,
}

impl DetectionReport {
    pub fn of(episodes: &[ScoredEpisode], threshold: f32) -> Self {
        let longest = episodes.iter().map(ScoredEpisode::len).max().unwrap_or(1);
        let auc_by_step: Vec<f64> = (0..longest).map(|t| pooled_auc(episodes, |e| e.at(t))).collect();
        let mut delays = Vec::new();
        let (mut traitors, mut victims, mut flagged) = (0usize, 0usize, 0usize);
        for e in episodes {
            for (u, &traitor) in e.labels.iter().enumerate() {
                let first = e.scores.iter().position(|s| s[u] > threshold);
                if traitor {
                    traitors += 1;
                    delays.extend(first.map(|t| t as f64));
                } else {
                    victims += 1;
                    flagged += usize::from(first.is_some());
                }
            }
        }
        let fraction = |k: usize, n: usize| if n == 0 { f64::NAN } else { k as f64 / n as f64 };
        delays.sort_by(f64::total_cmp);
        let mean_delay = if delays.is_empty() { f64::NAN } else { delays.iter().sum::<f64>() / delays.len() as f64 };
        let median_delay = match delays.len() {
            0 => f64::NAN,
            n if n % 2 == 1 => delays[n / 2],
            n => (delays[n / 2 - 1] + delays[n / 2]) / 2.0,
        };
        Self {
            episodes: episodes.len(),
            threshold,
            auc_step_0: pooled_auc(episodes, |e| e.at(0)),
            auc_step_5: pooled_auc(episodes, |e| e.at(REPORT_STEPS[0])),
            auc_step_10: pooled_auc(episodes, |e| e.at(REPORT_STEPS[1])),
            auc_step_20: pooled_auc(episodes, |e| e.at(REPORT_STEPS[2])),
            auc_end: pooled_auc(episodes, ScoredEpisode::at_end),
            auc_by_step,
            traitors_detected: fraction(delays.len(), traitors),
            mean_delay,
            median_delay,
            victims_flagged: fraction(flagged, victims),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auc_matches_a_hand_count_of_pairs() {
        // Positives {0.9, 0.4, 0.6}, negatives {0.1, 0.4, 0.8, 0.3}: of the 12 pairs, 0.9
        // beats all 4; 0.4 beats 0.1 and 0.3 and ties 0.4 (2.5); 0.6 beats 0.1, 0.4, 0.3
        // (3). AUC = (4 + 2.5 + 3) / 12.
        let auc = roc_auc(&[0.9, 0.4, 0.6], &[0.1, 0.4, 0.8, 0.3]);
        assert!((auc - 9.5 / 12.0).abs() < 1e-12, "{auc}");
        assert_eq!(roc_auc(&[1.0], &[0.0]), 1.0);
        assert_eq!(roc_auc(&[0.0], &[1.0]), 0.0);
        assert_eq!(roc_auc(&[0.5, 0.5], &[0.5]), 0.5);
        assert!(roc_auc(&[], &[0.5]).is_nan());
    }

    fn episode(labels: &[bool], scores: &[&[f32]]) -> ScoredEpisode {
        ScoredEpisode { labels: labels.to_vec(), scores: scores.iter().map(|s| s.to_vec()).collect() }
    }

    #[test]
    fn a_short_episode_keeps_its_last_verdict() {
        let e = episode(&[true, false], &[&[0.1, 0.2], &[0.9, 0.3]]);
        assert_eq!(e.at(0), &[0.1, 0.2]);
        assert_eq!(e.at(20), &[0.9, 0.3]);
        assert_eq!(pooled_auc(std::slice::from_ref(&e), |e| e.at(0)), 0.0);
        assert_eq!(pooled_auc(std::slice::from_ref(&e), |e| e.at(5)), 1.0);
    }

    #[test]
    fn the_threshold_lets_five_percent_of_victims_above_it() {
        // 40 victims of maxima 0.01 ..= 0.40: at most 2 may be above, so tau = 0.38.
        let scores: Vec<f32> = (1..=40).map(|k| k as f32 / 100.0).collect();
        let e = episode(&[false; 40], &[&scores]);
        let tau = threshold_at_false_positives(&[e]);
        assert_eq!(tau, 0.38);
    }

    #[test]
    fn delays_count_the_first_state_above_the_threshold() {
        // Traitor 0 passes 0.5 at state 2; traitor 1 never; the victim at state 1.
        let e = episode(&[true, true, false], &[&[0.1, 0.1, 0.2], &[0.4, 0.2, 0.6], &[0.7, 0.3, 0.1]]);
        let r = DetectionReport::of(&[e], 0.5);
        assert_eq!(r.traitors_detected, 0.5);
        assert_eq!(r.mean_delay, 2.0);
        assert_eq!(r.median_delay, 2.0);
        assert_eq!(r.victims_flagged, 1.0);
        assert_eq!(r.auc_by_step.len(), 3);
        // At the end: traitors 0.7, 0.3 against the victim's 0.1.
        assert_eq!(r.auc_end, 1.0);
    }
}
