//! Weighted statistics of the window's block means: the mean gyro and accelerometer vectors and
//! the covariance of that mean from the blocks' spread (METHOD.md §4), plus the sums the sway
//! analysis (`sway.rs`) reads. Blocks can be pushed and the oldest taken out, for a sliding
//! window.

use super::sums::Accum;
use super::vertical::{VerticalRates, unit};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// A 6-vector: gyro mean (rad/s) then accelerometer mean (m/s²).
pub(super) type Vec6 = SVector<f64, 6>;
/// A 6×6 covariance of [`Vec6`]s.
pub(super) type Mat6 = SMatrix<f64, 6, 6>;

/// Weighted statistics of block means (West's incremental algorithm, weights = block seconds):
/// the window mean, and the covariance of that mean estimated from the spread of the blocks
/// (METHOD.md §4), which does not assume white noise at the sample rate. Also the sums a sway
/// compensation needs ([`SwaySums`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub(super) struct BlockStats {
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

impl BlockStats {
    /// Adds one block.
    pub(super) fn push(&mut self, block: &Accum) {
        if block.weight <= 0.0 {
            return;
        }
        let x = mean6(block);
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
    /// window's front), `next` the block after it: the exact inverse of [`Self::push`], up to
    /// rounding, which a caller bounds by recomputing with [`Self::of`] now and then.
    pub(super) fn remove_front(&mut self, block: &Accum, next: Option<&Accum>) {
        if block.weight <= 0.0 {
            return;
        }
        if self.blocks <= 1 {
            *self = BlockStats::default();
            return;
        }
        let x = mean6(block);
        let rest = self.weight - block.weight;
        let mean_rest = (self.mean * self.weight - x * block.weight) / rest;
        let delta = x - mean_rest;
        self.scatter -= (delta * delta.transpose()) * (block.weight * rest / self.weight);
        self.mean = mean_rest;
        self.weight = rest;
        self.blocks -= 1;
        self.samples -= block.samples;
        self.sway.remove_front(block, next);
        self.vertical.remove(block);
    }

    /// The statistics of a run of blocks.
    pub(super) fn of<'a>(blocks: impl IntoIterator<Item = &'a Accum>) -> Self {
        let mut s = BlockStats::default();
        for b in blocks {
            s.push(b);
        }
        s
    }

    /// Weighted mean of the block means: the window's mean gyro and accelerometer vectors.
    pub(super) fn mean(&self) -> Vec6 {
        self.mean
    }

    /// Covariance of [`Self::mean`]: `Σ wₖ (mₖ − m̄)(mₖ − m̄)ᵀ / ((n − 1) W)`, which for equal
    /// blocks is the spread of the block means divided by their number. `None` under 2 blocks.
    pub(super) fn covariance_of_mean(&self) -> Option<Mat6> {
        (self.blocks >= 2).then(|| self.scatter / ((self.blocks - 1) as f64 * self.weight))
    }
}

/// Weighted sums over blocks, each block `k` at its mean time `tₖ` (seconds from the first
/// block's start) with `Cₖ` the raw gyro integral from the start to that time and `uₖ` its
/// accelerometer direction. All linear in the blocks, so they add up in an unbounded window, and
/// a sliding one takes its oldest block out and moves its origin; the final mean rate and up
/// direction are applied afterwards.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub(super) struct SwaySums {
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
    /// Sums over consecutive blocks' steps ([`step`]): their block-to-block noise, which the
    /// base's motion does not reach in the difference of the two tilts.
    pub steps: StepSums,
    /// The last block (for the next step).
    pub last: Accum,
}

impl SwaySums {
    pub(super) fn push(&mut self, block: &Accum) {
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
        if self.elapsed > 0.0 {
            self.steps.add(&step(&self.last, block), 1.0);
        }
        self.last = *block;
        self.elapsed += w;
        self.turned += block.gyro;
    }

    /// Takes out `block`, the first of the run (`next` the one after it), and moves the origin
    /// of time and turn to the start of the next.
    pub(super) fn remove_front(&mut self, block: &Accum, next: Option<&Accum>) {
        let w = block.weight;
        let (t, c, u) = (w / 2.0, block.mean_turn(), unit(&block.accel));
        if let Some(next) = next.filter(|_| self.steps.n > 0.5) {
            self.steps.add(&step(block, next), -1.0);
        }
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

/// From one block's mean time to the next's: seconds, gyro integral (rad) and change of the
/// accelerometers' direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Step {
    dt: f64,
    turn: Vector3<f64>,
    du: Vector3<f64>,
}

/// The step from block `a` to the block `b` that follows it.
fn step(a: &Accum, b: &Accum) -> Step {
    Step {
        dt: (a.weight + b.weight) / 2.0,
        turn: a.gyro - a.mean_turn() + b.mean_turn(),
        du: unit(&b.accel) - unit(&a.accel),
    }
}

/// Second moments of the [`Step`]s between consecutive blocks, from which the mean square of
/// the steps of the tilt difference `d` (module `sway`) follows once the window's mean rate and
/// up are known.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub(super) struct StepSums {
    /// Number of steps (a float: it is added and taken out like the rest).
    pub n: f64,
    /// `Σ Δt²`.
    pub tt: f64,
    /// `Σ Δt ΔC`.
    pub tc: Vector3<f64>,
    /// `Σ ΔC ΔCᵀ`.
    pub cc: Matrix3<f64>,
    /// `Σ Δu ΔCᵀ`.
    pub uc: Matrix3<f64>,
    /// `Σ Δu Δuᵀ`.
    pub uu: Matrix3<f64>,
    /// `Σ Δt Δu`.
    pub tu: Vector3<f64>,
}

