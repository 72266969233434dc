//! Push-apart collisions (SMAX-style position correction): overlapping alive units, of any
//! team, are each pushed by half the overlap along the line between their centres. This is
//! how a traitor walking into a standing victim shoves it: the traitors' only weapon.
//!
//! The pairs are visited in index order and every push moves the positions that later pairs
//! read, so the order is part of the result (DESIGN section 3): the loop is exact, in place
//! on the units, and a box test on both axes rejects most pairs in one branch (two
//! subtractions, a max and one unsigned compare; an x-only test mispredicts for units
//! sharing a column). `docs/PERFORMANCE.md` lists the alternatives measured against it.
//!
//! A measuring instrument can watch the pass through a [`CollisionProbe`] (the benches'
//! collision tape, behind the `collision-tape` feature); the env step runs [`Physics`],
//! which adds nothing.

use super::consts::{COLLISION_PASSES, MARINE_RADIUS};
use super::geometry::{truncated_bits, Point};
use super::unit::Unit;
use super::world::World;

/// Centre distance below which two marines overlap, in raw bits.
const CONTACT: i32 = MARINE_RADIUS.to_bits() * 2;
const CONTACT_SQ: i64 = CONTACT as i64 * CONTACT as i64;
/// Width of the open interval (-CONTACT, CONTACT) of axis offsets that may overlap.
const CONTACT_SPAN: u32 = 2 * CONTACT as u32 - 1;

/// What watches the push-apart pass: it may replace a whole pass, or see and replace each
/// push, so that a measuring instrument can record a run and replay it.
pub trait CollisionProbe {
    /// Called before each pass; returns whether it has applied the pass to `units` itself
    /// (the kernel's pass then does not run, nor does [`Self::end_pass`]).
    fn replace_pass(&mut self, units: &mut [Unit]) -> bool;
    /// The push of the overlapping pair `(p, q)`, `p < q`; `computed` gives the physics'
    /// push (unit `p` moves by minus the push, unit `q` by the push, in raw bits).
    fn push(&mut self, p: usize, q: usize, computed: impl FnOnce() -> (i32, i32)) -> (i32, i32);
    /// Called after each pass the kernel ran.
    fn end_pass(&mut self);
}

/// The physics alone: no pass replaced, every push computed. The env step runs this.
#[derive(Clone, Copy, Debug, Default)]
pub struct Physics;

impl CollisionProbe for Physics {
    #[inline(always)]
    fn replace_pass(&mut self, _units: &mut [Unit]) -> bool {
        false
    }

    #[inline(always)]
    fn push(&mut self, _p: usize, _q: usize, computed: impl FnOnce() -> (i32, i32)) -> (i32, i32) {
        computed()
    }

    #[inline(always)]
    fn end_pass(&mut self) {}
}

impl World {
    /// Stage 4 of a tick: a fixed number of passes over pairs in index order, in raw I16F16
    /// bits; positions are clamped to the walkable strip once, after the last pass.
    pub(crate) fn collisions<P: CollisionProbe>(&mut self, probe: &mut P) {
        for _ in 0..COLLISION_PASSES {
            if probe.replace_pass(&mut self.units) {
                continue;
            }
            push_apart_pass(&mut self.units, probe);
            probe.end_pass();
        }
        for unit in self.units.iter_mut().filter(|u| u.is_alive()) {
            unit.pos = unit.pos.clamped();
        }
    }
}

/// One pass over every pair (p, q), p < q, of alive units in index order.
fn push_apart_pass<P: CollisionProbe>(units: &mut [Unit], probe: &mut P) {
    for p in 0..units.len() {
        let (mine, later) = units.split_at_mut(p + 1);
        let me = &mut mine[p];
        if !me.is_alive() {
            continue;
        }
        // Row p moves only unit p and the q it meets: p's position lives in a local.
        let mut row = Row::new(p, me.pos);
        for (q, other) in (p + 1..).zip(later.iter_mut()) {
            // The box test on both axes, as one branch: it rejects most pairs, dead or alive.
            if row.in_box(other.pos) && other.is_alive() {
                row.push_pair(q, &mut other.pos, probe);
            }
        }
        me.pos = Point::from_bits(row.x, row.y);
    }
}

