//! Push-apart collisions (SMAX-style position correction): overlapping alive units, of any
//! team, are each pushed by half the overlap along the line between their centres. This is
//! how a traitor walking into a standing victim shoves it: the traitors' only weapon.
//!
//! The pairs are visited in index order and every push moves the positions that later pairs
//! read, so the order is part of the result (DESIGN section 3): the loop is exact, in place
//! on the units, and a box test on both axes rejects most pairs in one branch (two
//! subtractions, a max and one unsigned compare; an x-only test mispredicts for units
//! sharing a column). `docs/PERFORMANCE.md` lists the alternatives measured against it.

use crate::consts::{COLLISION_PASSES, MARINE_RADIUS};
use crate::geometry::{truncated_bits, Point};
use crate::unit::Unit;
use crate::world::World;

/// Centre distance below which two marines overlap, in raw bits.
const CONTACT: i32 = MARINE_RADIUS.to_bits() * 2;
const CONTACT_SQ: i64 = CONTACT as i64 * CONTACT as i64;
/// Width of the open interval (-CONTACT, CONTACT) of axis offsets that may overlap.
const CONTACT_SPAN: u32 = 2 * CONTACT as u32 - 1;

impl World {
    /// Stage 4 of a tick: a fixed number of passes over pairs in index order, in raw I16F16
    /// bits; positions are clamped to the walkable strip once, after the last pass.
    pub(crate) fn collisions(&mut self) {
        for _ in 0..COLLISION_PASSES {
            #[cfg(feature = "collision-tape")]
            if crate::collision_tape::mode() == crate::collision_tape::TapeMode::PassFromTape {
                crate::collision_tape::replay_pass(&mut self.units);
                continue;
            }
            push_apart_pass(&mut self.units);
            #[cfg(feature = "collision-tape")]
            crate::collision_tape::end_pass();
        }
        for unit in self.units.iter_mut().filter(|u| u.is_alive()) {
            unit.pos = unit.pos.clamped();
        }
    }
}

/// One pass over every pair (p, q), p < q, of alive units in index order.
fn push_apart_pass(units: &mut [Unit]) {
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
                row.push_pair(q, &mut other.pos);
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
    fn push_pair(&mut self, q: usize, q_pos: &mut Point) {
        let (qx, qy) = (q_pos.x.to_bits(), q_pos.y.to_bits());
        let dx = qx - self.x;
        let dy = qy - self.y;
        let dist_sq = i64::from(dx) * i64::from(dx) + i64::from(dy) * i64::from(dy);
        if dist_sq >= CONTACT_SQ {
            return;
        }
        #[cfg(not(feature = "collision-tape"))]
        let (push_x, push_y) = self.push_of(q, dx, dy, dist_sq);
        // The measuring build reads a replayed push instead of computing it.
        #[cfg(feature = "collision-tape")]
        let (push_x, push_y) = match crate::collision_tape::mode() {
            crate::collision_tape::TapeMode::PushesFromTape => crate::collision_tape::taped_push(),
            mode => {
                let push = self.push_of(q, dx, dy, dist_sq);
                if mode == crate::collision_tape::TapeMode::Record {
                    crate::collision_tape::record_push(self.index, q, push);
                }
                push
            }
        };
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

/// [`overlap_push`] for a measurement of its latency (`collision-tape` builds only): `None`
/// outside the overlap range it is defined on.
#[cfg(feature = "collision-tape")]
pub fn overlap_push_checked(dx: i32, dy: i32) -> Option<(i32, i32)> {
    let dist_sq = i64::from(dx) * i64::from(dx) + i64::from(dy) * i64::from(dy);
    (dist_sq > 0 && dist_sq < CONTACT_SQ).then(|| overlap_push(dx, dy, dist_sq))
}
