//! One recorded episode of the team that learns (victims or traitors), and a padded batch of episodes as tensors.
//!
//! An episode of `T` steps stores `T + 1` observations, states and masks: the last ones are
//! what the learner bootstraps from when the episode was truncated by the step limit (a
//! truncation is not terminal, so its target is `r + gamma * Q(s_T)`).

use anyhow::Result;
use candle_core::{Device, Tensor};
use turncoat_kernel::Outcome;

use crate::env::{Deaths, TeamShape};

/// Sizes of the team that learns (see [`TeamShape`]).
pub type EpisodeShape = TeamShape;

/// What one episode recorded, step by step.
#[derive(Clone, Debug, PartialEq)]
pub struct Episode {
    /// Steps taken (`T`).
    pub len: usize,
    /// `(T + 1) x agents x obs`.
    pub obs: Vec<f32>,
    /// `(T + 1) x state`.
    pub state: Vec<f32>,
    /// `(T + 1) x agents x actions`, 1 where the action is available.
    pub avail: Vec<u8>,
    /// `T x agents`.
    pub actions: Vec<u32>,
    /// `T` rewards as trained on (victims: SMAC's; traitors: the method's `r_T`).
    pub rewards: Vec<f32>,
    /// `T` rewards without shaping (victims: the same; traitors: `-r_V`).
    pub unshaped: Vec<f32>,
    /// `(T + 1) x rnd_width` RND inputs of the visited states (empty without RND).
    pub rnd_inputs: Vec<f32>,
    pub outcome: Outcome,
    /// Units dead at the end, by team.
    pub deaths: Deaths,
}

impl Episode {
    /// An empty record to be filled step by step.
    pub fn new(shape: &EpisodeShape) -> Self {
        let steps = 64;
        Self {
            len: 0,
            obs: Vec::with_capacity(steps * shape.agents * shape.obs),
            state: Vec::with_capacity(steps * shape.state),
            avail: Vec::with_capacity(steps * shape.agents * shape.actions),
            actions: Vec::with_capacity(steps * shape.agents),
            rewards: Vec::with_capacity(steps),
            unshaped: Vec::with_capacity(steps),
            rnd_inputs: Vec::new(),
            outcome: Outcome::Running,
            deaths: Deaths::default(),
        }
    }

    /// Whether the last step reached a terminal state (not a truncation).
    pub fn terminated(&self) -> bool {
        self.outcome.is_terminal()
    }

    /// Sum of the rewards.
    pub fn episode_return(&self) -> f32 {
        self.rewards.iter().sum()
    }

    /// Sum of the unshaped rewards.
    pub fn unshaped_return(&self) -> f32 {
        self.unshaped.iter().sum()
    }

    /// How many of `episodes` the victims won.
    pub fn victim_wins(episodes: &[Episode]) -> u64 {
        episodes.iter().filter(|e| e.outcome == Outcome::Won).count() as u64
    }
}

/// A batch of episodes as the learner's tensors, packed: no padding to the longest episode.
///
/// Agent inputs are one row per (episode, step `0..=T`, agent), time-major: all the rows of
/// step 0, then of step 1, and so on, the episodes of each step longest first (ties in batch
/// order), so the episodes still running at step `t` are a prefix of those at `t - 1` and a
/// recurrent agent unrolls the whole batch with one cell step per `t`. Transitions are one
/// row per (episode, step `t < T`) in batch order, with index vectors naming the agent rows
/// of `t` and `t + 1`. Padding a batch to its longest episode would multiply the network
/// work by the ratio of the longest to the mean length (about 3 on `8m` early in training).
pub struct EpisodeBatch {
    /// Transitions `M` (steps of all episodes).
    pub transitions: usize,
    /// Agent rows `R` (`(T + 1) x agents` per episode).
    pub agent_rows: usize,
    /// Agent rows of each step `t = 0..=max T`, in row order (non-increasing).
    pub step_rows: Vec<usize>,
    /// `[R, obs + agents]`: observation then agent id.
    pub inputs: Tensor,
    /// `[R, actions]`: 0 where available, -1e9 where not (added before a max).
    pub avail_penalty: Tensor,
    /// `[R, actions]`: 1.0 where available.
    pub avail: Tensor,
    /// `[M * agents]` (u32): the agent row of each (transition, agent) at its step.
    pub now_rows: Tensor,
    /// `[M * agents]` (u32): the agent row at the following step.
    pub next_rows: Tensor,
    /// `[M * agents, 1]` (u32): the actions taken.
    pub actions: Tensor,
    /// `[M, state]` at the step and at the next one.
    pub states_now: Tensor,
    pub states_next: Tensor,
    /// `[M]` rewards as given (standardised or not by the caller).
    pub rewards: Tensor,
    /// `[M]`: 1.0 where the step reached a terminal state (never for a truncation).
    pub terminated: Tensor,
    /// `[M]` (u32): the episode of each transition (for per-episode returns).
    pub episode_of: Vec<usize>,
}

/// Where each (episode, step, agent) row sits in a batch's time-major row order.
struct TimeMajor {
    agents: usize,
    /// Each episode's place among the batch's episodes sorted longest first.
    rank: Vec<usize>,
    /// First row of each step.
    step_start: Vec<usize>,
    step_rows: Vec<usize>,
}

