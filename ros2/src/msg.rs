//! The ROS 2 messages the bridge publishes, as serde types whose CDR form (RustDDS's serialiser)
//! is ROS 2's: each struct is the `.msg` definition's fields in its order, with its types
//! (`float64` → `f64`, `float64[9]` → `[f64; 9]`, `string` → `String`).

use serde::{Deserialize, Serialize};

/// `builtin_interfaces/msg/Time`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    /// Seconds since the Unix epoch.
    pub sec: i32,
    /// Nanoseconds past `sec`, below 10⁹.
    pub nanosec: u32,
}

impl Time {
    /// `ns` nanoseconds since the Unix epoch (a stamp before 1970 or after 2038 is clamped to
    /// what `int32` seconds hold).
    pub fn from_unix_ns(ns: i64) -> Time {
        let sec = ns.div_euclid(1_000_000_000);
        let nanosec = ns.rem_euclid(1_000_000_000) as u32;
        match i32::try_from(sec) {
            Ok(sec) => Time { sec, nanosec },
            Err(_) if sec < 0 => Time {
                sec: i32::MIN,
                nanosec: 0,
            },
            Err(_) => Time {
                sec: i32::MAX,
                nanosec: 999_999_999,
            },
        }
    }
}

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// When the data was taken.
    pub stamp: Time,
    /// The frame the data is in (REP 103, REP 105): `imu_link`.
    pub frame_id: String,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// The vector part, x.
    pub x: f64,
    /// The vector part, y.
    pub y: f64,
    /// The vector part, z.
    pub z: f64,
    /// The scalar part.
    pub w: f64,
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

impl From<[f64; 3]> for Vector3 {
    fn from([x, y, z]: [f64; 3]) -> Vector3 {
        Vector3 { x, y, z }
    }
}

/// `sensor_msgs/msg/Imu`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Imu {
    /// Stamp and frame.
    pub header: Header,
    /// The rotation from `header.frame_id` to ENU.
    pub orientation: Quaternion,
    /// Row-major, rad², about the fixed x, y, z axes; `[0] = -1`: no orientation.
    pub orientation_covariance: [f64; 9],
    /// rad/s.
    pub angular_velocity: Vector3,
    /// Row-major, rad²/s².
    pub angular_velocity_covariance: [f64; 9],
    /// Specific force, m/s².
    pub linear_acceleration: Vector3,
    /// Row-major, m²/s⁴.
    pub linear_acceleration_covariance: [f64; 9],
}

/// `gyrolat_msgs/msg/Latitude` (`ros2/gyrolat_msgs/msg/Latitude.msg`): the report, a null
/// number as NaN and a null text as "".
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Latitude {
    /// The report's time; the IMU's frame.
    pub header: Header,
    /// `no_data`, `moving`, `converging`, `converged` or `fault`.
    pub status: String,
    /// Degrees.
    pub latitude_deg: f64,
    /// 1σ, degrees.
    pub sigma_deg: f64,
    /// The σ more averaging can reach at best, degrees.
    pub sigma_floor_deg: f64,
    /// `target`, `floor`, or "" while not converged.
    pub converged_by: String,
    /// The true heading of the IMU's x axis, degrees.
    pub heading_deg: f64,
    /// Its 1σ, degrees.
    pub heading_sigma_deg: f64,
    /// Still positions combined.
    pub positions: u8,
    /// What would make it better, or "".
    pub advice: String,
}

/// `diagnostic_msgs/msg/KeyValue`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KeyValue {
    /// What the value is.
    pub key: String,
    /// The value, as text.
    pub value: String,
}

/// `diagnostic_msgs/msg/DiagnosticStatus`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    /// [`OK`], [`WARN`], [`ERROR`] (or `STALE`, 3, which aggregators set themselves).
    pub level: u8,
    /// What is checked: `<node>: latitude`.
    pub name: String,
    /// The status in a few words.
    pub message: String,
    /// The device: its decoder's kind (`kvh1750`), "" before the daemon said it.
    pub hardware_id: String,
    /// The values behind it.
    pub values: Vec<KeyValue>,
}

/// `diagnostic_msgs/msg/DiagnosticArray`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticArray {
    /// When the statuses were taken; no frame.
    pub header: Header,
    /// One per thing checked.
    pub status: Vec<DiagnosticStatus>,
}

/// `DiagnosticStatus.level`: all is well.
pub const OK: u8 = 0;
/// `DiagnosticStatus.level`: working, but not as it should in the end.
pub const WARN: u8 = 1;
/// `DiagnosticStatus.level`: not working.
pub const ERROR: u8 = 2;

/// The identity rotation, for a message that carries none.
pub const NO_ROTATION: Quaternion = Quaternion {
    x: 0.0,
    y: 0.0,
    z: 0.0,
    w: 1.0,
};

/// An orientation covariance that says "no orientation" (sensor_msgs/Imu's convention).
pub const NO_ORIENTATION: [f64; 9] = [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];

/// A row-major 3×3 covariance with `v` on its diagonal.
pub fn diagonal(v: [f64; 3]) -> [f64; 9] {
    [v[0], 0.0, 0.0, 0.0, v[1], 0.0, 0.0, 0.0, v[2]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stamp_splits_into_seconds_and_nanoseconds() {
        let t = Time::from_unix_ns(1_766_000_000_123_456_789);
        assert_eq!((t.sec, t.nanosec), (1_766_000_000, 123_456_789));
        let t = Time::from_unix_ns(-1);
        assert_eq!((t.sec, t.nanosec), (-1, 999_999_999));
        assert_eq!(Time::from_unix_ns(i64::MAX).sec, i32::MAX);
    }
}
