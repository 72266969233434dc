//! The replay buffer as a checkpoint file, so that a QMIX/VDN run resumed from a checkpoint
//! samples exactly the episodes the uninterrupted run would have sampled.
//!
//! Little-endian throughout: the magic `TCREPLAY`, the format, the team's shape (agents,
//! observation, state and action widths), the capacity and the episode count, then each
//! episode oldest first: its length `T`, outcome, deaths (victims, traitors, enemies), RND
//! input width (0 without RND), and its arrays in [`Episode`]'s field order, whose lengths
//! follow from `T` and the shape. Reading checks every length and that the file ends where
//! the last episode does, so a file of another team or a damaged one is refused.

use std::fs::File;
use std::io::{BufReader, Read, Write};
use std::path::Path;

use anyhow::{ensure, Context, Result};
use turncoat_kernel::Outcome;

use super::episode::{Episode, EpisodeShape};
use super::replay_buffer::ReplayBuffer;
use crate::atomic::write_atomic_with;
use crate::env::Deaths;

const MAGIC: &[u8; 8] = b"TCREPLAY";
const FORMAT: u32 = 1;

/// Writes `buffer` (episodes of `shape`) to `path` atomically.
pub fn save(path: &Path, buffer: &ReplayBuffer, shape: &EpisodeShape) -> Result<()> {
    write_atomic_with(path, |out| write_all(out, buffer, shape))
}

/// Reads the buffer in `path`, refusing one of another shape or capacity.
pub fn load(path: &Path, shape: &EpisodeShape, capacity: usize) -> Result<ReplayBuffer> {
    let file = File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
    read_all(&mut BufReader::with_capacity(1 << 20, file), shape, capacity)
        .with_context(|| format!("cannot read the replay buffer {}", path.display()))
}

fn write_all(out: &mut dyn Write, buffer: &ReplayBuffer, shape: &EpisodeShape) -> Result<()> {
    out.write_all(MAGIC)?;
    put_u32(out, FORMAT)?;
    for width in [shape.agents, shape.obs, shape.state, shape.actions] {
        put_u32(out, u32::try_from(width)?)?;
    }
    put_u64(out, buffer.capacity() as u64)?;
    put_u64(out, buffer.len() as u64)?;
    for episode in buffer.episodes() {
        let steps = episode.len;
        let rnd_width = if episode.rnd_inputs.is_empty() { 0 } else { episode.rnd_inputs.len() / (steps + 1) };
        ensure!(
            episode_fits(episode, shape, rnd_width),
            "an episode of {steps} steps does not have the shape of its team"
        );
        put_u32(out, u32::try_from(steps)?)?;
        out.write_all(&[episode.outcome as u8])?;
        let d = episode.deaths;
        for count in [d.victims, d.traitors, d.enemies, u32::try_from(rnd_width)?] {
            put_u32(out, count)?;
        }
        put_f32s(out, &episode.obs)?;
        put_f32s(out, &episode.state)?;
        out.write_all(&episode.avail)?;
        for &a in &episode.actions {
            put_u32(out, a)?;
        }
        put_f32s(out, &episode.rewards)?;
        put_f32s(out, &episode.unshaped)?;
        put_f32s(out, &episode.rnd_inputs)?;
    }
    Ok(())
}

fn read_all(input: &mut impl Read, shape: &EpisodeShape, capacity: usize) -> Result<ReplayBuffer> {
    let mut magic = [0u8; 8];
    input.read_exact(&mut magic).context("shorter than its header")?;
    ensure!(&magic == MAGIC, "not a replay buffer file");
    let format = get_u32(input)?;
    ensure!(format == FORMAT, "replay buffer format {format} (this build reads {FORMAT})");
    let stored = [get_u32(input)?, get_u32(input)?, get_u32(input)?, get_u32(input)?].map(|w| w as usize);
    let asked = [shape.agents, shape.obs, shape.state, shape.actions];
    ensure!(
        stored == asked,
        "episodes of {} agents with observation, state and action widths {:?}; this run's team has {} with {:?}",
        stored[0],
        &stored[1..],
        asked[0],
        &asked[1..]
    );
    let stored_capacity = get_u64(input)?;
    ensure!(stored_capacity == capacity as u64, "a buffer of {stored_capacity} episodes; this run keeps {capacity}");
    let count = get_u64(input)?;
    ensure!(count <= capacity as u64, "{count} episodes in a buffer of {capacity}");
    let mut buffer = ReplayBuffer::new(capacity);
    for index in 0..count {
        let episode = read_episode(input, shape).with_context(|| format!("episode {index} of {count}"))?;
        buffer.insert(episode);
    }
    let mut rest = [0u8; 1];
    ensure!(input.read(&mut rest)? == 0, "bytes after the last of its {count} episodes");
    Ok(buffer)
}