impl TimeMajor {
    fn new(episodes: &[&Episode], agents: usize) -> Self {
        let mut order: Vec<usize> = (0..episodes.len()).collect();
        // A stable sort: equal lengths keep their batch order.
        order.sort_by(|&a, &b| episodes[b].len.cmp(&episodes[a].len));
        let mut rank = vec![0; episodes.len()];
        for (place, &k) in order.iter().enumerate() {
            rank[k] = place;
        }
        let longest = episodes.iter().map(|e| e.len).max().unwrap_or(0);
        let (mut step_start, mut step_rows) = (Vec::with_capacity(longest + 1), Vec::with_capacity(longest + 1));
        let mut start = 0;
        for t in 0..=longest {
            let running = order.iter().take_while(|&&k| episodes[k].len >= t).count();
            step_start.push(start);
            step_rows.push(running * agents);
            start += running * agents;
        }
        Self { agents, rank, step_start, step_rows }
    }

    /// The row of `agent` of episode `k` at step `t` (`t <= len`).
    fn row(&self, k: usize, t: usize, agent: usize) -> usize {
        self.step_start[t] + self.rank[k] * self.agents + agent
    }
}

/// Cost added to an unavailable action's value before a max: large enough that no value
/// competes, small enough that it stays finite in f32 sums.
pub const UNAVAILABLE_PENALTY: f32 = -1e9;

impl EpisodeBatch {
    /// Packs `episodes`; `reward` maps each raw reward (e.g. standardising).
    pub fn new(episodes: &[&Episode], shape: &EpisodeShape, reward: impl Fn(f32) -> f32) -> Result<Self> {
        let (n, obs, a, s) = (shape.agents, shape.obs, shape.actions, shape.state);
        let input = shape.agent_input();
        let m: usize = episodes.iter().map(|e| e.len).sum();
        let r: usize = episodes.iter().map(|e| (e.len + 1) * n).sum();
        let mut inputs = vec![0.0f32; r * input];
        let mut penalty = vec![UNAVAILABLE_PENALTY; r * a];
        let mut avail = vec![0.0f32; r * a];
        let mut now_rows = Vec::with_capacity(m * n);
        let mut next_rows = Vec::with_capacity(m * n);
        let mut actions = Vec::with_capacity(m * n);
        let mut states_now = Vec::with_capacity(m * s);
        let mut states_next = Vec::with_capacity(m * s);
        let mut rewards = Vec::with_capacity(m);
        let mut terminated = Vec::with_capacity(m);
        let mut episode_of = Vec::with_capacity(m);
        let layout = TimeMajor::new(episodes, n);
        for (k, e) in episodes.iter().enumerate() {
            let rows = (e.len + 1) * n;
            for local in 0..rows {
                let (t, agent) = (local / n, local % n);
                let row = layout.row(k, t, agent);
                inputs[row * input..row * input + obs].copy_from_slice(&e.obs[local * obs..(local + 1) * obs]);
                inputs[row * input + obs + agent] = 1.0;
                for action in 0..a {
                    if e.avail[local * a + action] != 0 {
                        penalty[row * a + action] = 0.0;
                        avail[row * a + action] = 1.0;
                    }
                }
            }
            for t in 0..e.len {
                for agent in 0..n {
                    now_rows.push(layout.row(k, t, agent) as u32);
                    next_rows.push(layout.row(k, t + 1, agent) as u32);
                }
                actions.extend_from_slice(&e.actions[t * n..(t + 1) * n]);
                states_now.extend_from_slice(&e.state[t * s..(t + 1) * s]);
                states_next.extend_from_slice(&e.state[(t + 1) * s..(t + 2) * s]);
                rewards.push(reward(e.rewards[t]));
                terminated.push(if t + 1 == e.len && e.terminated() { 1.0f32 } else { 0.0 });
                episode_of.push(k);
            }
        }
        let dev = &Device::Cpu;
        Ok(Self {
            transitions: m,
            agent_rows: r,
            step_rows: layout.step_rows,
            inputs: Tensor::from_vec(inputs, (r, input), dev)?,
            avail_penalty: Tensor::from_vec(penalty, (r, a), dev)?,
            avail: Tensor::from_vec(avail, (r, a), dev)?,
            now_rows: Tensor::from_vec(now_rows, m * n, dev)?,
            next_rows: Tensor::from_vec(next_rows, m * n, dev)?,
            actions: Tensor::from_vec(actions, (m * n, 1), dev)?,
            states_now: Tensor::from_vec(states_now, (m, s), dev)?,
            states_next: Tensor::from_vec(states_next, (m, s), dev)?,
            rewards: Tensor::from_vec(rewards, m, dev)?,
            terminated: Tensor::from_vec(terminated, m, dev)?,
            episode_of,
        })
    }

    /// Marks the last step of every truncated episode terminal too: the ablation that
    /// stops bootstrapping at the step limit (the design bootstraps through it).
    pub fn end_truncations(&mut self, episodes: &[&Episode]) -> Result<()> {
        let mut terminated = self.terminated.to_vec1::<f32>()?;
        let mut end = 0;
        for e in episodes {
            end += e.len;
            if e.outcome == Outcome::Truncated && e.len > 0 {
                terminated[end - 1] = 1.0;
            }
        }
        self.terminated = Tensor::from_vec(terminated, self.transitions, &Device::Cpu)?;
        Ok(())
    }
}
