//! A measuring instrument for the push-apart pass, built only with the `collision-tape`
//! feature (never in a normal build): it records every push of a run on a tape, then replays
//! the same run with the pushes, or the whole pass, read back from the tape. The bits stay
//! the same (the tape holds the pushes the pass computed), so the time left over is what the
//! rest of the step costs with a push, or a pass, that costs nothing: a floor that no faster
//! implementation of the pass can go below. `benches/examples/collision_floor.rs` drives it.
//!
//! State lives in statics (a `no_std` kernel without `unsafe` has no other global storage),
//! so one run at a time, on one thread.

use core::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, AtomicUsize, Ordering::Relaxed};

use crate::geometry::Point;
use crate::unit::Unit;

/// What the push-apart pass does with the tape.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum TapeMode {
    /// The normal pass; the tape is untouched.
    Off = 0,
    /// The normal pass, appending each push and an end-of-pass mark.
    Record = 1,
    /// Every pair is still tested, but each push is read from the tape instead of computed.
    PushesFromTape = 2,
    /// No pair is tested: each pass applies the pushes the tape holds for it.
    PassFromTape = 3,
}

/// Words a tape holds, pushes and end-of-pass marks (a 20,000-step (8+2)m run of random
/// actions writes about 1.7 M).
pub const TAPE_CAPACITY: usize = 4_000_000;

static MODE: AtomicU8 = AtomicU8::new(TapeMode::Off as u8);
static CURSOR: AtomicUsize = AtomicUsize::new(0);
/// Words the last recording wrote: a replay that runs past them (its episodes changed) reads
/// end-of-pass marks.
static RECORDED: AtomicUsize = AtomicUsize::new(0);
static OVERFLOWED: AtomicBool = AtomicBool::new(false);
static TAPE: [AtomicU64; TAPE_CAPACITY] = [const { AtomicU64::new(0) }; TAPE_CAPACITY];

/// Marks the end of a pass on the tape.
const END_OF_PASS: u64 = u64::MAX;

/// One recorded push: unit `p` moved by `-push`, unit `q` by `+push` (raw bits).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TapedPush {
    /// The pair's lower unit index.
    pub p: u8,
    /// The pair's higher unit index.
    pub q: u8,
    /// The push, in raw I16F16 bits per axis.
    pub push: (i32, i32),
}

impl TapedPush {
    fn encode(self) -> u64 {
        // A push is at most half the contact distance (24,576 bits), so it fits an i16.
        u64::from(self.p) | u64::from(self.q) << 8 | u64::from(self.push.0 as i16 as u16) << 16
            | u64::from(self.push.1 as i16 as u16) << 32
    }

    fn decode(word: u64) -> Option<Self> {
        (word != END_OF_PASS).then(|| Self {
            p: word as u8,
            q: (word >> 8) as u8,
            push: (i32::from((word >> 16) as u16 as i16), i32::from((word >> 32) as u16 as i16)),
        })
    }
}

/// Sets the mode and rewinds the tape (recording starts it afresh; replays read it from the
/// start).
pub fn start(mode: TapeMode) {
    MODE.store(mode as u8, Relaxed);
    CURSOR.store(0, Relaxed);
    if mode == TapeMode::Record {
        RECORDED.store(0, Relaxed);
        OVERFLOWED.store(false, Relaxed);
    }
}

/// Sets the mode and leaves the tape where it is.
pub fn set_mode(mode: TapeMode) {
    MODE.store(mode as u8, Relaxed);
}

/// Whether the last recording ran past [`TAPE_CAPACITY`] words (and so lost its end).
pub fn overflowed() -> bool {
    OVERFLOWED.load(Relaxed)
}

/// Words used on the tape so far (pushes and end-of-pass marks).
pub fn position() -> usize {
    CURSOR.load(Relaxed)
}

/// The recorded word `index` as a push, `None` for an end-of-pass mark or past the recording.
pub fn entry(index: usize) -> Option<TapedPush> {
    TapedPush::decode(recorded_word(index))
}

/// Word `index` of the last recording; an end-of-pass mark past its end.
fn recorded_word(index: usize) -> u64 {
    if index < RECORDED.load(Relaxed) {
        TAPE[index].load(Relaxed)
    } else {
        END_OF_PASS
    }
}

