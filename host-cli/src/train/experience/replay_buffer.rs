//! The episode replay buffer of QMIX and VDN: the newest `capacity` episodes, sampled
//! uniformly without replacement (EPyMARL's `ReplayBuffer.sample`).

use std::collections::VecDeque;

use turncoat_kernel::rng::KernelRng;

use super::episode::Episode;

/// A ring of whole episodes.
#[derive(Clone, Debug)]
pub struct ReplayBuffer {
    capacity: usize,
    episodes: VecDeque<Episode>,
}

impl ReplayBuffer {
    pub fn new(capacity: usize) -> Self {
        Self { capacity, episodes: VecDeque::with_capacity(capacity.min(1 << 16)) }
    }

    pub fn len(&self) -> usize {
        self.episodes.len()
    }
    pub fn is_empty(&self) -> bool {
        self.episodes.is_empty()
    }
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// The episodes held, oldest first.
    pub fn episodes(&self) -> impl Iterator<Item = &Episode> {
        self.episodes.iter()
    }

    /// Adds an episode, dropping the oldest when full.
    pub fn insert(&mut self, episode: Episode) {
        if self.episodes.len() == self.capacity {
            self.episodes.pop_front();
        }
        self.episodes.push_back(episode);
    }

    /// Whether `batch` distinct episodes can be drawn.
    pub fn can_sample(&self, batch: usize) -> bool {
        self.episodes.len() >= batch
    }

    /// `batch` distinct episodes, uniformly (a partial Fisher-Yates shuffle of the indices).
    pub fn sample(&self, batch: usize, rng: &mut KernelRng) -> Vec<&Episode> {
        let n = self.episodes.len();
        let mut indices: Vec<usize> = (0..n).collect();
        let take = batch.min(n);
        for k in 0..take {
            let j = k + rng.below((n - k) as u32) as usize;
            indices.swap(k, j);
        }
        indices[..take].iter().map(|&i| &self.episodes[i]).collect()
    }
}
