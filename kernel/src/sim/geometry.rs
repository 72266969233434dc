//! Fixed-point positions and the few geometric operations the world needs.
//!
//! Positions are I16F16 (`fixed`): the stored state is integers, so snapshots hash the same
//! everywhere. Comparisons use exact squared distances in 64-bit integers (32 fraction bits);
//! only directions need a square root, taken in `f64` through `nalgebra`/`libm` (IEEE
//! correctly rounded, so identical on every target) and rounded back to fixed point.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use super::consts::{WALK_MAX_X, WALK_MAX_Y, WALK_MIN_X, WALK_MIN_Y};

/// The kernel's fixed-point scalar.
pub type Fix = fixed::types::I16F16;

/// A point on the map.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Point {
    /// West to east, in map units.
    pub x: Fix,
    /// South to north, in map units.
    pub y: Fix,
}

impl Point {
    /// A point from raw I16F16 bits.
    pub const fn from_bits(x: i32, y: i32) -> Self {
        Self { x: Fix::from_bits(x), y: Fix::from_bits(y) }
    }

    /// A point from map units (for tests and spawn layout).
    pub fn from_f32(x: f32, y: f32) -> Self {
        Self { x: Fix::from_num(x), y: Fix::from_num(y) }
    }

    /// Exact squared distance, with 32 fraction bits.
    #[inline]
    pub fn dist_sq_bits(self, other: Point) -> i64 {
        let dx = i64::from(other.x.to_bits()) - i64::from(self.x.to_bits());
        let dy = i64::from(other.y.to_bits()) - i64::from(self.y.to_bits());
        dx * dx + dy * dy
    }

    /// Whether `other` is within centre distance `range` (inclusive), exactly.
    #[inline]
    pub fn within(self, other: Point, range: Fix) -> bool {
        self.dist_sq_bits(other) <= sq_bits(range)
    }

    /// Euclidean distance in map units.
    #[inline]
    pub fn distance(self, other: Point) -> f64 {
        self.offset_to(other).norm()
    }

    /// The vector from `self` to `other`, in map units.
    #[inline]
    pub fn offset_to(self, other: Point) -> Vector2<f64> {
        Vector2::new(
            f64::from(other.x.to_bits() - self.x.to_bits()) / 65_536.0,
            f64::from(other.y.to_bits() - self.y.to_bits()) / 65_536.0,
        )
    }

    /// `self` moved by `delta` map units, rounded to the nearest fixed-point value.
    #[inline]
    pub fn translated(self, delta: Vector2<f64>) -> Point {
        Point {
            x: self.x.saturating_add(Fix::from_bits(to_bits_rounded(delta.x))),
            y: self.y.saturating_add(Fix::from_bits(to_bits_rounded(delta.y))),
        }
    }

    /// `self` moved towards `goal` by at most `step` (landing on `goal` when closer): the
    /// offset scaled by `step / length`, truncated to fixed point.
    ///
    /// Worked in raw bits rather than map units: every map-unit quantity is a raw one times a
    /// power of two (the offset 2^-16, its square 2^-32, the length and the step 2^-16), and
    /// IEEE rounding commutes with such scaling while nothing nears underflow or overflow, so
    /// this is the map-unit formula's result, bit for bit, with four multiplications fewer on
    /// the walk's dependency chain.
    #[inline]
    pub fn step_towards(self, goal: Point, step: Fix) -> Point {
        let dx = f64::from(goal.x.to_bits() - self.x.to_bits());
        let dy = f64::from(goal.y.to_bits() - self.y.to_bits());
        let length = libm::sqrt(dx * dx + dy * dy);
        let step = f64::from(step.to_bits());
        if length <= step {
            return goal;
        }
        let scale = step / length;
        Point {
            x: self.x.saturating_add(Fix::from_bits(truncated_bits(dx * scale))),
            y: self.y.saturating_add(Fix::from_bits(truncated_bits(dy * scale))),
        }
    }

    /// The map-unit definition of `step_towards` (offset, norm, scale, translate), kept to
    /// check the raw-bit version against.
    #[cfg(test)]
    fn step_towards_in_map_units(self, goal: Point, step: Fix) -> Point {
        let offset = self.offset_to(goal);
        let length = offset.norm();
        let step = step.to_num::<f64>();
        if length <= step {
            goal
        } else {
            self.translated(offset * (step / length))
        }
    }

    /// The point clamped into the walkable strip.
    #[inline]
    pub fn clamped(self) -> Point {
        Point { x: self.x.clamp(WALK_MIN_X, WALK_MAX_X), y: self.y.clamp(WALK_MIN_Y, WALK_MAX_Y) }
    }