impl StepSums {
    fn add(&mut self, s: &Step, sign: f64) {
        self.n += sign;
        self.tt += sign * s.dt * s.dt;
        self.tc += s.turn * (sign * s.dt);
        self.cc += (s.turn * s.turn.transpose()) * sign;
        self.uc += (s.du * s.turn.transpose()) * sign;
        self.uu += (s.du * s.du.transpose()) * sign;
        self.tu += s.du * (sign * s.dt);
    }

    /// `Σ |P (ΔC − ω Δt) + ū × Δu|²`: the steps of `d` with rate `omega`, up `up` and `p` the
    /// projection on the horizontal.
    pub(super) fn d_square(
        &self,
        omega: &Vector3<f64>,
        up: &Vector3<f64>,
        p: &Matrix3<f64>,
    ) -> f64 {
        let pw = p * omega;
        let gyro = (p * self.cc).trace() - 2.0 * pw.dot(&self.tc) + pw.dot(omega) * self.tt;
        let accel = (p * self.uu).trace();
        // Σ (ū × Δu) · P (ΔC − ω Δt) = −Σ Δuᵀ [ū]× (ΔC − ω Δt), ū × Δu being horizontal.
        let cross = up.cross_matrix();
        let mixed = -((cross * self.uc.transpose()).trace() - self.tu.dot(&(cross * omega)));
        gyro + accel + 2.0 * mixed
    }
}

/// A block's two means as one 6-vector.
fn mean6(block: &Accum) -> Vec6 {
    let (g, a) = (block.gyro_mean(), block.accel_mean());
    Vec6::from_column_slice(&[g.x, g.y, g.z, a.x, a.y, a.z])
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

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
    fn the_steps_of_d_from_the_sums_are_the_steps_of_d() {
        let blocks: Vec<Accum> = (0..8)
            .map(|i| {
                let mut a = Accum::default();
                for k in 0..10 {
                    let x = (i * 10 + k) as f64;
                    a.add(
                        0.1 + 0.01 * (x * 0.3).sin(),
                        &Vector3::new(1e-4 * x.sin(), 2e-5 * x.cos(), 7e-5),
                        &Vector3::new(0.01 * x.cos(), -0.02 + 0.003 * x.sin(), 9.8),
                    );
                }
                a
            })
            .collect();
        let sums = BlockStats::of(&blocks).sway;
        let (omega, up) = (
            Vector3::new(3e-5, -1e-5, 6e-5),
            Vector3::new(0.01, -0.02, 1.0),
        );
        let up = up.normalize();
        let p = Matrix3::identity() - up * up.transpose();
        // Each block at its mean time and mean gyro integral, as the sway sums place it.
        let (mut t0, mut c0) = (0.0, Vector3::zeros());
        let d: Vec<Vector3<f64>> = blocks
            .iter()
            .map(|b| {
                let (t, c) = (t0 + b.weight / 2.0, c0 + b.mean_turn());
                t0 += b.weight;
                c0 += b.gyro;
                p * (c - omega * t) - unit(&b.accel).cross(&up)
            })
            .collect();
        let direct: f64 = d.windows(2).map(|w| (w[1] - w[0]).norm_squared()).sum();
        let from_sums = sums.steps.d_square(&omega, &up, &p);
        assert!(
            (from_sums / direct - 1.0).abs() < 1e-9,
            "{from_sums} vs {direct}"
        );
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
            sliding.remove_front(&blocks[i - 5], Some(&blocks[i - 4]));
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
            let (a, b) = (&s.steps, &e.steps);
            assert!((a.n - b.n).abs() < 1e-12 && (a.tt - b.tt).abs() < 1e-12);
            assert!((a.cc - b.cc).norm() < 1e-15 && (a.uu - b.uu).norm() < 1e-15);
            assert!((a.uc - b.uc).norm() < 1e-15 && (a.tc - b.tc).norm() < 1e-12);
            assert!((a.tu - b.tu).norm() < 1e-12);
            assert_eq!(s.last, e.last);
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
}
