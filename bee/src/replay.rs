//! The replay buffer: the most recent episodes' frames as u8 (never floats: 500 episodes of
//! 51 frames at 64×64×3 are ≈ 300 MB as bytes, ≈ 2.5 GB as f64), with their actions.

use rand::Rng;
use std::collections::VecDeque;

/// One episode: `T + 1` frames (the observation before each action, and the last one) and `T` actions.
#[derive(Clone, Debug)]
pub struct EpisodeData {
    /// `(T + 1) · H · W · 3` bytes.
    pub frames: Vec<u8>,
    /// `T · A` values.
    pub actions: Vec<f32>,
}

/// A batch of sequences.
pub struct SequenceBatch {
    /// `n · (h + 1)` frames, sequence-major.
    pub frames: Vec<u8>,
    /// `n · h · A` actions.
    pub actions: Vec<f32>,
    /// Number of sequences.
    pub n: usize,
    /// Actions per sequence.
    pub h: usize,
}

/// Keeps the most recent `capacity` episodes.
pub struct Replay {
    episodes: VecDeque<EpisodeData>,
    capacity: usize,
    frame_len: usize,
    action_dim: usize,
    total: usize,
}

impl Replay {
    /// An empty buffer for frames of `frame_len` bytes and actions of `action_dim`.
    pub fn new(capacity: usize, frame_len: usize, action_dim: usize) -> Self {
        Self {
            episodes: VecDeque::new(),
            capacity: capacity.max(1),
            frame_len,
            action_dim,
            total: 0,
        }
    }

    /// Adds an episode, dropping the oldest beyond capacity.
    pub fn push(&mut self, ep: EpisodeData) {
        let t = ep.actions.len() / self.action_dim;
        assert_eq!(
            ep.actions.len(),
            t * self.action_dim,
            "actions are not a multiple of the action size"
        );
        assert_eq!(
            ep.frames.len(),
            (t + 1) * self.frame_len,
            "an episode of T actions needs T + 1 frames"
        );
        if self.episodes.len() == self.capacity {
            self.episodes.pop_front();
        }
        self.episodes.push_back(ep);
        self.total += 1;
    }

    /// The episode pushed last.
    pub fn last(&self) -> Option<&EpisodeData> {
        self.episodes.back()
    }

    /// Episodes held now.
    pub fn len(&self) -> usize {
        self.episodes.len()
    }

    /// Whether no episode is held.
    pub fn is_empty(&self) -> bool {
        self.episodes.is_empty()
    }

    /// Most episodes held at once.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Episodes ever pushed.
    pub fn total_pushed(&self) -> usize {
        self.total
    }

    /// Bytes of one frame.
    pub fn frame_len(&self) -> usize {
        self.frame_len
    }

    /// `n` frames drawn uniformly over every held frame.
    pub fn sample_frames(&self, n: usize, rng: &mut impl Rng) -> Vec<u8> {
        let mut out = Vec::with_capacity(n * self.frame_len);
        for _ in 0..n {
            let ep = &self.episodes[rng.gen_range(0..self.episodes.len())];
            let frames = ep.frames.len() / self.frame_len;
            let i = rng.gen_range(0..frames);
            out.extend_from_slice(&ep.frames[i * self.frame_len..(i + 1) * self.frame_len]);
        }
        out
    }

    /// `n` sequences of `h` actions (and `h + 1` frames), each from a random episode at a random
    /// start. Episodes shorter than `h` are skipped; `None` if none is long enough.
    pub fn sample_sequences(
        &self,
        n: usize,
        h: usize,
        rng: &mut impl Rng,
    ) -> Option<SequenceBatch> {
        let long: Vec<&EpisodeData> = self
            .episodes
            .iter()
            .filter(|e| e.actions.len() / self.action_dim >= h)
            .collect();
        if long.is_empty() {
            return None;
        }
        let (fl, a) = (self.frame_len, self.action_dim);
        let mut frames = Vec::with_capacity(n * (h + 1) * fl);
        let mut actions = Vec::with_capacity(n * h * a);
        for _ in 0..n {
            let ep = long[rng.gen_range(0..long.len())];
            let t = ep.actions.len() / a;
            let s = rng.gen_range(0..=t - h);
            frames.extend_from_slice(&ep.frames[s * fl..(s + h + 1) * fl]);
            actions.extend_from_slice(&ep.actions[s * a..(s + h) * a]);
        }
        Some(SequenceBatch {
            frames,
            actions,
            n,
            h,
        })
    }
}
