//! gyrolat-proto: the messages of `gyrolatd`'s socket protocol (INTERFACE.md §3), as the daemon
//! writes them and a client reads them: one type for both sides, so that a field cannot be
//! added on one and forgotten on the other.
//!
//! The protocol is newline-delimited JSON on a Unix socket, one object a line, at most
//! [`MAX_LINE`] bytes, every server object with a `class`: [`Version`] on connect, then a
//! [`Latitude`] report per `[publish] interval_s`, `ACK` and `ERROR` replies to requests, and,
//! for a client that asks, the calibrated samples ([`SamplesInfo`], [`SampleBatch`], lines of up
//! to [`MAX_SAMPLE_LINE`] bytes). This crate only holds the types and needs serde alone; `gyrolat-client` speaks the socket with
//! them, and `gyrolat-core` computes the [`Estimate`] a report carries.
//!
//! Reading is lenient in the way a client of a newer daemon needs: a field a report leaves out
//! takes its empty value, and a field this version does not know is kept, in
//! [`Latitude::extra`], never an error.
#![warn(missing_docs, unreachable_pub)]

mod estimate;
mod samples;

pub use estimate::{ConvergedBy, Estimate, Fault, Faults, HEADING_VALID_SIGMA_DEG, Status};
pub use samples::{
    CHANNELS, Decimation, ImuSample, MAX_DECIMATE, MAX_SAMPLE_LINE, MAX_SAMPLES_PER_LINE,
    SampleBatch, SampleNoise, SamplesInfo,
};
use serde::{Deserialize, Serialize};

/// Longest line either side may send, bytes, without the newline; the sample stream's own lines
/// may be up to [`MAX_SAMPLE_LINE`].
pub const MAX_LINE: usize = 4096;
/// Protocol version, major: changes that break clients.
pub const PROTO_MAJOR: u32 = 1;
/// Protocol version, minor: how many times the protocol has gained something since 1.0 (keys,
/// fields, requests, replies; INTERFACE.md §5 lists each step). A client may rely on what its
/// minor had, and ignores what it does not know.
pub const PROTO_MINOR: u32 = 4;

/// `{"class":"VERSION",...}`, the first line on every connection.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Version {
    /// `"VERSION"`.
    pub class: String,
    /// The daemon's release, e.g. `"0.1.0"`.
    pub release: String,
    /// [`PROTO_MAJOR`] of the daemon: a client built for another major must not read on.
    pub proto_major: u32,
    /// [`PROTO_MINOR`] of the daemon.
    pub proto_minor: u32,
}

impl Version {
    /// This crate's version, for a daemon of `release`.
    pub fn ours(release: &str) -> Version {
        Version {
            class: "VERSION".into(),
            release: release.into(),
            proto_major: PROTO_MAJOR,
            proto_minor: PROTO_MINOR,
        }
    }
}

/// The `frames` object of a report.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct Frames {
    /// Frames decoded and used.
    pub good: u64,
    /// Frames seen but unusable (CRC, length, unknown id, parse).
    pub bad: u64,
    /// Samples lost, from sequence gaps, and frames the kernel dropped (`overrun`).
    pub dropped: u64,
}

/// The `restored` object of a report: the last converged result from before the daemon's start,
/// its age, and whether the fresh estimate agrees with it within [`Self::AGREE_SIGMAS`]
/// combined σ (`null` until the fresh one has converged).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RestoredReport {
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Its σ, degrees.
    pub sigma_deg: f64,
    /// The heading then, degrees.
    pub heading_deg: Option<f64>,
    /// Seconds since it was last converged.
    pub age_s: f64,
    /// Whether the fresh estimate agrees; `None` until it can tell.
    pub agrees: Option<bool>,
}

impl RestoredReport {
    /// Agreement within this many combined σ.
    pub const AGREE_SIGMAS: f64 = 3.0;
}

/// The `device` object of a report: what the IMU says of itself, as its frames carry it
/// (PROTOCOLS.md describes each device's fields). The fault list's `sensor_status` says that
/// something is wrong; this says what.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Device {
    /// The decoder: `"kvh1750"`, `"stim300"`, `"text"`, `"dbc"` or `"simulator"`.
    pub kind: String,
    /// The channels the device flagged invalid within the last second of its own time (the
    /// hold of the `sensor_status` fault), each of `gyro_x`, `gyro_y`, `gyro_z`, `accel_x`,
    /// `accel_y`, `accel_z`.
    pub invalid: Vec<String>,
    /// The latest status word as the device sent it (KVH: the status byte; STIM300: its groups'
    /// status bytes, gyro in bits 0–7, accelerometer 8–15, inclinometer 16–23, temperatures and
    /// AUX 24–31; DBC: the status signal); `None` where the format has none. Not `status`, which
    /// is the report's own.
    pub status_word: Option<u32>,
    /// What that status word says beyond the channels' flags, e.g. `"gyro: overload"` (STIM300).
    pub conditions: Vec<String>,
    /// The device's temperature, °C: the KVH's own field; the STIM300's gyro temperatures'
    /// mean; `None` before one came or where the format has none.
    pub temperature_c: Option<f64>,
    /// Each sensor's temperature, °C, where the device sends one per sensor (STIM300:
    /// `gyro_x` … `accel_z`, `incl_x` … `incl_z`, for the groups its datagram has).
    pub temperatures_c: Option<std::collections::BTreeMap<String, f64>>,
    /// The latest built-in test the device reported (KVH extended BIT); `None` before one.
    pub bit: Option<Bit>,
}