/// The unit of the current row of the pair loop, in raw bits.
struct Row {
    index: usize,
    x: i32,
    y: i32,
    /// `x - CONTACT + 1` and `y - CONTACT + 1`: a later unit's offset on an axis lies in
    /// (-CONTACT, CONTACT) exactly when its coordinate minus the floor, as `u32`, is under
    /// `CONTACT_SPAN`.
    x_floor: i32,
    y_floor: i32,
}

impl Row {
    fn new(index: usize, pos: Point) -> Self {
        Self::at(index, pos.x.to_bits(), pos.y.to_bits())
    }

    fn at(index: usize, x: i32, y: i32) -> Self {
        Self { index, x, y, x_floor: x - CONTACT + 1, y_floor: y - CONTACT + 1 }
    }

    /// Whether `other`'s offset lies in (-CONTACT, CONTACT) on both axes, computed without
    /// branching on either axis alone (units in formation share a column often, so an
    /// x-only test mispredicts).
    #[inline]
    fn in_box(&self, other: Point) -> bool {
        let offset_x = (other.x.to_bits() - self.x_floor) as u32;
        let offset_y = (other.y.to_bits() - self.y_floor) as u32;
        offset_x.max(offset_y) < CONTACT_SPAN
    }

    /// Pushes the row's unit and unit `q` at `q_pos` (inside its box) apart if they overlap.
    #[inline]
    fn push_pair<P: CollisionProbe>(&mut self, q: usize, q_pos: &mut Point, probe: &mut P) {
        let (qx, qy) = (q_pos.x.to_bits(), q_pos.y.to_bits());
        let dx = qx - self.x;
        let dy = qy - self.y;
        let dist_sq = i64::from(dx) * i64::from(dx) + i64::from(dy) * i64::from(dy);
        if dist_sq >= CONTACT_SQ {
            return;
        }
        let (push_x, push_y) = probe.push(self.index, q, || self.push_of(q, dx, dy, dist_sq));
        *self = Self::at(self.index, self.x - push_x, self.y - push_y);
        *q_pos = Point::from_bits(qx + push_x, qy + push_y);
    }

    /// How far the row's unit and unit `q`, at offset `(dx, dy)` with `dist_sq < CONTACT_SQ`,
    /// each move: half the overlap along the centre line, away from the other.
    #[inline]
    fn push_of(&self, q: usize, dx: i32, dy: i32, dist_sq: i64) -> (i32, i32) {
        if dist_sq == 0 {
            // Coincident centres: separate along an axis fixed by the unit indices.
            let half = CONTACT / 2;
            if (self.index + q) & 1 == 0 {
                (half, 0)
            } else {
                (0, half)
            }
        } else {
            overlap_push(dx, dy, dist_sq)
        }
    }
}

/// The push of an overlapping pair at offset `(dx, dy)` (`0 < dist_sq < CONTACT_SQ`): half
/// the overlap along the centre line, truncated to raw bits.
#[inline]
fn overlap_push(dx: i32, dy: i32, dist_sq: i64) -> (i32, i32) {
    let dist = libm::sqrt(dist_sq as f64);
    let scale = (f64::from(CONTACT) - dist) / (2.0 * dist);
    (truncated_bits(f64::from(dx) * scale), truncated_bits(f64::from(dy) * scale))
}

/// The push of an overlapping pair (`overlap_push`), for a measurement of its latency
/// (`collision-tape` builds only): `None` outside the overlap range it is defined on.
#[cfg(feature = "collision-tape")]
pub fn overlap_push_checked(dx: i32, dy: i32) -> Option<(i32, i32)> {
    let dist_sq = i64::from(dx) * i64::from(dx) + i64::from(dy) * i64::from(dy);
    (dist_sq > 0 && dist_sq < CONTACT_SQ).then(|| overlap_push(dx, dy, dist_sq))
}
