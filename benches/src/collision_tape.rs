//! A measuring instrument for the kernel's push-apart pass (feature `collision-tape`): it
//! records every push of a run on a tape, then replays the same run with the pushes, or the
//! whole pass, read back from the tape. The bits stay the same (the tape holds the pushes
//! the pass computed), so the time left over is what the rest of the step costs with a
//! push, or a pass, that costs nothing: a floor that no faster implementation of the pass
//! can go below. `examples/collision_floor.rs` drives it.
//!
//! The tape is a [`CollisionProbe`], handed to `World::step_with_probe`; the kernel's own
//! step runs the physics alone, so the instrument costs a normal build nothing.

use turncoat_kernel::sim::unit::Unit;
use turncoat_kernel::{CollisionProbe, Point};

/// What the push-apart pass does with the tape.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TapeMode {
    /// The normal pass; the tape is untouched.
    Off,
    /// The normal pass, appending each push and an end-of-pass mark.
    Record,
    /// Every pair is still tested, but each push is read from the tape instead of computed.
    PushesFromTape,
    /// No pair is tested: each pass applies the pushes the tape holds for it.
    PassFromTape,
}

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
        u64::from(self.p)
            | u64::from(self.q) << 8
            | u64::from(self.push.0 as i16 as u16) << 16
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

/// The tape: the words of the last recording (pushes and end-of-pass marks), a mode and a
/// cursor.
#[derive(Clone, Debug)]
pub struct Tape {
    mode: TapeMode,
    words: Vec<u64>,
    cursor: usize,
}

impl Default for Tape {
    fn default() -> Self {
        Self::new()
    }
}

impl Tape {
    /// An empty tape, off.
    pub fn new() -> Self {
        Self { mode: TapeMode::Off, words: Vec::new(), cursor: 0 }
    }

    /// Sets the mode and rewinds the tape (recording starts it afresh; replays read it from
    /// the start).
    pub fn start(&mut self, mode: TapeMode) {
        self.mode = mode;
        self.cursor = 0;
        if mode == TapeMode::Record {
            self.words.clear();
        }
    }

    /// Words used on the tape so far (pushes and end-of-pass marks).
    pub fn position(&self) -> usize {
        self.cursor
    }

    /// The recorded word `index` as a push, `None` for an end-of-pass mark or past the
    /// recording.
    pub fn entry(&self, index: usize) -> Option<TapedPush> {
        TapedPush::decode(self.recorded_word(index))
    }

    /// Word `index` of the last recording; an end-of-pass mark past its end (a replay that
    /// runs past it, because its episodes changed, reads empty passes).
    fn recorded_word(&self, index: usize) -> u64 {
        self.words.get(index).copied().unwrap_or(END_OF_PASS)
    }

    fn write(&mut self, word: u64) {
        self.words.push(word);
        self.cursor += 1;
    }

    fn read(&mut self) -> u64 {
        let word = self.recorded_word(self.cursor);
        self.cursor += 1;
        word
    }
}

impl CollisionProbe for Tape {
    /// A pass replayed from the tape: its pushes applied in their order, no pair tested.
    fn replace_pass(&mut self, units: &mut [Unit]) -> bool {
        if self.mode != TapeMode::PassFromTape {
            return false;
        }
        while let Some(TapedPush { p, q, push: (dx, dy) }) = TapedPush::decode(self.read()) {
            let (p, q) = (usize::from(p), usize::from(q));
            let (a, b) = (units[p].pos, units[q].pos);
            units[p].pos = Point::from_bits(a.x.to_bits() - dx, a.y.to_bits() - dy);
            units[q].pos = Point::from_bits(b.x.to_bits() + dx, b.y.to_bits() + dy);
        }
        true
    }

    fn push(&mut self, p: usize, q: usize, computed: impl FnOnce() -> (i32, i32)) -> (i32, i32) {
        match self.mode {
            TapeMode::PushesFromTape => TapedPush::decode(self.read()).map_or((0, 0), |taped| taped.push),
            TapeMode::Record => {
                let push = computed();
                self.write(TapedPush { p: p as u8, q: q as u8, push }.encode());
                push
            }
            TapeMode::Off | TapeMode::PassFromTape => computed(),
        }
    }

    /// After a normal pass: marks its end (recording) or steps over the mark (replaying
    /// pushes).
    fn end_pass(&mut self) {
        match self.mode {
            TapeMode::Record => self.write(END_OF_PASS),
            TapeMode::PushesFromTape => {
                self.read();
            }
            TapeMode::Off | TapeMode::PassFromTape => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use turncoat_kernel::rng::KernelRng;
    use turncoat_kernel::{Behaviour, Scenario, World};

    use super::*;

    /// The final hash of `episodes` (8+2)m episodes of random actions (stepped through the
    /// tape unless `tape` is `None`), and the words taped.
    fn episodes_hash(mut tape: Option<&mut Tape>, mode: TapeMode, episodes: u64) -> (u64, usize) {
        if let Some(tape) = tape.as_deref_mut() {
            tape.start(mode);
        }
        let scenario = Scenario::from_map("8m", 2).unwrap();
        let mut rng = KernelRng::new(5, 6);
        let mut digest = 0u64;
        let mut actions = vec![0u8; scenario.allies()];
        for episode in 0..episodes {
            let mut world = World::new(scenario, episode);
            while !world.outcome().is_done() {
                for (ally, action) in actions.iter_mut().enumerate() {
                    *action = Behaviour::Random.act(&world, ally, &mut rng);
                }
                match tape.as_deref_mut() {
                    Some(tape) => world.step_with_probe(&actions, tape).unwrap(),
                    None => world.step(&actions).unwrap(),
                };
            }
            digest = digest.rotate_left(7) ^ world.hash();
        }
        (digest, tape.map_or(0, |tape| tape.position()))
    }

    #[test]
    fn replays_from_the_tape_keep_every_bit() {
        let (normal, _) = episodes_hash(None, TapeMode::Off, 20);
        let mut tape = Tape::new();
        let (off, untouched) = episodes_hash(Some(&mut tape), TapeMode::Off, 20);
        assert_eq!((off, untouched), (normal, 0), "the tape off changes nothing and stays empty");
        let (recorded, words) = episodes_hash(Some(&mut tape), TapeMode::Record, 20);
        assert_eq!(recorded, normal, "recording changes nothing");
        let pushes = (0..words).filter(|&i| tape.entry(i).is_some()).count();
        assert!(pushes > 1000, "random (8+2)m episodes push units apart: {pushes} pushes taped");
        for mode in [TapeMode::PushesFromTape, TapeMode::PassFromTape] {
            let (replayed, read) = episodes_hash(Some(&mut tape), mode, 20);
            assert_eq!(replayed, normal, "{mode:?} changed the episodes");
            assert_eq!(read, words, "{mode:?} read the whole tape");
        }
        // A planted change on the tape is caught: the replay no longer matches.
        let first = (0..words).find(|&i| tape.entry(i).is_some()).unwrap();
        let planted = tape.entry(first).unwrap();
        tape.words[first] = TapedPush { push: (planted.push.0 + 4096, planted.push.1), ..planted }.encode();
        assert_ne!(episodes_hash(Some(&mut tape), TapeMode::PassFromTape, 20).0, normal);
    }
}