    /// Whether the point lies in the walkable strip.
    #[inline]
    pub fn is_walkable(self) -> bool {
        (WALK_MIN_X..=WALK_MAX_X).contains(&self.x) && (WALK_MIN_Y..=WALK_MAX_Y).contains(&self.y)
    }
}

/// Map units to raw I16F16 bits, truncated toward zero (`as` saturates, so a huge value
/// cannot wrap); the bias is under one 2^-16 per move.
#[inline]
fn to_bits_rounded(value: f64) -> i32 {
    truncated_bits(value * 65_536.0)
}

/// A raw-bit count in `f64`, truncated toward zero: a walk or a push comes out at most one
/// 2^-16 short, and `as` saturates, so nothing wraps (much cheaper than `fixed`'s generic
/// conversion, or a libm `round` call, which costs about a tenth of the step in the pushes).
#[inline]
pub(crate) fn truncated_bits(bits: f64) -> i32 {
    bits as i32
}

/// `value.to_num::<f32>()`, the nearest `f32` (ties to even), without `fixed`'s generic
/// conversion: `bits as f32` rounds the same way, and dividing by 2^16 is exact, so the
/// rounding commutes with the scaling.
#[inline]
pub(crate) fn map_units(value: Fix) -> f32 {
    value.to_bits() as f32 / 65_536.0
}

/// Squared fixed-point length with 32 fraction bits.
#[inline]
pub const fn sq_bits(length: Fix) -> i64 {
    let bits = length.to_bits() as i64;
    bits * bits
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn within_is_exact_at_the_boundary() {
        let a = Point::from_f32(10.0, 16.0);
        let b = Point::from_f32(15.75, 16.0);
        assert!(a.within(b, Fix::from_num(5.75)));
        let c = Point::from_bits(b.x.to_bits() + 1, b.y.to_bits());
        assert!(!a.within(c, Fix::from_num(5.75)));
    }

    #[test]
    fn step_towards_covers_exactly_the_step_on_an_axis() {
        let a = Point::from_f32(10.0, 16.0);
        let goal = Point::from_f32(20.0, 16.0);
        let moved = a.step_towards(goal, Fix::from_num(0.140625));
        assert_eq!(moved, Point::from_f32(10.140625, 16.0));
        // A 3-4-5 diagonal: 0.5 along it is (0.3, 0.4) up to fixed-point rounding.
        let diag = a.step_towards(Point::from_f32(13.0, 20.0), Fix::from_num(0.5));
        assert!((diag.x.to_num::<f64>() - 10.3).abs() < 1e-4);
        assert!((diag.y.to_num::<f64>() - 16.4).abs() < 1e-4);
        assert_eq!(a.step_towards(goal, Fix::from_num(50)), goal);
    }

    /// The raw-bit walk equals the map-unit formula bit for bit: random offsets of every
    /// size from one bit to across the map, with steps from one bit to beyond the offset.
    #[test]
    fn step_towards_in_bits_equals_the_map_unit_formula() {
        let mut rng = crate::rng::KernelRng::new(5, 1);
        for trial in 0..200_000u32 {
            let reach = [1, 300, 9_216, 1 << 16, 1 << 21][trial as usize % 5];
            let from = Point::from_bits(rng.in_range(0, 32 << 16), rng.in_range(8 << 16, 24 << 16));
            let goal = Point::from_bits(
                from.x.to_bits() + rng.in_range(-reach, reach),
                from.y.to_bits() + rng.in_range(-reach, reach),
            );
            let step = Fix::from_bits([9_216, 1, 65_536, rng.in_range(1, 1 << 20)][trial as usize % 4]);
            assert_eq!(
                from.step_towards(goal, step),
                from.step_towards_in_map_units(goal, step),
                "{from:?} -> {goal:?}"
            );
        }
    }

    /// `map_units` is `fixed`'s own conversion, exact or rounded, ties included.
    #[test]
    fn map_units_is_the_fixed_conversion() {
        let ties = (1 << 24..(1 << 24) + 4096).chain((1 << 30) - 4096..(1 << 30) + 4096);
        let spread = (0..200_000u32).map(|i| i.wrapping_mul(0x9e37_79b9) as i32);
        let edges = [i32::MIN, i32::MIN + 1, -1, 0, 1, i32::MAX - 1, i32::MAX];
        for bits in ties.clone().chain(ties.map(|b: i32| -b)).chain(spread).chain(edges) {
            let value = Fix::from_bits(bits);
            assert_eq!(map_units(value).to_bits(), value.to_num::<f32>().to_bits(), "{bits}");
        }
    }

    #[test]
    fn clamp_keeps_points_on_the_strip() {
        let p = Point::from_f32(-3.0, 30.0).clamped();
        assert!(p.is_walkable());
        assert_eq!(p.x, Fix::ZERO);
        assert!(p.y < Fix::from_num(24));
    }
}
