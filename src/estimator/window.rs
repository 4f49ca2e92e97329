//! Block sums and their statistics: what the estimator keeps instead of samples.
//!
//! Samples are summed into [`Accum`]s (a block's `Σ x·dt`, `Σ dt`, count, and two integrals of
//! the turn within the block that sway compensation needs). Completed blocks are kept in a
//! sliding window, or merged into one running [`BlockStats`] when the window is unbounded, so
//! memory is O(window / block), never O(samples).

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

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
    /// `∫ α dt`, with `α(t)` the gyro integral from the start of the run: rad·s. Its mean over
    /// the run, `inner / weight`, places the run's mean accelerometer direction in time.
    pub inner: Vector3<f64>,
    /// `∫ ω × α dt`, rad: the coning integral, which takes the part of a horizontal sway that
    /// leaks into a fixed vertical axis out of the noise estimate. Summed at the resolution of
    /// the runs merged into this one (sub-blocks of 0.1 s), not per sample: within 0.1 s a
    /// sway's coning is a few percent of a navigation gyro's noise, and the per-sample cross
    /// product would be the costliest part of the hot path.
    pub coning: Vector3<f64>,
}

impl Accum {
    /// Adds one sample's rates over `dt`: the definition of the sums. (The estimator adds the
    /// first sample of each interval this way, and the rest a run at a time, [`EvenRun`],
    /// which comes to the same to rounding.)
    #[inline]
    pub fn add(&mut self, dt: f64, gyro: &Vector3<f64>, accel: &Vector3<f64>) {
        let turn = gyro * dt;
        // α at the middle of the sample interval.
        self.inner += (self.gyro + turn * 0.5) * dt;
        self.weight += dt;
        self.gyro += turn;
        self.accel += accel * dt;
        self.samples += 1;
    }

