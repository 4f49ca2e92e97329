//! The turn about the vertical, which a sway about horizontal axes does not reach: each
//! block's [`vertical_turn`], and the noise level of the window's mean vertical rate from it,
//! block by block ([`VerticalRates`]), against which the sway analysis tests the gyros' wander.

use super::sums::Accum;
use nalgebra::Vector3;

/// The turn of a block about its own measured vertical, rad, with the coning leak taken out:
/// a sway about horizontal axes does not reach it (to first order). The gyro along u, corrected
/// for the block's coning: a horizontal sway turns about axes that are horizontal at each
/// instant, not about one fixed axis.
pub(super) fn vertical_turn(block: &Accum) -> f64 {
    let u = unit(&block.accel);
    block.gyro.dot(&u) - u.dot(&(block.coning - block.gyro.cross(&block.mean_turn())))
}

/// Weighted Welford of the blocks' vertical rates ([`vertical_turn`] / seconds), which a
/// sliding window can also take blocks out of: (count, seconds, mean, Σ w (r − r̄)²).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub(super) struct VerticalRates(usize, f64, f64, f64);

impl VerticalRates {
    pub(crate) fn push(&mut self, block: &Accum) {
        let (w, rate) = (block.weight, vertical_turn(block) / block.weight);
        let VerticalRates(n, total, mean, m2) = self;
        *n += 1;
        *total += w;
        let delta = rate - *mean;
        *mean += delta * w / *total;
        *m2 += w * delta * (rate - *mean);
    }

    pub(crate) fn remove(&mut self, block: &Accum) {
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
    /// degrees of freedom, but a rocking vehicle's slow coning yaw and any vibration inflate it;
    /// the sway test uses it as a conservative noise level (σ comes from module `noise`).
    pub(super) fn variance_of_mean(&self) -> Option<f64> {
        let VerticalRates(n, total, _, m2) = *self;
        (n >= 2).then(|| m2.max(0.0) / ((n - 1) as f64 * total))
    }
}

/// `v / |v|`, or zero.
pub(crate) fn unit(v: &Vector3<f64>) -> Vector3<f64> {
    let n = v.norm();
    if n > 0.0 { v / n } else { Vector3::zeros() }
}
