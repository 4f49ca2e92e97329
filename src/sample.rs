//! The one type every layer shares: an IMU sample in SI units, body axes.
//!
//! Decoders produce [`Sample`]s, [`crate::calibration`] corrects them in place and the
//! [`crate::estimator`] averages them. Rates and increments are carried the same way: as the
//! mean rate over the interval the sample covers (`dt_s`). An increment device's `Δθ` becomes
//! `Δθ / dt`, so the estimator's window mean `Σ(x·dt) / Σdt` is exactly `ΣΔθ / ΣΔt` (physics §5).

use nalgebra::Vector3;

/// One IMU sample, decoded to SI units.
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
    /// The device's sequence number or counter, where the frame has one.
    pub sequence: Option<u32>,
}

impl Sample {
    /// A sample with all channels valid and no sequence number.
    pub fn new(time_s: f64, dt_s: f64, gyro: Vector3<f64>, accel: Vector3<f64>) -> Self {
        Sample {
            time_s,
            dt_s,
            gyro,
            accel,
            status: DeviceStatus::OK,
            sequence: None,
        }
    }
}

/// The device's own view of its channels, per axis (x, y, z).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DeviceStatus {
    /// Gyro channel x, y, z reported valid.
    pub gyro_valid: [bool; 3],
    /// Accelerometer channel x, y, z reported valid.
    pub accel_valid: [bool; 3],
    /// The raw status word as the device sent it (protocol-specific; 0 where there is none).
    pub raw: u32,
}

impl DeviceStatus {
    /// Every channel valid.
    pub const OK: DeviceStatus = DeviceStatus {
        gyro_valid: [true; 3],
        accel_valid: [true; 3],
        raw: 0,
    };

    /// True when every gyro and accelerometer channel is valid. All three axes of both triads
    /// are used by the latitude, so one invalid channel spoils the sample.
    pub fn all_valid(&self) -> bool {
        let (g, a) = (self.gyro_valid, self.accel_valid);
        g[0] & g[1] & g[2] & a[0] & a[1] & a[2]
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