    /// Adds another run that follows this one.
    pub fn merge(&mut self, other: &Accum) {
        // The later run's α starts where this one's ends.
        self.inner += other.inner + self.gyro * other.weight;
        self.coning += other.coning + other.gyro.cross(&self.gyro);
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

    /// These sums with a calibration applied. Calibration is linear (`M (x − b)`), so it can be
    /// applied to the sums of a run instead of to each sample: once per sub-block instead of a
    /// thousand times. The coning integral is not carried over (a sub-block has none).
    pub fn calibrated(&self, cal: &crate::calibration::Calibration) -> Accum {
        let w = self.weight;
        Accum {
            weight: w,
            gyro: cal.gyro_matrix * (self.gyro - cal.gyro_bias * w),
            accel: cal.accel_matrix * (self.accel - cal.accel_bias * w),
            samples: self.samples,
            // ∫ M (α − b t) dt = M (∫ α dt − b w² / 2).
            inner: cal.gyro_matrix * (self.inner - cal.gyro_bias * (w * w / 2.0)),
            coning: Vector3::zeros(),
        }
    }

    /// Mean of the run's own gyro integral `α` over the run, rad.
    pub fn mean_turn(&self) -> Vector3<f64> {
        if self.weight > 0.0 {
            self.inner / self.weight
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

/// A run of samples of one interval `dt`, summed without `dt`: `Σω`, `Σf` and the nested
/// `Σₖ Σⱼ≤ₖ ωⱼ`. At its end it adds to the [`Accum`] it follows what [`Accum::add`] would have
/// added sample by sample, to rounding, with `dt` applied once: three additions a sample
/// instead of [`Accum::add`]'s products. The estimator sums all but the first sample of each
/// interval this way; a run ends where its sub-block closes or the interval changes, never
/// where a batch of input ends, so the sums do not depend on how the input was split.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EvenRun {
    /// The interval of every sample of the run, seconds.
    pub dt: f64,
    /// Samples in the run.
    pub samples: u64,
    /// `Σ ω`, rad/s.
    rate: Vector3<f64>,
    /// `Σₖ Σⱼ≤ₖ ωⱼ`, rad/s: gives `∫ α dt` over the run.
    nested: Vector3<f64>,
    /// `Σ f`, m/s².
    force: Vector3<f64>,
}

impl EvenRun {
    /// An empty run of samples of interval `dt`.
    pub fn of(dt: f64) -> EvenRun {
        EvenRun {
            dt,
            ..EvenRun::default()
        }
    }

    /// Adds one sample's rate and specific force.
    #[inline(always)]
    pub fn add(&mut self, gyro: &Vector3<f64>, accel: &Vector3<f64>) {
        self.rate += gyro;
        self.nested += self.rate;
        self.force += accel;
        self.samples += 1;
    }

    /// The weight `acc` (which the run follows) has with `n` samples of the run: the same
    /// expression as [`EvenRun::end_into`]'s, so that a close test on it agrees with the sums.
    #[inline(always)]
    pub fn weight_after(&self, acc: &Accum, n: u64) -> f64 {
        // Through i64, one instruction where u64 → f64 takes several; no run gets near 2⁶².
        acc.weight + n.min(1 << 62) as i64 as f64 * self.dt
    }

    /// Adds the run to `acc`, which it follows, and empties it.
    pub fn end_into(&mut self, acc: &mut Accum) {
        if self.samples == 0 {
            return;
        }
        let (n, dt) = (self.samples as f64, self.dt);
        // α at sample k (at the middle of its interval) is G₀ + dt Σⱼ<ₖ ωⱼ + dt ωₖ / 2, with G₀
        // the gyro integral before the run, so ∫ α dt = G₀ n dt + dt² (Σₖ Σⱼ≤ₖ ωⱼ − Σ ω / 2).
        acc.inner += acc.gyro * (n * dt) + (self.nested - self.rate * 0.5) * (dt * dt);
        acc.weight = self.weight_after(acc, self.samples);
        acc.gyro += self.rate * dt;
        acc.accel += self.force * dt;
        acc.samples += self.samples;
        *self = EvenRun::of(dt);
    }
}

/// Weighted statistics of block means (West's incremental algorithm, weights = block seconds):
/// the window mean, and the covariance of that mean estimated from the spread of the blocks
/// (physics §4), which does not assume white noise at the sample rate. Also the sums a sway
/// compensation needs ([`SwaySums`]).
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
    /// Sums over blocks for the sway regression.
    pub sway: SwaySums,
    /// The blocks' sway-proof vertical rates.
    pub vertical: VerticalRates,
}

/// Weighted sums over blocks, each block `k` at its mean time `tₖ` (seconds from the first
/// block's start) with `Cₖ` the raw gyro integral from the start to that time and `uₖ` its
/// accelerometer direction. All linear in the blocks, so they add up in an unbounded window, and
/// a sliding one takes its oldest block out and moves its origin; the final mean rate and up
/// direction are applied afterwards.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SwaySums {
    /// Seconds so far (the next block starts here).
    pub elapsed: f64,
    /// Raw gyro integral so far, rad.
    pub turned: Vector3<f64>,
    /// `Σ w t`.
    pub t: f64,
    /// `Σ w t²`.
    pub tt: f64,
    /// `Σ w C`.
    pub c: Vector3<f64>,
    /// `Σ w t C`.
    pub tc: Vector3<f64>,
    /// `Σ w C Cᵀ`.
    pub cc: Matrix3<f64>,
    /// `Σ w u`.
    pub u: Vector3<f64>,
    /// `Σ w t u`.
    pub tu: Vector3<f64>,
}

/// Most batches [`VerticalBatches`] keeps; when full, neighbours merge and batches double.
pub const MAX_VERTICAL_BATCHES: usize = 32;

/// The turn about the vertical, summed in batches of consecutive blocks that double in length
/// as the window grows, so that there are always 16 to 32 of them.
///
/// Why batches, not blocks: a rocking vehicle also turns a little about the vertical (two tilts
/// in sequence make a small yaw, the coning), a bounded jitter whose variance falls as 1/L² with
/// the averaging length L, against 1/L for white noise. Over 1 s blocks it can be half the white
/// noise of a navigation-grade gyro; over the longer batches it fades, while 16–32 batches keep
/// the estimate's own spread small.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VerticalBatches {
    /// (seconds, vertical turn) of each full batch.
    batches: [(f64, f64); MAX_VERTICAL_BATCHES],
    full: usize,
    /// Blocks per batch.
    len: usize,
    /// The batch being filled: seconds, turn, blocks.
    pending: (f64, f64, usize),
}

impl VerticalBatches {
    /// Of a run of blocks, each given by its seconds and [`vertical_turn`]: the batches that
    /// [`VerticalBatches::push`]ing them in turn makes (the same grouping; the same sums to
    /// rounding, each batch summed in order where pushing merges pairs), in one pass of
    /// additions once their number is known. A sliding window makes its batches this way at
    /// every block close under sway.
    pub fn of<I>(blocks: I) -> Self
    where
        I: IntoIterator<Item = (f64, f64)>,
        I::IntoIter: Clone,
    {
        let blocks = blocks.into_iter().filter(|(weight, _)| *weight > 0.0);
        let n = blocks.clone().count();
        // Pushing doubles the batches' length each time they would reach the most kept.
        let mut len = 1;
        while n / len >= MAX_VERTICAL_BATCHES {
            len *= 2;
        }
        let mut v = VerticalBatches {
            len,
            ..VerticalBatches::default()
        };
        for (weight, turn) in blocks {
            v.pending = (v.pending.0 + weight, v.pending.1 + turn, v.pending.2 + 1);
            if v.pending.2 == len {
                v.batches[v.full] = (v.pending.0, v.pending.1);
                v.full += 1;
                v.pending = (0.0, 0.0, 0);
            }
        }
        v
    }

