//! The one type every layer shares: an IMU sample in SI units, body axes.
//!
//! Decoders produce [`Sample`]s, [`crate::calibration`] corrects them in place and the
//! [`crate::estimator`] averages them. Rates and increments are carried the same way: as the
//! mean rate over the interval the sample covers (`dt_s`). An increment device's `Δθ` becomes
//! `Δθ / dt`, so the estimator's window mean `Σ(x·dt) / Σdt` is exactly `ΣΔθ / ΣΔt` (METHOD.md §5).

use nalgebra::Vector3;

/// How long a sample flagged invalid by the device keeps the `sensor_status` fault up, seconds
/// of device time.
pub(crate) const SENSOR_FAULT_HOLD_S: f64 = 1.0;

/// One IMU sample, decoded to SI units, body axes: decoders produce them, [`Calibration`]
/// corrects them in place and the [`Estimator`](crate::Estimator) averages them. Rates and
/// increments are carried the same way, as the mean rate over the interval the sample covers
/// (`dt_s`): an increment device's `Δθ` becomes `Δθ / dt`, so the estimator's window mean
/// `Σ(x·dt) / Σdt` is exactly `ΣΔθ / ΣΔt` (METHOD.md §5).
///
/// [`Calibration`]: crate::Calibration
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// End of the interval the sample covers, seconds, on the device's clock (timestamp, counter
    /// or sequence × period) when it has one. Any origin; increases from sample to sample.
    pub time_s: f64,
    /// Length of the interval the sample covers, seconds. The estimator weights by it; a sample
    /// with `dt_s <= 0` carries no weight.
    pub dt_s: f64,
    /// Mean angular rate over `dt_s`, rad/s.
    pub gyro: Vector3<f64>,
    /// Mean specific force over `dt_s`, m/s² (points up at rest).
    pub accel: Vector3<f64>,
    /// What the device says of its own channels.
    pub status: DeviceStatus,
}

impl Sample {
    /// A sample with all channels valid.
    pub fn new(time_s: f64, dt_s: f64, gyro: Vector3<f64>, accel: Vector3<f64>) -> Self {
        Sample {
            time_s,
            dt_s,
            gyro,
            accel,
            status: DeviceStatus::OK,
        }
    }
}

/// The device's own view of its channels, per axis (x, y, z): a channel is valid or flagged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DeviceStatus {
    /// One bit per channel: bits 0–2 gyro x, y, z, bits 4–6 accelerometer x, y, z, set when
    /// valid (the KVH's own layout). One byte, so the hot path copies and tests one byte.
    valid: u8,
    /// The raw status word as the device sent it (protocol-specific; 0 where there is none).
    pub raw: u32,
}

impl DeviceStatus {
    /// The bits of every channel valid.
    const ALL: u8 = 0x77;

    /// Every channel valid.
    pub(crate) const OK: DeviceStatus = DeviceStatus {
        valid: Self::ALL,
        raw: 0,
    };

    /// A status from the channels' flags and the raw word.
    pub const fn new(gyro_valid: [bool; 3], accel_valid: [bool; 3], raw: u32) -> DeviceStatus {
        let mut valid = 0;
        let mut i = 0;
        while i < 3 {
            valid |= (gyro_valid[i] as u8) << i | (accel_valid[i] as u8) << (4 + i);
            i += 1;
        }
        DeviceStatus { valid, raw }
    }

    /// Gyro channels x, y, z reported valid.
    pub(crate) fn gyro_valid(&self) -> [bool; 3] {
        [0, 1, 2].map(|i| self.valid & (1 << i) != 0)
    }

    /// Accelerometer channels x, y, z reported valid.
    pub(crate) fn accel_valid(&self) -> [bool; 3] {
        [4, 5, 6].map(|i| self.valid & (1 << i) != 0)
    }

    /// Flags gyro channel `axis` (0, 1, 2) valid or not: the tests' way to a bad sample.
    #[cfg(test)]
    pub(crate) fn set_gyro_valid(&mut self, axis: usize, valid: bool) {
        let bit = axis.min(2);
        self.valid = self.valid & !(1 << bit) | (valid as u8) << bit;
    }

    /// The channels flagged invalid, one bit each: bits 0–2 gyro x, y, z, bits 3–5
    /// accelerometer x, y, z (the sample stream's order); 0 when all are valid.
    #[inline(always)]
    pub fn invalid_mask(&self) -> u8 {
        let invalid = !self.valid & Self::ALL;
        invalid & 0x07 | (invalid >> 1) & 0x38
    }

    /// True when every gyro and accelerometer channel is valid. All three axes of both triads
    /// are used by the latitude, so one invalid channel spoils the sample.
    #[inline(always)]
    pub(crate) fn all_valid(&self) -> bool {
        self.valid == Self::ALL
    }
}

impl Default for DeviceStatus {
    fn default() -> Self {
        DeviceStatus::OK
    }
}

/// One thing a device sends that the estimator uses: a sample, or the verdict of the device's
/// built-in test (KVH extended BIT messages). `Copy`: no allocation, no drop glue.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Record {
    /// An IMU sample, in SI units.
    Sample(Sample),
    /// A built-in-test report: `passed` is false when any test failed, which raises the
    /// `sensor_status` fault until a passing report.
    SelfTest {
        /// Every test passed.
        passed: bool,
    },
}

#[cfg(test)]
mod tests {
    use super::DeviceStatus;

    #[test]
    fn the_invalid_mask_names_each_channel_once() {
        assert_eq!(DeviceStatus::OK.invalid_mask(), 0);
        let gyro_y = DeviceStatus::new([true, false, true], [true; 3], 0);
        assert_eq!(gyro_y.invalid_mask(), 0b000_010);
        let accel_z = DeviceStatus::new([true; 3], [true, true, false], 0);
        assert_eq!(accel_z.invalid_mask(), 0b100_000);
        assert_eq!(
            DeviceStatus::new([false; 3], [false; 3], 0).invalid_mask(),
            0x3f
        );
    }
}