pub(crate) fn mode() -> TapeMode {
    match MODE.load(Relaxed) {
        1 => TapeMode::Record,
        2 => TapeMode::PushesFromTape,
        3 => TapeMode::PassFromTape,
        _ => TapeMode::Off,
    }
}

fn write(word: u64) {
    let at = CURSOR.load(Relaxed);
    // A full tape stops recording; `overflowed` tells the caller the recording is unusable.
    match TAPE.get(at) {
        Some(slot) => {
            slot.store(word, Relaxed);
            RECORDED.store(at + 1, Relaxed);
        }
        None => OVERFLOWED.store(true, Relaxed),
    }
    CURSOR.store(at + 1, Relaxed);
}

fn read() -> u64 {
    let at = CURSOR.load(Relaxed);
    CURSOR.store(at + 1, Relaxed);
    recorded_word(at)
}

pub(crate) fn record_push(p: usize, q: usize, push: (i32, i32)) {
    write(TapedPush { p: p as u8, q: q as u8, push }.encode());
}

/// The next push of the pass being replayed.
pub(crate) fn taped_push() -> (i32, i32) {
    TapedPush::decode(read()).map_or((0, 0), |taped| taped.push)
}

/// After a normal pass: marks its end (recording) or steps over the mark (replaying pushes).
pub(crate) fn end_pass() {
    match mode() {
        TapeMode::Record => write(END_OF_PASS),
        TapeMode::PushesFromTape => {
            read();
        }
        TapeMode::Off | TapeMode::PassFromTape => {}
    }
}

/// A pass replayed from the tape: its pushes applied in their order, no pair tested.
pub(crate) fn replay_pass(units: &mut [Unit]) {
    while let Some(TapedPush { p, q, push: (dx, dy) }) = TapedPush::decode(read()) {
        let (p, q) = (usize::from(p), usize::from(q));
        let (a, b) = (units[p].pos, units[q].pos);
        units[p].pos = Point::from_bits(a.x.to_bits() - dx, a.y.to_bits() - dy);
        units[q].pos = Point::from_bits(b.x.to_bits() + dx, b.y.to_bits() + dy);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::heuristic::play_randomly;
    use crate::rng::KernelRng;
    use crate::{Scenario, World};

    /// The final hash of `episodes` (8+2)m episodes of random actions, and the words taped.
    fn episodes_hash(mode: TapeMode, episodes: u64) -> (u64, usize) {
        start(mode);
        let scenario = Scenario::from_map("8m", 2).unwrap();
        let mut rng = KernelRng::new(5, 6);
        let mut digest = 0u64;
        for episode in 0..episodes {
            let mut world = World::new(scenario, episode);
            play_randomly(&mut world, &mut rng, |_| ());
            digest = digest.rotate_left(7) ^ world.hash();
        }
        let used = position();
        set_mode(TapeMode::Off);
        (digest, used)
    }

    // One test only: the tape is global, so `scripts/test.sh` runs this module's tests alone.
    #[test]
    fn replays_from_the_tape_keep_every_bit() {
        let (normal, untouched) = episodes_hash(TapeMode::Off, 20);
        assert_eq!(untouched, 0, "the normal pass leaves the tape alone");
        let (recorded, words) = episodes_hash(TapeMode::Record, 20);
        assert_eq!(recorded, normal, "recording changes nothing");
        assert!(!overflowed() && words < TAPE_CAPACITY);
        let pushes = (0..words).filter(|&i| entry(i).is_some()).count();
        assert!(pushes > 1000, "random (8+2)m episodes push units apart: {pushes} pushes taped");
        for mode in [TapeMode::PushesFromTape, TapeMode::PassFromTape] {
            let (replayed, read) = episodes_hash(mode, 20);
            assert_eq!(replayed, normal, "{mode:?} changed the episodes");
            assert_eq!(read, words, "{mode:?} read the whole tape");
        }
        // A planted change on the tape is caught: the replay no longer matches.
        let first = (0..words).find(|&i| entry(i).is_some()).unwrap();
        let planted = entry(first).unwrap();
        TAPE[first].store(TapedPush { push: (planted.push.0 + 4096, planted.push.1), ..planted }.encode(), Relaxed);
        assert_ne!(episodes_hash(TapeMode::PassFromTape, 20).0, normal);
    }
}