    /// Adds the next block, given by its seconds and [`vertical_turn`].
    pub fn push(&mut self, weight: f64, turn: f64) {
        if weight <= 0.0 {
            return;
        }
        self.len = self.len.max(1);
        self.pending.0 += weight;
        self.pending.1 += turn;
        self.pending.2 += 1;
        if self.pending.2 < self.len {
            return;
        }
        self.batches[self.full] = (self.pending.0, self.pending.1);
        self.full += 1;
        self.pending = (0.0, 0.0, 0);
        if self.full == MAX_VERTICAL_BATCHES {
            for i in 0..MAX_VERTICAL_BATCHES / 2 {
                let (a, b) = (self.batches[2 * i], self.batches[2 * i + 1]);
                self.batches[i] = (a.0 + b.0, a.1 + b.1);
            }
            self.full = MAX_VERTICAL_BATCHES / 2;
            self.len *= 2;
        }
    }

    /// Variance of the window's mean vertical rate from the spread of the batch rates (the
    /// partial batch included, by its weight): `N_g² / T` with the slow coning yaw of a rocking
    /// vehicle faded. `None` under 2 batches.
    pub fn variance_of_mean(&self) -> Option<f64> {
        let partial = (self.pending.2 > 0).then_some((self.pending.0, self.pending.1));
        let all = self.batches[..self.full].iter().copied().chain(partial);
        let (mut n, mut total, mut mean, mut m2) = (0usize, 0.0, 0.0, 0.0);
        for (w, turn) in all.filter(|(w, _)| *w > 0.0) {
            let rate = turn / w;
            n += 1;
            total += w;
            let delta = rate - mean;
            mean += delta * w / total;
            m2 += w * delta * (rate - mean);
        }
        (n >= 2).then(|| m2 / ((n - 1) as f64 * total))
    }
}

fn unit(v: &Vector3<f64>) -> Vector3<f64> {
    let n = v.norm();
    if n > 0.0 { v / n } else { Vector3::zeros() }
}

impl SwaySums {
    fn push(&mut self, block: &Accum) {
        let w = block.weight;
        let t = self.elapsed + w / 2.0;
        let c = self.turned + block.mean_turn();
        let u = unit(&block.accel);
        self.t += w * t;
        self.tt += w * t * t;
        self.c += c * w;
        self.tc += c * (w * t);
        self.cc += (c * c.transpose()) * w;
        self.u += u * w;
        self.tu += u * (w * t);
        self.elapsed += w;
        self.turned += block.gyro;
    }

    /// Takes out `block`, the first of the run, and moves the origin of time and turn to the
    /// start of the next.
    fn remove_front(&mut self, block: &Accum) {
        let w = block.weight;
        let (t, c, u) = (w / 2.0, block.mean_turn(), unit(&block.accel));
        self.t -= w * t;
        self.tt -= w * t * t;
        self.c -= c * w;
        self.tc -= c * (w * t);
        self.cc -= (c * c.transpose()) * w;
        self.u -= u * w;
        self.tu -= u * (w * t);
        // Every remaining block's t falls by d = w and its C by g = the block's turn.
        let rest = self.elapsed - w;
        let (d, g) = (-w, -block.gyro);
        self.tt += 2.0 * d * self.t + d * d * rest;
        self.tc += self.c * d + g * self.t + g * (d * rest);
        self.cc += g * self.c.transpose() + self.c * g.transpose() + (g * g.transpose()) * rest;
        self.t += d * rest;
        self.c += g * rest;
        self.tu += self.u * d;
        self.elapsed = rest;
        self.turned -= block.gyro;
    }
}

/// The turn of a block about its own measured vertical, rad, with the coning leak taken out:
/// a sway about horizontal axes does not reach it (to first order). The gyro along u, corrected
/// for the block's coning: a horizontal sway turns about axes that are horizontal at each
/// instant, not about one fixed axis.
pub fn vertical_turn(block: &Accum) -> f64 {
    let u = unit(&block.accel);
    block.gyro.dot(&u) - u.dot(&(block.coning - block.gyro.cross(&block.mean_turn())))
}

