//! Push-apart collisions (SMAX-style position correction): overlapping alive units, of any
//! team, are each pushed by half the overlap along the line between their centres. This is
//! how a traitor walking into a standing victim shoves it: the traitors' only weapon.

use crate::capacity::MAX_UNITS;
use crate::consts::{COLLISION_PASSES, MARINE_RADIUS};
use crate::geometry::{sq_bits, Point};
use crate::world::World;

impl World {
    /// Stage 4 of a tick: a fixed number of passes over pairs in index order, in raw I16F16
    /// bits; positions are clamped to the walkable strip once, after the last pass.
    pub(crate) fn collisions(&mut self) {
        let contact = MARINE_RADIUS.to_bits() * 2;
        let contact_sq = sq_bits(MARINE_RADIUS * 2);
        // Work on a compact copy of the alive units' positions (the hot loop of a step).
        let mut index = [0usize; MAX_UNITS];
        let mut pos = [Point::from_bits(0, 0); MAX_UNITS];
        let mut n = 0;
        for (i, unit) in self.units.iter().enumerate().filter(|(_, u)| u.is_alive()) {
            index[n] = i;
            pos[n] = unit.pos;
            n += 1;
        }
        for _ in 0..COLLISION_PASSES {
            for p in 0..n {
                for q in (p + 1)..n {
                    let (a, b) = (pos[p], pos[q]);
                    // Cheap axis rejection before the exact squared distance.
                    let dx = b.x.to_bits() - a.x.to_bits();
                    let dy = b.y.to_bits() - a.y.to_bits();
                    if dx.abs() >= contact || dy.abs() >= contact {
                        continue;
                    }
                    let dist_sq = a.dist_sq_bits(b);
                    if dist_sq >= contact_sq {
                        continue;
                    }
                    // Each unit moves half the overlap along the centre line, away from the other.
                    let (push_x, push_y) = if dist_sq == 0 {
                        // Coincident centres: separate along an axis fixed by the unit indices.
                        let half = contact / 2;
                        if (index[p] + index[q]) % 2 == 0 { (half, 0) } else { (0, half) }
                    } else {
                        let dist = libm::sqrt(dist_sq as f64);
                        let scale = (f64::from(contact) - dist) / (2.0 * dist);
                        (round_bits(f64::from(dx) * scale), round_bits(f64::from(dy) * scale))
                    };
                    pos[p] = Point::from_bits(a.x.to_bits() - push_x, a.y.to_bits() - push_y);
                    pos[q] = Point::from_bits(b.x.to_bits() + push_x, b.y.to_bits() + push_y);
                }
            }
        }
        for p in 0..n {
            self.units[index[p]].pos = pos[p].clamped();
        }
    }
}

/// Raw bits truncated toward zero: a push is at most one 2^-16 short, and `as` saturates,
/// so nothing wraps (a libm `round` call here cost a tenth of the whole step).
#[inline]
fn round_bits(bits: f64) -> i32 {
    bits as i32
}
