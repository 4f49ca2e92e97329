//! What samples are summed into: a run's `Σ x·dt`, `Σ dt`, count and turn integrals
//! ([`Accum`]), and the run of one interval summed without its `dt` ([`EvenRun`]), the per-sample
//! hot path. Sub-blocks, blocks and batches are all [`Accum`]s.

use crate::calibration::Calibration;
use nalgebra::Vector3;

/// Sums over a run of samples.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub(super) struct Accum {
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
    pub(super) fn add(&mut self, dt: f64, gyro: &Vector3<f64>, accel: &Vector3<f64>) {
        let turn = gyro * dt;
        // α at the middle of the sample interval.
        self.inner += (self.gyro + turn * 0.5) * dt;
        self.weight += dt;
        self.gyro += turn;
        self.accel += accel * dt;
        self.samples += 1;
    }

    /// Adds another run that follows this one.
    pub(super) fn merge(&mut self, other: &Accum) {
        // The later run's α starts where this one's ends.
        self.inner += other.inner + self.gyro * other.weight;
        self.coning += other.coning + other.gyro.cross(&self.gyro);
        self.weight += other.weight;
        self.gyro += other.gyro;
        self.accel += other.accel;
        self.samples += other.samples;
    }

    /// Mean gyro rate, rad/s (zero for an empty run).
    pub(super) fn gyro_mean(&self) -> Vector3<f64> {
        if self.weight > 0.0 {
            self.gyro / self.weight
        } else {
            Vector3::zeros()
        }
    }

    /// Mean specific force, m/s² (zero for an empty run).
    pub(super) fn accel_mean(&self) -> Vector3<f64> {
        if self.weight > 0.0 {
            self.accel / self.weight
        } else {
            Vector3::zeros()
        }
    }

    /// These sums with a calibration applied, in the sum form of [`Calibration`]: once per
    /// sub-block instead of once per sample. The coning integral is not carried over (a
    /// sub-block has none).
    pub(super) fn calibrated(&self, cal: &Calibration) -> Accum {
        let w = self.weight;
        Accum {
            weight: w,
            gyro: cal.gyro_sum(&self.gyro, w),
            accel: cal.accel_sum(&self.accel, w),
            samples: self.samples,
            inner: cal.gyro_moment(&self.inner, w),
            coning: Vector3::zeros(),
        }
    }

    /// Mean of the run's own gyro integral `α` over the run, rad.
    pub(super) fn mean_turn(&self) -> Vector3<f64> {
        if self.weight > 0.0 {
            self.inner / self.weight
        } else {
            Vector3::zeros()
        }
    }
}

/// A run of samples of one interval `dt`, summed without `dt`: `Σω`, `Σf` and the nested
/// `Σₖ Σⱼ≤ₖ ωⱼ`. At its end it adds to the [`Accum`] it follows what [`Accum::add`] would have
/// added sample by sample, to rounding, with `dt` applied once: three additions a sample
/// instead of [`Accum::add`]'s products. The estimator sums all but the first sample of each
/// interval this way; a run ends where its sub-block closes or the interval changes, never
/// where a batch of input ends, so the sums do not depend on how the input was split.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub(super) struct EvenRun {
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
    pub(super) fn of(dt: f64) -> EvenRun {
        EvenRun {
            dt,
            ..EvenRun::default()
        }
    }

    /// Adds one sample's rate and specific force.
    #[inline(always)]
    pub(super) fn add(&mut self, gyro: &Vector3<f64>, accel: &Vector3<f64>) {
        self.rate += gyro;
        self.nested += self.rate;
        self.force += accel;
        self.samples += 1;
    }

    /// The weight `acc` (which the run follows) has with `n` samples of the run: the same
    /// expression as [`EvenRun::end_into`]'s, so that a close test on it agrees with the sums.
    #[inline(always)]
    pub(super) fn weight_after(&self, acc: &Accum, n: u64) -> f64 {
        // Through i64, one instruction where u64 → f64 takes several; no run gets near 2⁶².
        acc.weight + n.min(1 << 62) as i64 as f64 * self.dt
    }

    /// Adds the run to `acc`, which it follows, and empties it.
    pub(super) fn end_into(&mut self, acc: &mut Accum) {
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
