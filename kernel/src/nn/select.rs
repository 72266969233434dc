//! Masked action selection over a network's outputs: [`masked_argmax`] for greedy policies,
//! [`sample_masked`] for stochastic ones, both refusing to return an action the mask forbids.

use super::mlp::{len_u32, MlpError};
use crate::capacity::MAX_LAYER_WIDTH;
use crate::rng::KernelRng;

fn check_mask(values: &[f32], mask: &[bool]) -> Result<(), MlpError> {
    if values.len() != mask.len() {
        return Err(MlpError::LengthMismatch { values: len_u32(values), mask: len_u32(mask) });
    }
    if !mask.contains(&true) {
        return Err(MlpError::NoActionAvailable);
    }
    Ok(())
}

/// Index of the largest available value; ties go to the lower index and NaN is never chosen.
pub fn masked_argmax(values: &[f32], mask: &[bool]) -> Result<usize, MlpError> {
    check_mask(values, mask)?;
    let mut best: Option<(usize, f32)> = None;
    for (index, (&value, &available)) in values.iter().zip(mask).enumerate() {
        if !available || value.is_nan() {
            continue;
        }
        // Strictly greater, so an equal later value never displaces an earlier one.
        match best {
            Some((_, best_value)) if value <= best_value => {}
            _ => best = Some((index, value)),
        }
    }
    best.map(|(index, _)| index).ok_or(MlpError::AllNaN)
}

/// Softmax weights `exp(l - max)` of the available logits (0 where masked); returns their
/// sum, which is at least 1 because the largest logit has weight 1.
fn softmax_weights(logits: &[f32], mask: &[bool], weights: &mut [f32]) -> Result<f32, MlpError> {
    check_mask(logits, mask)?;
    let mut max = f32::NEG_INFINITY;
    for (index, (&logit, &available)) in logits.iter().zip(mask).enumerate() {
        if available {
            if !logit.is_finite() {
                return Err(MlpError::NonFiniteLogit { index: index as u32 });
            }
            if logit > max {
                max = logit;
            }
        }
    }
    let mut total = 0.0f32;
    for ((weight, &logit), &available) in weights.iter_mut().zip(logits).zip(mask) {
        *weight = if available { libm::expf(logit - max) } else { 0.0 };
        total += *weight;
    }
    Ok(total)
}

/// Probabilities of the softmax over the available logits (0 where masked), into `probs`.
pub fn masked_softmax(logits: &[f32], mask: &[bool], probs: &mut [f32]) -> Result<(), MlpError> {
    if probs.len() != logits.len() {
        return Err(MlpError::LengthMismatch { values: len_u32(probs), mask: len_u32(logits) });
    }
    let total = softmax_weights(logits, mask, probs)?;
    for p in probs.iter_mut() {
        *p /= total;
    }
    Ok(())
}

/// Draws an available action from the softmax of `logits`, with one `rng.unit_f32()`.
pub fn sample_masked(logits: &[f32], mask: &[bool], rng: &mut KernelRng) -> Result<usize, MlpError> {
    let mut weights = [0.0f32; MAX_LAYER_WIDTH];
    let Some(weights) = weights.get_mut(..logits.len()) else {
        return Err(MlpError::TooManyActions { found: len_u32(logits) });
    };
    let total = softmax_weights(logits, mask, weights)?;
    let target = rng.unit_f32() * total;
    let mut cumulative = 0.0f32;
    let mut last_positive = None;
    for (index, &weight) in weights.iter().enumerate() {
        if weight > 0.0 {
            cumulative += weight;
            last_positive = Some(index);
            if target < cumulative {
                return Ok(index);
            }
        }
    }
    // Only reached when rounding puts the target on the total: take the last action with
    // positive weight, never a masked one. The largest logit has weight 1, so one exists.
    last_positive.ok_or(MlpError::NoActionAvailable)
}

#[cfg(test)]
mod tests {
    use rand_core::SeedableRng;

    use super::*;

    #[test]
    fn argmax_ties_go_low_masks_hold_and_errors_are_typed() {
        assert_eq!(masked_argmax(&[1.0, 3.0, 3.0, 2.0], &[true; 4]), Ok(1));
        assert_eq!(masked_argmax(&[1.0, 3.0, 3.0, 2.0], &[true, false, true, true]), Ok(2));
        assert_eq!(masked_argmax(&[9.0, 1.0], &[false, true]), Ok(1));
        assert_eq!(masked_argmax(&[f32::NAN, -4.0], &[true, true]), Ok(1));
        assert_eq!(masked_argmax(&[f32::NEG_INFINITY; 2], &[true, true]), Ok(0));
        assert_eq!(masked_argmax(&[1.0, 2.0], &[false, false]), Err(MlpError::NoActionAvailable));
        assert_eq!(masked_argmax(&[1.0, 2.0], &[true]), Err(MlpError::LengthMismatch { values: 2, mask: 1 }));
        assert_eq!(masked_argmax(&[f32::NAN, 0.0], &[true, false]), Err(MlpError::AllNaN));
        assert_eq!(masked_argmax(&[], &[]), Err(MlpError::NoActionAvailable));
    }