/// A built-in-test report, in a [`Device`].
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct Bit {
    /// Every test passed.
    pub passed: bool,
    /// Which message: `"bit"` (`?bit`, 6 result bytes) or `"bit2"` (`?bit,2`, 8).
    pub message: String,
    /// The tests that failed, numbered as the KVH manual's tables do: result byte × 8 + bit.
    pub failed_tests: Vec<u32>,
}

/// The `gnss` object of a report: gpsd's latest fix beside the inertial latitude, and whether
/// the two agree. A GNSS fix that disagrees is not a fault of the inertial estimate: a spoofer
/// can move a GNSS position, not the Earth's rotation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Gnss {
    /// The fix's latitude, degrees.
    pub lat_deg: f64,
    /// GNSS less inertial, degrees; `None` without an inertial latitude.
    pub diff_deg: Option<f64>,
    /// `diff_deg` over the combined σ (the inertial σ and gpsd's `epy`, where it gives one).
    pub z: Option<f64>,
    /// `|z|` at most 4; `None` while the inertial estimate is not `converged`.
    pub consistent: Option<bool>,
    /// Seconds since the fix came.
    pub age_s: f64,
}

/// A `LATITUDE` report, as sent and as a client reads it: the estimate under its own field
/// names (INTERFACE.md §3), with the report's time, the frame counts and two renderings for
/// people (`lat_dms`, `advice`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Latitude {
    /// `"LATITUDE"`.
    pub class: String,
    /// RFC 3339 UTC time of the report.
    pub time: String,
    /// The estimate: `status`, `lat_deg`, `sigma_deg` and the rest.
    #[serde(flatten)]
    pub estimate: Estimate,
    /// Latitude as degrees, minutes, seconds and hemisphere.
    #[serde(default)]
    pub lat_dms: Option<String>,
    /// What would cut σ by more than half, e.g. `"turn about 180°"` (`advice_turn_deg` as
    /// text); null when nothing would; an addition.
    #[serde(default)]
    pub advice: Option<String>,
    /// Frame counts since start.
    #[serde(default)]
    pub frames: Frames,
    /// The last converged result from before the daemon's start, where its window did not go
    /// on (`[state]`); null when there is none; an addition.
    #[serde(default)]
    pub restored: Option<RestoredReport>,
    /// What the device says of itself; null before the first frame and while no source is
    /// open; an addition (`proto_minor` 2).
    #[serde(default)]
    pub device: Option<Device>,
    /// gpsd's latest fix and its agreement with the inertial latitude (`[gnss]`); null when
    /// off, while gpsd is not connected, or when its last fix is over 10 s old; an addition
    /// (`proto_minor` 3).
    #[serde(default)]
    pub gnss: Option<Gnss>,
    /// Fields of a newer daemon that this version does not know, as they came; empty from a
    /// daemon of this version (and sent as they are, so a report read and written again loses
    /// nothing).
    #[serde(flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_newer_report_reads_with_its_unknown_fields_kept() {
        let line = r#"{"class":"LATITUDE","time":"t","status":"converged","lat_deg":50.45,
            "sigma_deg":0.02,"faults":["gravity","from_the_future"],"frames":{"good":3},
            "sensors":{"temperature_c":71.0},"new_flag":true}"#;
        let r: Latitude = serde_json::from_str(line).unwrap();
        assert_eq!(r.estimate.status, Status::Converged);
        assert_eq!(r.estimate.lat_deg, Some(50.45));
        assert_eq!(
            r.estimate.faults.iter().collect::<Vec<_>>(),
            [Fault::Gravity]
        );
        assert_eq!(
            r.frames,
            Frames {
                good: 3,
                bad: 0,
                dropped: 0
            }
        );
        let mut keys: Vec<&str> = r.extra.keys().map(String::as_str).collect();
        keys.sort();
        assert_eq!(keys, ["new_flag", "sensors"]);
        assert_eq!(r.extra["sensors"]["temperature_c"], 71.0);
        // Written again, the unknown fields go with it.
        let again: serde_json::Value = serde_json::to_value(&r).unwrap();
        assert_eq!(again["new_flag"], true);
        assert_eq!(again["lat_deg"], 50.45);
    }

    #[test]
    fn version_reads_back() {
        let v = Version::ours("9.9.9");
        let line = serde_json::to_string(&v).unwrap();
        assert_eq!(
            line,
            format!(
                r#"{{"class":"VERSION","release":"9.9.9","proto_major":{PROTO_MAJOR},"proto_minor":{PROTO_MINOR}}}"#
            )
        );
        assert_eq!(serde_json::from_str::<Version>(&line).unwrap(), v);
    }
}
