//! Block sums and their statistics: what the estimator keeps instead of samples.
//!
//! Samples are summed into [`Accum`]s (a block's `Σ x·dt`, `Σ dt`, count). Completed blocks are
//! kept in a sliding window, or merged into one running [`BlockStats`] when the window is
//! unbounded, so memory is O(window / block), never O(samples).

use nalgebra::{SMatrix, SVector, Vector3};

/// A 6-vector: gyro mean (rad/s) then accelerometer mean (m/s²).
pub type Vec6 = SVector<f64, 6>;
/// A 6×6 covariance of [`Vec6`]s.
pub type Mat6 = SMatrix<f64, 6, 6>;

/// Sums over a run of samples.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Accum {
    /// `Σ dt`, seconds.
    pub weight: f64,
    /// `Σ ω dt`, rad.
    pub gyro: Vector3<f64>,
    /// `Σ f dt`, m/s.
    pub accel: Vector3<f64>,
    /// Number of samples.
    pub samples: u64,
}

impl Accum {
    /// Adds one sample's rates over `dt`.
    #[inline]
    pub fn add(&mut self, dt: f64, gyro: &Vector3<f64>, accel: &Vector3<f64>) {
        self.weight += dt;
        self.gyro += gyro * dt;
        self.accel += accel * dt;
        self.samples += 1;
    }

    /// Adds another run.
    pub fn merge(&mut self, other: &Accum) {
        self.weight += other.weight;
        self.gyro += other.gyro;
        self.accel += other.accel;
        self.samples += other.samples;
    }

    /// Mean gyro rate, rad/s (zero for an empty run).
    pub fn gyro_mean(&self) -> Vector3<f64> {
        if self.weight > 0.0 {
            self.gyro / self.weight
        } else {
            Vector3::zeros()
        }
    }

    /// Mean specific force, m/s² (zero for an empty run).
    pub fn accel_mean(&self) -> Vector3<f64> {
        if self.weight > 0.0 {
            self.accel / self.weight
        } else {
            Vector3::zeros()
        }
    }

    /// Both means as one 6-vector.
    pub fn mean6(&self) -> Vec6 {
        let (g, a) = (self.gyro_mean(), self.accel_mean());
        Vec6::from_column_slice(&[g.x, g.y, g.z, a.x, a.y, a.z])
    }
}

/// Weighted statistics of block means (West's incremental algorithm, weights = block seconds):
/// the window mean, and the covariance of that mean estimated from the spread of the blocks
/// (physics §4), which does not assume white noise at the sample rate.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BlockStats {
    /// Number of blocks.
    pub blocks: usize,
    /// Total seconds.
    pub weight: f64,
    /// Total samples.
    pub samples: u64,
    mean: Vec6,
    /// `Σ wₖ (mₖ − m̄)(mₖ − m̄)ᵀ`.
    scatter: Mat6,
}

impl BlockStats {
    /// Adds one block.
    pub fn push(&mut self, block: &Accum) {
        if block.weight <= 0.0 {
            return;
        }
        let x = block.mean6();
        self.blocks += 1;
        self.samples += block.samples;
        self.weight += block.weight;
        let delta = x - self.mean;
        self.mean += delta * (block.weight / self.weight);
        self.scatter += (delta * (x - self.mean).transpose()) * block.weight;
    }

    /// The statistics of a run of blocks.
    pub fn of<'a>(blocks: impl IntoIterator<Item = &'a Accum>) -> Self {
        let mut s = BlockStats::default();
        for b in blocks {
            s.push(b);
        }
        s
    }

    /// Weighted mean of the block means: the window's mean gyro and accelerometer vectors.
    pub fn mean(&self) -> Vec6 {
        self.mean
    }

    /// Covariance of [`Self::mean`]: `Σ wₖ (mₖ − m̄)(mₖ − m̄)ᵀ / ((n − 1) W)`, which for equal
    /// blocks is the spread of the block means divided by their number. `None` under 2 blocks.
    pub fn covariance_of_mean(&self) -> Option<Mat6> {
        (self.blocks >= 2).then(|| self.scatter / ((self.blocks - 1) as f64 * self.weight))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn block(g: f64, a: f64, w: f64) -> Accum {
        let mut acc = Accum::default();
        acc.add(w, &Vector3::new(g, 0.0, 0.0), &Vector3::new(0.0, 0.0, a));
        acc
    }

    #[test]
    fn equal_blocks_give_spread_over_n() {
        let xs = [1.0, 2.0, 4.0, 7.0];
        let blocks: Vec<_> = xs.iter().map(|&x| block(x, -x, 1.0)).collect();
        let s = BlockStats::of(&blocks);
        let mean = xs.iter().sum::<f64>() / 4.0;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 3.0;
        assert!((s.mean()[0] - mean).abs() < 1e-12);
        let c = s.covariance_of_mean().unwrap();
        assert!((c[(0, 0)] - var / 4.0).abs() < 1e-12);
        assert!((c[(5, 5)] - var / 4.0).abs() < 1e-12);
        assert!((c[(0, 5)] + var / 4.0).abs() < 1e-12);
        assert_eq!(s.samples, 4);
    }

    #[test]
    fn stable_for_a_large_offset() {
        // Earth rate sits on a large constant: the naive Σx² − n x̄² would lose it all.
        let blocks: Vec<_> = (0..1000)
            .map(|i| block(1e3 + if i % 2 == 0 { 1e-6 } else { -1e-6 }, 9.8, 1.0))
            .collect();
        let c = BlockStats::of(&blocks).covariance_of_mean().unwrap();
        let want = 1e-12 * 1000.0 / 999.0 / 1000.0;
        assert!((c[(0, 0)] / want - 1.0).abs() < 1e-3, "{}", c[(0, 0)]);
    }

    #[test]
    fn one_block_has_no_covariance() {
        assert!(
            BlockStats::of(&[block(1.0, 1.0, 1.0)])
                .covariance_of_mean()
                .is_none()
        );
    }
}