/// Weighted Welford of the blocks' vertical rates ([`vertical_turn`] / seconds), which a
/// sliding window can also take blocks out of: (count, seconds, mean, Σ w (r − r̄)²).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VerticalRates(usize, f64, f64, f64);

impl VerticalRates {
    fn push(&mut self, block: &Accum) {
        let (w, rate) = (block.weight, vertical_turn(block) / block.weight);
        let VerticalRates(n, total, mean, m2) = self;
        *n += 1;
        *total += w;
        let delta = rate - *mean;
        *mean += delta * w / *total;
        *m2 += w * delta * (rate - *mean);
    }

    fn remove(&mut self, block: &Accum) {
        let (w, rate) = (block.weight, vertical_turn(block) / block.weight);
        let VerticalRates(n, total, mean, m2) = self;
        if *n <= 1 {
            *self = VerticalRates::default();
            return;
        }
        let rest = *total - w;
        let mean_rest = (*mean * *total - rate * w) / rest;
        *m2 -= w * (rate - mean_rest) * (rate - *mean);
        *n -= 1;
        *total = rest;
        *mean = mean_rest;
    }

    /// Variance of the window's mean vertical rate from single blocks: `N_g² / T`, with many
    /// degrees of freedom, but a rocking vehicle's slow coning yaw inflates it (see
    /// [`VerticalBatches`]); the sway test uses it as a conservative noise level.
    pub fn variance_of_mean(&self) -> Option<f64> {
        let VerticalRates(n, total, _, m2) = *self;
        (n >= 2).then(|| m2.max(0.0) / ((n - 1) as f64 * total))
    }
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
        self.sway.push(block);
        self.vertical.push(block);
    }

    /// Takes out `block`, which must be the oldest block pushed and not yet removed (a sliding
    /// window's front): the exact inverse of [`Self::push`], up to rounding, which a caller
    /// bounds by recomputing with [`Self::of`] now and then.
    pub fn remove_front(&mut self, block: &Accum) {
        if block.weight <= 0.0 {
            return;
        }
        if self.blocks <= 1 {
            *self = BlockStats::default();
            return;
        }
        let x = block.mean6();
        let rest = self.weight - block.weight;
        let mean_rest = (self.mean * self.weight - x * block.weight) / rest;
        let delta = x - mean_rest;
        self.scatter -= (delta * delta.transpose()) * (block.weight * rest / self.weight);
        self.mean = mean_rest;
        self.weight = rest;
        self.blocks -= 1;
        self.samples -= block.samples;
        self.sway.remove_front(block);
        self.vertical.remove(block);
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
    fn merged_runs_keep_the_turn_integrals() {
        // Samples added one by one, or in two runs merged, give the same α sums.
        let rate = |i: usize| {
            Vector3::new(
                (i as f64 * 0.3).sin(),
                (i as f64 * 0.7).cos(),
                0.1 * i as f64,
            )
        };
        let mut whole = Accum::default();
        let (mut a, mut b) = (Accum::default(), Accum::default());
        for i in 0..20 {
            whole.add(0.01, &rate(i), &Vector3::z());
            if i < 8 {
                a.add(0.01, &rate(i), &Vector3::z())
            } else {
                b.add(0.01, &rate(i), &Vector3::z())
            }
        }
        let b_gyro = b.gyro;
        let a_gyro = a.gyro;
        a.merge(&b);
        assert!((a.inner - whole.inner).norm() < 1e-15);
        assert!((a.gyro - whole.gyro).norm() < 1e-15);
        // The coning of a merge: the later run turning on top of the earlier one's α.
        assert!((a.coning - b_gyro.cross(&a_gyro)).norm() < 1e-15);
    }

    #[test]
    fn removing_the_front_block_is_the_inverse_of_pushing_it() {
        let blocks: Vec<Accum> = (0..12)
            .map(|i| {
                let mut a = Accum::default();
                for k in 0..10 {
                    let x = (i * 10 + k) as f64;
                    a.add(
                        0.1,
                        &Vector3::new(1e-4 * x.sin(), 2e-5 * x.cos(), 7e-5),
                        &Vector3::new(0.01 * x.cos(), -0.02, 9.8 + 1e-3 * x.sin()),
                    );
                }
                a
            })
            .collect();
        let mut sliding = BlockStats::of(&blocks[..5]);
        for i in 5..12 {
            sliding.push(&blocks[i]);
            sliding.remove_front(&blocks[i - 5]);
            let exact = BlockStats::of(&blocks[i - 4..=i]);
            assert_eq!(sliding.blocks, exact.blocks);
            assert!((sliding.weight - exact.weight).abs() < 1e-12);
            assert!((sliding.mean() - exact.mean()).norm() < 1e-12);
            let (a, b) = (
                sliding.covariance_of_mean().unwrap(),
                exact.covariance_of_mean().unwrap(),
            );
            assert!((a - b).norm() <= 1e-9 * b.norm(), "{a}\n{b}");
            let (s, e) = (&sliding.sway, &exact.sway);
            assert!((s.t - e.t).abs() < 1e-9 && (s.tt - e.tt).abs() < 1e-9);
            assert!((s.c - e.c).norm() < 1e-12 && (s.tc - e.tc).norm() < 1e-12);
            assert!((s.cc - e.cc).norm() < 1e-15 && (s.tu - e.tu).norm() < 1e-9);
            assert!((s.turned - e.turned).norm() < 1e-15 && (s.elapsed - e.elapsed).abs() < 1e-12);
        }
    }

    #[test]
    fn one_block_has_no_covariance() {
        assert!(
            BlockStats::of(&[block(1.0, 1.0, 1.0)])
                .covariance_of_mean()
                .is_none()
        );
    }

    #[test]
    fn a_run_ends_into_the_sums_adding_each_sample_makes() {
        // A sub-block already part full, so that the run's α starts from a turn.
        let rate = |i: usize| Vector3::new((i as f64 * 0.3).sin(), 0.2, -0.01 * i as f64);
        let force = |i: usize| Vector3::new(0.1, (i as f64 * 0.5).cos(), 9.8);
        let mut each = Accum::default();
        for i in 0..7 {
            each.add(0.01, &rate(i), &force(i));
        }
        let mut summed = each;
        let mut run = EvenRun::of(2e-3);
        for i in 7..57 {
            each.add(2e-3, &rate(i), &force(i));
            run.add(&rate(i), &force(i));
        }
        // The close test's weight is the one the run ends with, exactly.
        let weight = summed.weight + run.samples as f64 * 2e-3;
        assert_eq!(run.weight_after(&summed, run.samples), weight);
        run.end_into(&mut summed);
        assert_eq!(summed.weight, weight);
        assert_eq!(
            (run.samples, run.dt),
            (0, 2e-3),
            "emptied, keeping its interval"
        );
        assert_eq!(summed.samples, each.samples);
        assert!((summed.weight - each.weight).abs() < 1e-15);
        assert!((summed.gyro - each.gyro).norm() < 1e-15 * each.gyro.norm());
        assert!((summed.accel - each.accel).norm() < 1e-15 * each.accel.norm());
        assert!((summed.inner - each.inner).norm() < 1e-14 * each.inner.norm());
        // An empty run adds nothing.
        let before = summed;
        EvenRun::of(1.0).end_into(&mut summed);
        assert_eq!(summed, before);
    }

    #[test]
    fn batches_of_blocks_group_them_as_pushing_them_does() {
        let turn = |i: usize| 1e-5 * (i as f64 * 0.9).sin() + 1e-7;
        for n in 0..300 {
            let blocks: Vec<(f64, f64)> = (0..n)
                .map(|i| {
                    (
                        if i % 17 == 5 {
                            0.0
                        } else {
                            1.0 + 0.01 * (i % 3) as f64
                        },
                        turn(i),
                    )
                })
                .collect();
            let mut pushed = VerticalBatches::default();
            for &(w, t) in &blocks {
                pushed.push(w, t);
            }
            let of = VerticalBatches::of(blocks.iter().copied());
            assert_eq!(
                (of.full, of.pending.2),
                (pushed.full, pushed.pending.2),
                "{n}"
            );
            if n > 0 {
                assert_eq!(of.len, pushed.len, "{n}");
            }
            let close = |a: (f64, f64), b: (f64, f64)| {
                (a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-18
            };
            for k in 0..of.full {
                assert!(close(of.batches[k], pushed.batches[k]), "{n} {k}");
            }
            assert!(close(
                (of.pending.0, of.pending.1),
                (pushed.pending.0, pushed.pending.1)
            ));
            match (of.variance_of_mean(), pushed.variance_of_mean()) {
                (Some(a), Some(b)) => assert!((a - b).abs() <= 1e-9 * b, "{n}: {a} {b}"),
                (a, b) => assert_eq!(a.is_some(), b.is_some(), "{n}"),
            }
        }
    }
}