    #[test]
    fn softmax_of_log_one_two_three() {
        // exp(ln k) = k, so the probabilities are 1/6, 2/6, 3/6; the masked entry gets 0.
        let logits = [0.0, 50.0, libm::logf(2.0), libm::logf(3.0)];
        let mut probs = [0.0f32; 4];
        masked_softmax(&logits, &[true, false, true, true], &mut probs).unwrap();
        let expected = [1.0 / 6.0, 0.0, 2.0 / 6.0, 3.0 / 6.0];
        for (p, e) in probs.iter().zip(expected) {
            assert!((p - e).abs() < 1e-6, "{probs:?}");
        }
    }

    #[test]
    fn sampling_frequencies_follow_the_softmax() {
        // Same logits as above; 60,000 draws put each frequency within 0.01 of 1/6, 1/3, 1/2
        // (one standard deviation is at most sqrt(0.25 / 60000) = 0.002).
        let logits = [0.0, 50.0, libm::logf(2.0), libm::logf(3.0)];
        let mask = [true, false, true, true];
        let mut rng = KernelRng::seed_from_u64(11);
        let mut counts = [0u32; 4];
        let draws = 60_000;
        for _ in 0..draws {
            counts[sample_masked(&logits, &mask, &mut rng).unwrap()] += 1;
        }
        assert_eq!(counts[1], 0);
        let freq = |c: u32| c as f32 / draws as f32;
        assert!((freq(counts[0]) - 1.0 / 6.0).abs() < 0.01, "{counts:?}");
        assert!((freq(counts[2]) - 1.0 / 3.0).abs() < 0.01, "{counts:?}");
        assert!((freq(counts[3]) - 0.5).abs() < 0.01, "{counts:?}");
    }

    #[test]
    fn sampling_never_returns_masked_or_weightless_actions() {
        let mut rng = KernelRng::seed_from_u64(5);
        for _ in 0..2_000 {
            // The last action is masked; it is the edge an off-by-one in the CDF would hit.
            assert_eq!(sample_masked(&[0.0, 50.0], &[true, false], &mut rng), Ok(0));
            // exp(-200) underflows to 0 in f32, so action 1 can never be drawn.
            assert_eq!(sample_masked(&[0.0, -200.0], &[true, true], &mut rng), Ok(0));
        }
    }

    #[test]
    fn sampling_is_deterministic_and_uses_one_draw() {
        let logits = [0.1, 0.2, 0.3];
        let (mut a, mut b) = (KernelRng::seed_from_u64(9), KernelRng::seed_from_u64(9));
        for _ in 0..100 {
            let action = sample_masked(&logits, &[true; 3], &mut a).unwrap();
            assert_eq!(action, sample_masked(&logits, &[true; 3], &mut b).unwrap());
        }
        // One draw: the generator ends where a single unit_f32() leaves it.
        let (mut c, mut d) = (KernelRng::seed_from_u64(9), KernelRng::seed_from_u64(9));
        sample_masked(&logits, &[true; 3], &mut c).unwrap();
        d.unit_f32();
        assert_eq!(c, d);
    }

    #[test]
    fn sampling_errors() {
        let mut rng = KernelRng::seed_from_u64(1);
        assert_eq!(sample_masked(&[0.0, 1.0], &[true], &mut rng), Err(MlpError::LengthMismatch { values: 2, mask: 1 }));
        assert_eq!(sample_masked(&[0.0, 1.0], &[false, false], &mut rng), Err(MlpError::NoActionAvailable));
        assert_eq!(
            sample_masked(&[0.0, f32::NAN], &[true, true], &mut rng),
            Err(MlpError::NonFiniteLogit { index: 1 })
        );
        // A masked NaN is ignored.
        assert_eq!(sample_masked(&[0.0, f32::NAN], &[true, false], &mut rng), Ok(0));
        assert_eq!(
            sample_masked(&[0.0; MAX_LAYER_WIDTH + 1], &[true; MAX_LAYER_WIDTH + 1], &mut rng),
            Err(MlpError::TooManyActions { found: 257 })
        );
    }
}