fn read_episode(input: &mut impl Read, shape: &EpisodeShape) -> Result<Episode> {
    let steps = get_u32(input)? as usize;
    let mut code = [0u8; 1];
    input.read_exact(&mut code)?;
    let outcome = Outcome::try_from(code[0]).map_err(|other| anyhow::anyhow!("outcome code {other}"))?;
    let deaths = Deaths { victims: get_u32(input)?, traitors: get_u32(input)?, enemies: get_u32(input)? };
    let rnd_width = get_u32(input)? as usize;
    let rows = steps + 1;
    let obs = get_f32s(input, rows * shape.agents * shape.obs)?;
    let state = get_f32s(input, rows * shape.state)?;
    let mut avail = vec![0u8; rows * shape.agents * shape.actions];
    input.read_exact(&mut avail)?;
    let actions = (0..steps * shape.agents).map(|_| get_u32(input)).collect::<Result<Vec<_>>>()?;
    let rewards = get_f32s(input, steps)?;
    let unshaped = get_f32s(input, steps)?;
    let rnd_inputs = get_f32s(input, rows * rnd_width)?;
    Ok(Episode { len: steps, obs, state, avail, actions, rewards, unshaped, rnd_inputs, outcome, deaths })
}

/// Whether the arrays of `episode` have the lengths its step count and `shape` give.
fn episode_fits(episode: &Episode, shape: &EpisodeShape, rnd_width: usize) -> bool {
    let (steps, rows) = (episode.len, episode.len + 1);
    episode.obs.len() == rows * shape.agents * shape.obs
        && episode.state.len() == rows * shape.state
        && episode.avail.len() == rows * shape.agents * shape.actions
        && episode.actions.len() == steps * shape.agents
        && episode.rewards.len() == steps
        && episode.unshaped.len() == steps
        && episode.rnd_inputs.len() == rows * rnd_width
}

fn put_u32(out: &mut dyn Write, value: u32) -> std::io::Result<()> {
    out.write_all(&value.to_le_bytes())
}

fn put_u64(out: &mut dyn Write, value: u64) -> std::io::Result<()> {
    out.write_all(&value.to_le_bytes())
}

fn put_f32s(out: &mut dyn Write, values: &[f32]) -> std::io::Result<()> {
    for chunk in values.chunks(4096) {
        let bytes: Vec<u8> = chunk.iter().flat_map(|v| v.to_le_bytes()).collect();
        out.write_all(&bytes)?;
    }
    Ok(())
}

fn get_u32(input: &mut impl Read) -> Result<u32> {
    let mut bytes = [0u8; 4];
    input.read_exact(&mut bytes).context("the file ends early")?;
    Ok(u32::from_le_bytes(bytes))
}

fn get_u64(input: &mut impl Read) -> Result<u64> {
    let mut bytes = [0u8; 8];
    input.read_exact(&mut bytes).context("the file ends early")?;
    Ok(u64::from_le_bytes(bytes))
}

