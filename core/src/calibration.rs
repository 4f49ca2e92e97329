//! Calibration: `calibrated = M (decoded − b)` for each sensor triad (METHOD.md §6).
//!
//! `b` is a bias in the sensor's units, `M` a 3×3 matrix holding scale factors, axis
//! misalignment and, if wanted, the mounting rotation. It is linear, so the estimator applies it
//! to the sums of each sub-block (the sum form below: once per 0.1 s instead of once per
//! sample); [`Calibration::apply`] is the per-sample definition the sum form is tested against.

use crate::physics::deg_h_to_rad_s;
use crate::sample::Sample;
use nalgebra::{Matrix3, Vector3};

/// The calibration of both triads, in SI units.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Calibration {
    /// Gyro bias, rad/s.
    pub gyro_bias: Vector3<f64>,
    /// Gyro matrix.
    pub gyro_matrix: Matrix3<f64>,
    /// Accelerometer bias, m/s².
    pub accel_bias: Vector3<f64>,
    /// Accelerometer matrix.
    pub accel_matrix: Matrix3<f64>,
}

/// No correction.
impl Default for Calibration {
    fn default() -> Self {
        Calibration::IDENTITY
    }
}

impl Calibration {
    /// No correction, as a constant.
    pub(crate) const IDENTITY: Calibration = Calibration {
        gyro_bias: Vector3::new(0.0, 0.0, 0.0),
        gyro_matrix: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        accel_bias: Vector3::new(0.0, 0.0, 0.0),
        accel_matrix: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
    };

    /// From the `[calibration]` keys: the gyro bias in °/h, the accelerometer bias in m/s²,
    /// matrices as rows.
    pub fn from_config(
        gyro_bias_deg_h: [f64; 3],
        gyro_matrix: [[f64; 3]; 3],
        accel_bias_m_s2: [f64; 3],
        accel_matrix: [[f64; 3]; 3],
    ) -> Self {
        let rows = |m: [[f64; 3]; 3]| Matrix3::from_fn(|i, j| m[i][j]);
        Calibration {
            gyro_bias: Vector3::from(gyro_bias_deg_h).map(deg_h_to_rad_s),
            gyro_matrix: rows(gyro_matrix),
            accel_bias: Vector3::from(accel_bias_m_s2),
            accel_matrix: rows(accel_matrix),
        }
    }

    /// Corrects a sample in place: the definition.
    #[inline]
    pub fn apply(&self, sample: &mut Sample) {
        sample.gyro = self.gyro_matrix * (sample.gyro - self.gyro_bias);
        sample.accel = self.accel_matrix * (sample.accel - self.accel_bias);
    }

    /// The sum form for the gyros: `Σ M (ω − b) dt = M (Σ ω dt − b W)` over a run of `weight`
    /// W seconds.
    pub(crate) fn gyro_sum(&self, sum: &Vector3<f64>, weight: f64) -> Vector3<f64> {
        self.gyro_matrix * (sum - self.gyro_bias * weight)
    }

    /// The sum form for the accelerometers: `M (Σ f dt − b W)`.
    pub(crate) fn accel_sum(&self, sum: &Vector3<f64>, weight: f64) -> Vector3<f64> {
        self.accel_matrix * (sum - self.accel_bias * weight)
    }

    /// The sum form of the gyro integral's moment `∫ α dt` (α(t) the turn since the run's
    /// start): `∫ M (α − b t) dt = M (∫ α dt − b W² / 2)`.
    pub(crate) fn gyro_moment(&self, moment: &Vector3<f64>, weight: f64) -> Vector3<f64> {
        self.gyro_matrix * (moment - self.gyro_bias * (weight * weight / 2.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_changes_nothing() {
        let mut s = Sample::new(
            1.0,
            0.001,
            Vector3::new(1e-5, 2e-5, 3e-5),
            Vector3::new(0.1, 0.2, 9.8),
        );
        let before = s;
        Calibration::IDENTITY.apply(&mut s);
        assert_eq!(s, before);
    }

    #[test]
    fn bias_then_matrix() {
        let cal = Calibration::from_config(
            [3600.0 * 180.0 / std::f64::consts::PI, 0.0, 0.0], // 1 rad/s on x
            [[2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, 1.0]],
            [0.0, 0.0, 1.0],
            [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],
        );
        let mut s = Sample::new(
            0.0,
            1.0,
            Vector3::new(3.0, 5.0, 7.0),
            Vector3::new(1.0, 2.0, 4.0),
        );
        cal.apply(&mut s);
        // gyro: M (x - b) = M (2, 5, 7) = (4, 5, 12)
        assert!(
            (s.gyro - Vector3::new(4.0, 5.0, 12.0)).norm() < 1e-12,
            "{}",
            s.gyro
        );
        // accel: M (1, 2, 3) = (1, -3, 2)
        assert!(
            (s.accel - Vector3::new(1.0, -3.0, 2.0)).norm() < 1e-12,
            "{}",
            s.accel
        );
    }
}
