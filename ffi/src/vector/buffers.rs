//! The caller's output arrays of a vector environment, `turncoat_vector_buffers`, and their
//! checked view [`Rows`]: one row per environment in each array, split into contiguous
//! chunks for the worker threads.

use std::ops::Range;

use turncoat_kernel::capacity::{MAX_ACTIONS, MAX_ALLIES};
use turncoat_kernel::{Outcome, Scenario, Team, World};

use crate::check::output_prefix;
use crate::status::Failure;
use crate::types::turncoat_outcome;

/// Where a vector-environment call writes, every array row-major with one row per
/// environment (environment `k` first at `k * row`), each a pointer and its length in
/// elements (arrays may be longer than needed; shorter is BUFFER_TOO_SMALL). The arrays
/// must not overlap one another nor the call's inputs, `seeds` or `actions`
/// (INVALID_ARGUMENT); a NULL array overlaps nothing.
#[allow(non_camel_case_types)]
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct turncoat_vector_buffers {
    /// `n_envs * agents * obs_size` floats: every agent's observation.
    pub observations: *mut f32,
    /// Length of `observations`.
    pub observations_len: usize,
    /// `n_envs * state_size` floats: each environment's global state.
    pub states: *mut f32,
    /// Length of `states`.
    pub states_len: usize,
    /// `n_envs * agents * n_actions` bytes of 0 or 1: every agent's availability mask.
    pub masks: *mut u8,
    /// Length of `masks`.
    pub masks_len: usize,
    /// `n_envs` floats: the step's team reward (the allies' SMAC reward, or the traitors'
    /// reward of the method), shared by every agent of the environment.
    pub rewards: *mut f32,
    /// Length of `rewards`.
    pub rewards_len: usize,
    /// `n_envs` bytes: 1 where the step ended the episode in a terminal state (won, lost,
    /// draw).
    pub terminated: *mut u8,
    /// Length of `terminated`.
    pub terminated_len: usize,
    /// `n_envs` bytes: 1 where the step reached the step limit (not a terminal state).
    pub truncated: *mut u8,
    /// Length of `truncated`.
    pub truncated_len: usize,
    /// `n_envs` bytes: the step's `turncoat_outcome` (before any automatic reset).
    pub outcomes: *mut u8,
    /// Length of `outcomes`.
    pub outcomes_len: usize,
    /// `n_envs * agents * obs_size` floats: where an episode ended, the observations of its
    /// last state (rows of environments that go on are left as they were).
    pub final_observations: *mut f32,
    /// Length of `final_observations`.
    pub final_observations_len: usize,
    /// `n_envs * state_size` floats: where an episode ended, the global state of its last
    /// state (other rows are left as they were).
    pub final_states: *mut f32,
    /// Length of `final_states`.
    pub final_states_len: usize,
}

/// What one environment's row holds in each array.
#[derive(Clone, Copy, Debug)]
pub(crate) struct RowSizes {
    pub team: Team,
    pub agents: usize,
    pub observations: usize,
    pub state: usize,
    pub masks: usize,
}

impl RowSizes {
    pub fn of(scenario: &Scenario, team: Team) -> Self {
        let agents = scenario.team_size(team);
        Self {
            team,
            agents,
            observations: agents * scenario.obs_size(team),
            state: scenario.state_size(team),
            masks: agents * scenario.n_actions(),
        }
    }
}

/// The checked output arrays of a range of environments, one row each.
pub(crate) struct Rows<'a> {
    observations: &'a mut [f32],
    states: &'a mut [f32],
    masks: &'a mut [u8],
    rewards: &'a mut [f32],
    terminated: &'a mut [u8],
    truncated: &'a mut [u8],
    outcomes: &'a mut [u8],
    final_observations: &'a mut [f32],
    final_states: &'a mut [f32],
}

impl turncoat_vector_buffers {
    /// The arrays as rows for `n_envs` environments, after checking every pointer, every
    /// length and that no two arrays overlap.
    ///
    /// # Safety
    /// Each pointer must hold its length of writable elements (or be NULL with length 0),
    /// valid and used by nothing else for `'a`.
    pub(crate) unsafe fn rows<'a>(&self, n_envs: usize, sizes: RowSizes, inputs: &[Span]) -> Result<Rows<'a>, Failure> {
        let (obs, state, masks) = (n_envs * sizes.observations, n_envs * sizes.state, n_envs * sizes.masks);
        // Checked before any slice exists: two `&mut` slices over the same bytes must never be
        // made, nor an output written over an input still to be read. Only the prefixes
        // written count; a NULL array covers nothing (its length is checked below).
        let outputs = [
            Span::new(self.observations, obs, "observations"),
            Span::new(self.states, state, "states"),
            Span::new(self.masks, masks, "masks"),
            Span::new(self.rewards, n_envs, "rewards"),
            Span::new(self.terminated, n_envs, "terminated"),
            Span::new(self.truncated, n_envs, "truncated"),
            Span::new(self.outcomes, n_envs, "outcomes"),
            Span::new(self.final_observations, obs, "final_observations"),
            Span::new(self.final_states, state, "final_states"),
        ];
        for input in inputs {
            if let Some(output) = outputs.iter().find(|output| input.overlaps(output)) {
                return Err(Failure::argument(format_args!("{} and {} overlap", input.name, output.name)));
            }
        }
        for (i, a) in outputs.iter().enumerate() {
            if let Some(b) = outputs[i + 1..].iter().find(|b| a.overlaps(b)) {
                return Err(Failure::argument(format_args!("{} and {} overlap", a.name, b.name)));
            }
        }
        // SAFETY: every pointer of `self` holds its length of writable elements, used by
        // nothing else (this function's contract), and no two arrays overlap (checked above);
        // each `output_prefix` checks NULL, alignment and the length it needs.
        let rows = unsafe {
            Rows {
                observations: output_prefix(self.observations, self.observations_len, obs, "observations")?,
                states: output_prefix(self.states, self.states_len, state, "states")?,
                masks: output_prefix(self.masks, self.masks_len, masks, "masks")?,
                rewards: output_prefix(self.rewards, self.rewards_len, n_envs, "rewards")?,
                terminated: output_prefix(self.terminated, self.terminated_len, n_envs, "terminated")?,
                truncated: output_prefix(self.truncated, self.truncated_len, n_envs, "truncated")?,
                outcomes: output_prefix(self.outcomes, self.outcomes_len, n_envs, "outcomes")?,
                final_observations: output_prefix(
                    self.final_observations,
                    self.final_observations_len,
                    obs,
                    "final_observations",
                )?,
                final_states: output_prefix(self.final_states, self.final_states_len, state, "final_states")?,
            }
        };
        Ok(rows)
    }
}