fn get_f32s(input: &mut impl Read, count: usize) -> Result<Vec<f32>> {
    let mut bytes = vec![0u8; count * 4];
    input.read_exact(&mut bytes).context("the file ends early")?;
    Ok(bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape() -> EpisodeShape {
        EpisodeShape { agents: 2, obs: 3, state: 4, actions: 5 }
    }

    /// An episode of `steps` steps whose every value tells where it sits.
    fn episode(steps: usize, rnd_width: usize, tag: f32) -> Episode {
        let s = shape();
        let rows = steps + 1;
        let ramp = |n: usize| (0..n).map(|i| tag + i as f32 * 0.5).collect::<Vec<f32>>();
        Episode {
            len: steps,
            obs: ramp(rows * s.agents * s.obs),
            state: ramp(rows * s.state),
            avail: (0..rows * s.agents * s.actions).map(|i| (i % 2) as u8).collect(),
            actions: (0..steps * s.agents).map(|i| i as u32 % 5).collect(),
            rewards: ramp(steps),
            unshaped: ramp(steps).iter().map(|r| -r).collect(),
            rnd_inputs: ramp(rows * rnd_width),
            outcome: if steps.is_multiple_of(2) { Outcome::Won } else { Outcome::Truncated },
            deaths: Deaths { victims: 1, traitors: 2, enemies: steps as u32 },
        }
    }

    fn scratch(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("turncoat-replay-file-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir.join("replay.bin")
    }

    /// A full ring (the oldest dropped) comes back in its order, every value and bit kept
    /// (a NaN and a negative zero among them), with and without RND inputs.
    #[test]
    fn a_buffer_round_trips_in_order() {
        let mut buffer = ReplayBuffer::new(3);
        for (k, steps) in [4, 1, 7, 2].into_iter().enumerate() {
            buffer.insert(episode(steps, if k % 2 == 0 { 6 } else { 0 }, k as f32 * 100.0));
        }
        let mut odd = episode(3, 0, -0.0);
        odd.obs[0] = -0.0;
        odd.state[1] = f32::NAN;
        buffer.insert(odd);
        let path = scratch("round-trip");
        save(&path, &buffer, &shape()).unwrap();
        let back = load(&path, &shape(), 3).unwrap();
        assert_eq!(back.len(), 3);
        let bits = |e: &Episode| (e.obs.iter().chain(&e.state).map(|v| v.to_bits()).collect::<Vec<_>>(), e.len);
        for (a, b) in back.episodes().zip(buffer.episodes()) {
            assert_eq!(bits(a), bits(b));
            assert_eq!(
                (&a.avail, &a.actions, &a.rewards, &a.unshaped),
                (&b.avail, &b.actions, &b.rewards, &b.unshaped)
            );
            assert_eq!((&a.rnd_inputs, a.outcome, a.deaths), (&b.rnd_inputs, b.outcome, b.deaths));
        }
        assert_eq!(back.episodes().map(|e| e.len).collect::<Vec<_>>(), [7, 2, 3]);
        assert!(!crate::atomic::temp_path(&path).exists());
    }

    /// Another team's file, another capacity, a cut or lengthened file: refused, each naming why.
    #[test]
    fn a_file_of_another_run_or_a_damaged_one_is_refused() {
        let mut buffer = ReplayBuffer::new(4);
        buffer.insert(episode(5, 2, 1.0));
        buffer.insert(episode(2, 2, 2.0));
        let path = scratch("refused");
        save(&path, &buffer, &shape()).unwrap();
        let wider = EpisodeShape { obs: 4, ..shape() };
        let err = |r: Result<ReplayBuffer>| format!("{:#}", r.expect_err("refused"));
        assert!(err(load(&path, &wider, 4)).contains("this run's team"));
        assert!(err(load(&path, &shape(), 8)).contains("this run keeps 8"));
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
        assert!(err(load(&path, &shape(), 4)).contains("ends early"));
        let mut longer = bytes.clone();
        longer.push(0);
        std::fs::write(&path, &longer).unwrap();
        assert!(err(load(&path, &shape(), 4)).contains("after the last"));
        std::fs::write(&path, b"TCREPLAX").unwrap();
        assert!(err(load(&path, &shape(), 4)).contains("not a replay buffer"));
        // An episode whose arrays are not its team's is refused at the write.
        let mut bad = ReplayBuffer::new(4);
        let mut short = episode(3, 0, 0.0);
        short.state.pop();
        bad.insert(short);
        assert!(save(&path, &bad, &shape()).is_err());
    }
}
