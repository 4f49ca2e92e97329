//! The averaging window: completed blocks, either a sliding window of `window_s` seconds or
//! everything since the last reset (`window_s` = 0), and their statistics. Memory is
//! O(window / block), never O(samples): a sliding window keeps its blocks (to take the oldest
//! out), an unbounded one only running sums and the last points of its Allan sums.

use super::config::EstimatorConfig;
use super::noise::Allan;
use super::stats::BlockStats;
use super::sums::Accum;
use std::collections::VecDeque;

/// Blocks a sliding window of `length_s` holds at most (0: unbounded, none kept).
fn capacity(length_s: f64, block_s: f64) -> usize {
    if length_s > 0.0 {
        (length_s / block_s).ceil() as usize + 2
    } else {
        0
    }
}

/// The blocks behind the estimate.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub(crate) struct Window {
    /// Seconds the window holds; 0 = everything since the last reset.
    length_s: f64,
    /// Completed blocks of a sliding window (empty when unbounded).
    blocks: VecDeque<Accum>,
    /// Statistics of the window's blocks.
    stats: BlockStats,
    /// Block closes since `stats` was last recomputed from the blocks (sliding window).
    since_recompute: usize,
    /// The Allan sums of the window's phase series: the noise in its mean.
    noise: Allan,
}

impl Window {
    /// An empty window of `length_s` seconds (0 = unbounded) of blocks of `block_s`; a sliding
    /// window allocates its block store once, here.
    pub(crate) fn new(length_s: f64, block_s: f64) -> Window {
        let capacity = capacity(length_s, block_s);
        Window {
            length_s,
            blocks: VecDeque::with_capacity(capacity),
            stats: BlockStats::default(),
            since_recompute: 0,
            noise: if length_s > 0.0 {
                Allan::sliding(capacity)
            } else {
                Allan::unbounded()
            },
        }
    }

    /// Whether a window read back from a checkpoint could be one of `c`'s: its length, no more
    /// blocks than it holds, finite sums.
    pub(crate) fn is_sane(&self, c: &EstimatorConfig) -> bool {
        let capacity = capacity(c.window_s, c.block_s);
        let (s, m) = (&self.stats, self.stats.mean());
        self.length_s == c.window_s
            && self.blocks.len() <= capacity
            && (capacity == 0 || self.blocks.len() == s.blocks)
            && s.weight.is_finite()
            && m.iter().all(|v| v.is_finite())
            && self
                .blocks
                .iter()
                .all(|b| b.weight.is_finite() && b.weight >= 0.0)
            && self.noise.is_sane(capacity)
    }

    /// Room for what a window of `c` holds, allocated once (a window read back has only what
    /// it held).
    pub(crate) fn reserve(&mut self, c: &EstimatorConfig) {
        let capacity = capacity(c.window_s, c.block_s);
        self.blocks
            .reserve(capacity.saturating_sub(self.blocks.len()));
        self.noise.reserve(capacity);
    }

    /// Adds a completed block; a sliding window lets its oldest blocks go.
    pub(crate) fn push(&mut self, block: Accum) {
        self.stats.push(&block);
        self.noise.push(&block);
        if self.length_s <= 0.0 {
            return;
        }
        self.blocks.push_back(block);
        // Slide: the oldest blocks go while the rest still fill the window. Removal is the
        // inverse of adding, O(1); a recompute from the blocks once per window length keeps
        // rounding from building up, at O(1) per block on average.
        while let Some(front) = self.blocks.front() {
            if self.stats.weight - front.weight < self.length_s * (1.0 - 1e-9) {
                break;
            }
            let front = *front;
            self.blocks.pop_front();
            self.stats.remove_front(&front, self.blocks.front());
            self.noise.remove_front();
        }
        self.since_recompute += 1;
        if self.since_recompute >= self.blocks.capacity() {
            self.stats = BlockStats::of(&self.blocks);
            self.noise.recompute();
            self.since_recompute = 0;
        }
    }

    /// Empties the window (motion, a reset).
    pub(crate) fn clear(&mut self) {
        self.blocks.clear();
        self.stats = BlockStats::default();
        self.noise.clear();
        self.since_recompute = 0;
    }

    /// The statistics of the blocks in the window.
    pub(crate) fn stats(&self) -> &BlockStats {
        &self.stats
    }

    /// The Allan sums of the window's blocks: the noise in its mean.
    pub(super) fn noise(&self) -> &Allan {
        &self.noise
    }

    /// Blocks held in memory.
    #[cfg(test)]
    pub(crate) fn blocks_held(&self) -> usize {
        self.blocks.len()
    }

    /// Capacity of the block store, in blocks.
    #[cfg(test)]
    pub(crate) fn blocks_capacity(&self) -> usize {
        self.blocks.capacity()
    }
}