/// The byte addresses an array of a call covers, and the array's name.
pub(crate) struct Span {
    bytes: Range<usize>,
    name: &'static str,
}

impl Span {
    /// `len` elements from `ptr` (nothing for NULL or length 0).
    pub fn new<T>(ptr: *const T, len: usize, name: &'static str) -> Self {
        let start = ptr as usize;
        let len = if ptr.is_null() { 0 } else { len.saturating_mul(std::mem::size_of::<T>()) };
        Self { bytes: start..start.saturating_add(len), name }
    }

    /// An input slice's bytes.
    pub fn of<T>(slice: &[T], name: &'static str) -> Self {
        Self::new(slice.as_ptr(), slice.len(), name)
    }

    /// Whether the two share a byte (an empty span shares none).
    fn overlaps(&self, other: &Span) -> bool {
        let (a, b) = (&self.bytes, &other.bytes);
        !a.is_empty() && !b.is_empty() && a.start < b.end && b.start < a.end
    }
}

impl<'a> Rows<'a> {
    /// The first `envs` environments' rows, and the rest.
    pub fn split_at(self, envs: usize, sizes: RowSizes) -> (Rows<'a>, Rows<'a>) {
        let (observations, observations_rest) = self.observations.split_at_mut(envs * sizes.observations);
        let (states, states_rest) = self.states.split_at_mut(envs * sizes.state);
        let (masks, masks_rest) = self.masks.split_at_mut(envs * sizes.masks);
        let (rewards, rewards_rest) = self.rewards.split_at_mut(envs);
        let (terminated, terminated_rest) = self.terminated.split_at_mut(envs);
        let (truncated, truncated_rest) = self.truncated.split_at_mut(envs);
        let (outcomes, outcomes_rest) = self.outcomes.split_at_mut(envs);
        let (final_observations, final_observations_rest) =
            self.final_observations.split_at_mut(envs * sizes.observations);
        let (final_states, final_states_rest) = self.final_states.split_at_mut(envs * sizes.state);
        (
            Rows {
                observations,
                states,
                masks,
                rewards,
                terminated,
                truncated,
                outcomes,
                final_observations,
                final_states,
            },
            Rows {
                observations: observations_rest,
                states: states_rest,
                masks: masks_rest,
                rewards: rewards_rest,
                terminated: terminated_rest,
                truncated: truncated_rest,
                outcomes: outcomes_rest,
                final_observations: final_observations_rest,
                final_states: final_states_rest,
            },
        )
    }

    /// Row `j`'s observations, state and masks from `world` (the current state).
    pub fn write_view(&mut self, j: usize, world: &World, sizes: RowSizes) -> Result<(), Failure> {
        let team = sizes.team;
        world.observations(team, &mut self.observations[j * sizes.observations..(j + 1) * sizes.observations])?;
        world.state(team, &mut self.states[j * sizes.state..(j + 1) * sizes.state])?;
        let mut available = [false; MAX_ALLIES * MAX_ACTIONS];
        world.avail_masks(team, &mut available[..sizes.masks])?;
        for (dst, &bit) in self.masks[j * sizes.masks..(j + 1) * sizes.masks].iter_mut().zip(&available) {
            *dst = u8::from(bit);
        }
        Ok(())
    }

    /// Row `j`'s final observations and state from `world` (an episode's last state).
    pub fn write_final(&mut self, j: usize, world: &World, sizes: RowSizes) -> Result<(), Failure> {
        let team = sizes.team;
        let observations = &mut self.final_observations[j * sizes.observations..(j + 1) * sizes.observations];
        world.observations(team, observations)?;
        world.state(team, &mut self.final_states[j * sizes.state..(j + 1) * sizes.state])?;
        Ok(())
    }

    /// Row `j`'s reward, done flags and outcome.
    pub fn write_step(&mut self, j: usize, reward: f32, outcome: Outcome) {
        self.rewards[j] = reward;
        self.terminated[j] = u8::from(outcome.is_terminal());
        self.truncated[j] = u8::from(outcome == Outcome::Truncated);
        self.outcomes[j] = turncoat_outcome::from(outcome) as u8;
    }
}
