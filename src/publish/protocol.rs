//! The socket protocol's messages as the daemon makes them (INTERFACE.md §3; their types are
//! `gyrolat-proto`'s, shared with the clients): newline-delimited JSON, one object a line, at
//! most [`MAX_LINE`] bytes, every server object with a `class`. Pure but for one reading: the
//! time of a report is an argument, and a GNSS fix's age is taken on the monotonic clock at the
//! call (a step of the wall clock must make a fix neither stale nor fresh).

use crate::estimator::{Estimate, Status};
use crate::frame::{DeviceHealth, FrameCounts};
use crate::gnss::{self, Fix};
use crate::physics::format_dms;
use serde::Serialize;
use std::time::SystemTime;
use tokio::time::Instant;

pub use super::samples::Subscription;
pub use gyrolat_proto::{
    Decimation, Frames, Latitude, MAX_DECIMATE, MAX_LINE, PROTO_MAJOR, PROTO_MINOR, RestoredReport,
    Version,
};

/// `{"class":"VERSION",...}`, sent on connect.
pub fn version_line() -> String {
    to_line(&Version::ours(env!("CARGO_PKG_VERSION")))
}

/// What a `LATITUDE` report is made from: the estimate as the daemon publishes it (its status
/// and faults already include the daemon's own view: source closed, stale), the frame counts,
/// and a result kept from before a restart.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Snapshot {
    /// The estimate.
    pub estimate: Estimate,
    /// Frame counts since start.
    pub frames: FrameCounts,
    /// The last converged result from before the start, where the window did not go on
    /// (`[state]`); shown beside the estimate, never instead of it.
    pub restored: Option<Restored>,
    /// What the device has said of itself; `None` while no source is open.
    pub device: Option<DeviceHealth>,
    /// gpsd's latest fix (`[gnss]`); `None` when off or not connected.
    pub(crate) gnss: Option<Fix>,
}

/// A converged result as `[state]` keeps it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct Restored {
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Its σ, degrees.
    pub sigma_deg: f64,
    /// The heading then, degrees; `None` where there was none.
    pub heading_deg: Option<f64>,
    /// When it was last converged, Unix seconds.
    pub at_unix_s: f64,
}

impl Restored {
    /// The estimate's result at `now`, if it is converged.
    pub fn of(e: &Estimate, now: SystemTime) -> Option<Restored> {
        match (e.status, e.lat_deg, e.sigma_deg) {
            (Status::Converged, Some(lat_deg), Some(sigma_deg)) => Some(Restored {
                lat_deg,
                sigma_deg,
                heading_deg: e.heading_deg,
                at_unix_s: unix_s(now),
            }),
            _ => None,
        }
    }
}

/// The `restored` object of a report at `time`: the kept result, its age, and whether the fresh
/// estimate agrees with it within [`RestoredReport::AGREE_SIGMAS`] combined σ.
fn restored_report(r: &Restored, e: &Estimate, time: SystemTime) -> RestoredReport {
    let agrees = match (e.status, e.lat_deg, e.sigma_deg) {
        (Status::Converged, Some(lat), Some(sigma)) => Some(
            (lat - r.lat_deg).abs()
                <= RestoredReport::AGREE_SIGMAS * (sigma.powi(2) + r.sigma_deg.powi(2)).sqrt(),
        ),
        _ => None,
    };
    RestoredReport {
        lat_deg: r.lat_deg,
        sigma_deg: r.sigma_deg,
        heading_deg: r.heading_deg,
        age_s: (unix_s(time) - r.at_unix_s).max(0.0),
        agrees,
    }
}

/// Seconds since the Unix epoch (negative before it).
pub fn unix_s(t: SystemTime) -> f64 {
    match t.duration_since(SystemTime::UNIX_EPOCH) {
        Ok(d) => d.as_secs_f64(),
        Err(e) => -e.duration().as_secs_f64(),
    }
}

impl Snapshot {
    /// No data yet.
    pub const EMPTY: Snapshot = Snapshot {
        estimate: Estimate::EMPTY,
        frames: FrameCounts {
            good: 0,
            crc: 0,
            length: 0,
            unknown_id: 0,
            parse: 0,
            garbage_bytes: 0,
            dropped: 0,
            bus_errors: 0,
            overrun: 0,
        },
        restored: None,
        device: None,
        gnss: None,
    };
}

/// The `LATITUDE` report for a snapshot at `time`; a GNSS fix's age is its age now, on the
/// monotonic clock.
pub fn latitude(s: &Snapshot, time: SystemTime) -> Latitude {
    let e = s.estimate;
    Latitude {
        class: "LATITUDE".into(),
        time: rfc3339(time),
        lat_dms: e.lat_deg.and_then(format_dms),
        advice: e.advice_turn_deg.map(advice),
        frames: Frames {
            good: s.frames.good,
            bad: s.frames.bad(),
            dropped: s.frames.lost(),
        },
        restored: s.restored.map(|r| restored_report(&r, &e, time)),
        estimate: e,
        device: s.device.map(|h| h.report()),
        // A fix's age is on the monotonic clock, now, not from `time`: a step of the wall clock
        // must make it neither stale nor fresh.
        gnss: s.gnss.and_then(|f| gnss::report(&f, &e, Instant::now())),
        extra: Default::default(),
    }
}

/// The advice for a turn of `deg` degrees.
fn advice(deg: f64) -> String {
    format!("turn about {deg:.0}°")
}

/// The `LATITUDE` line for a snapshot at `time`.
pub fn latitude_line(s: &Snapshot, time: SystemTime) -> String {
    to_line(&latitude(s, time))
}

/// `{"class":"ACK","cmd":...}`.
pub fn ack_line(cmd: &str) -> String {
    to_line(&serde_json::json!({"class": "ACK", "cmd": cmd}))
}

/// `{"class":"ERROR","message":...}`.
pub fn error_line(message: &str) -> String {
    to_line(&serde_json::json!({"class": "ERROR", "message": message}))
}

fn to_line<T: Serialize>(v: &T) -> String {
    // Only numbers that are finite (Options of f64 from the estimator) and strings go in, so
    // serialising cannot fail.
    serde_json::to_string(v).expect("protocol messages serialise")
}

/// A client's request.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Request {
    /// `{"cmd":"poll"}`: one `LATITUDE` now.
    Poll,
    /// `{"cmd":"reset"}`: averaging restarts.
    Reset,
    /// `{"cmd":"samples","decimate":N,"mode":"pick"|"mean"}`: the sample stream, from now on,
    /// as asked; `{"cmd":"samples","enable":false}` (`None`): no more of it.
    Samples(Option<Subscription>),
}

/// Why a request line was refused; the text goes into the `ERROR` reply.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum RequestError {
    /// Not JSON.
    #[error("invalid JSON: {0}")]
    Json(String),
    /// JSON, but not an object with a string `cmd`.
    #[error("a request is an object with a string \"cmd\", e.g. {{\"cmd\":\"poll\"}}")]
    Shape,
    /// A `cmd` the server does not know.
    #[error("unknown command {0:?} (poll, reset, samples)")]
    Unknown(String),
    /// A `samples` request whose options are wrong: what is.
    #[error("samples: {0}")]
    Samples(String),
    /// Over [`MAX_LINE`] bytes.
    #[error("request line longer than {MAX_LINE} bytes")]
    TooLong,
}

/// Parses one request line (without its newline).
pub fn parse_request(line: &str) -> Result<Request, RequestError> {
    if line.len() > MAX_LINE {
        return Err(RequestError::TooLong);
    }
    let v: serde_json::Value =
        serde_json::from_str(line).map_err(|e| RequestError::Json(e.to_string()))?;
    let cmd = v
        .get("cmd")
        .and_then(|c| c.as_str())
        .ok_or(RequestError::Shape)?;
    match cmd {
        "poll" => Ok(Request::Poll),
        "reset" => Ok(Request::Reset),
        "samples" => samples_request(&v).map_err(RequestError::Samples),
        other => Err(RequestError::Unknown(other.chars().take(64).collect())),
    }
}

/// A `samples` request's options: `enable` (true), `decimate` (1), `mode` (`"pick"`).
fn samples_request(v: &serde_json::Value) -> Result<Request, String> {
    match v.get("enable") {
        None => {}
        Some(serde_json::Value::Bool(true)) => {}
        Some(serde_json::Value::Bool(false)) => return Ok(Request::Samples(None)),
        Some(other) => return Err(format!("\"enable\" is true or false, not {other}")),
    }
    let decimate = match v.get("decimate") {
        None => 1,
        Some(d) => d.as_u64().ok_or_else(|| {
            format!("\"decimate\" is an integer from 1 to {MAX_DECIMATE}, not {d}")
        })?,
    };
    let mode = match v.get("mode") {
        None => Decimation::Pick,
        Some(m) => serde_json::from_value(m.clone())
            .map_err(|_| format!("\"mode\" is \"pick\" or \"mean\", not {m}"))?,
    };
    Subscription::new(decimate, mode).map(|s| Request::Samples(Some(s)))
}

/// RFC 3339 UTC with milliseconds: `2026-12-13T08:48:35.123Z`.
pub fn rfc3339(t: SystemTime) -> String {
    let t = time::OffsetDateTime::from(t);
    let format = time::macros::format_description!(
        "[year]-[month]-[day]T[hour]:[minute]:[second].[subsecond digits:3]Z"
    );
    t.format(&format)
        .unwrap_or_else(|_| "1970-01-01T00:00:00.000Z".into())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::{Fault, Faults, Status};
    use std::time::{Duration, UNIX_EPOCH};

    #[test]
    fn version() {
        let v: serde_json::Value = serde_json::from_str(&version_line()).unwrap();
        assert_eq!(v["class"], "VERSION");
        assert_eq!(v["release"], env!("CARGO_PKG_VERSION"));
        assert_eq!(v["proto_major"], 1);
        assert_eq!(v["proto_minor"], PROTO_MINOR);
        const { assert!(PROTO_MINOR >= 1, "fields were added since 1.0") };
    }

    /// The field names of the table under `heading` in INTERFACE.md (its first column, where a
    /// cell may name several: `` `roll_deg`, `pitch_deg` ``).
    fn documented(heading: &str) -> Vec<String> {
        let doc = include_str!("../../docs/INTERFACE.md");
        let section = doc
            .split("\n### ")
            .find(|s| s.starts_with(heading))
            .unwrap_or_else(|| panic!("INTERFACE.md has no section {heading}"));
        let mut names = Vec::new();
        for row in section.lines().filter(|l| l.starts_with("| `")) {
            let cell = row.split('|').nth(1).unwrap_or("");
            names.extend(
                cell.split(',')
                    .map(|n| n.trim().trim_matches('`').to_string()),
            );
        }
        names
    }

    /// Every key of a `LATITUDE` report, and of its `frames`, is in INTERFACE.md's table, and every
    /// key there is in the report: a field added, renamed or dropped without the contract fails
    /// here.
    #[test]
    fn latitude_keys_are_the_documented_ones() {
        let keys = |v: &serde_json::Value| -> Vec<String> {
            let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
            k.sort();
            k
        };
        let sorted = |mut v: Vec<String>| {
            v.sort();
            v
        };
        let line = latitude_line(&Snapshot::EMPTY, SystemTime::UNIX_EPOCH);
        let v: serde_json::Value = serde_json::from_str(&line).unwrap();
        assert_eq!(keys(&v), sorted(documented("`LATITUDE`")));
        assert_eq!(keys(&v["frames"]), sorted(documented("`frames`")));
        let with_device = Snapshot {
            device: Some(DeviceHealth::new(crate::frame::DeviceKind::Kvh1750)),
            ..Snapshot::EMPTY
        };
        let v: serde_json::Value =
            serde_json::from_str(&latitude_line(&with_device, SystemTime::UNIX_EPOCH)).unwrap();
        assert_eq!(keys(&v["device"]), sorted(documented("`device`")));
        let with_gnss = Snapshot {
            gnss: Some(Fix {
                lat_deg: 48.0,
                epy_m: None,
                received: Instant::now(),
            }),
            ..Snapshot::EMPTY
        };
        let v: serde_json::Value =
            serde_json::from_str(&latitude_line(&with_gnss, SystemTime::UNIX_EPOCH)).unwrap();
        assert_eq!(keys(&v["gnss"]), sorted(documented("`gnss`")));
    }

    #[test]
    fn latitude_fields() {
        let t = UNIX_EPOCH + Duration::from_millis(1_765_615_715_123);
        let empty = latitude_line(&Snapshot::EMPTY, t);
        let v: serde_json::Value = serde_json::from_str(&empty).unwrap();
        assert_eq!(v["class"], "LATITUDE");
        assert_eq!(v["time"], "2025-12-13T08:48:35.123Z");
        assert_eq!(v["status"], "no_data");
        assert!(v["lat_deg"].is_null() && v["lat_dms"].is_null() && v["sigma_deg"].is_null());
        assert!(
            v["eta_s"].is_null() && v["earth_rate_deg_h"].is_null() && v["gravity_m_s2"].is_null()
        );
        assert_eq!(v["window_s"], 0.0);
        assert_eq!(v["samples"], 0);
        assert_eq!(v["faults"], serde_json::json!([]));
        assert_eq!(
            v["frames"],
            serde_json::json!({"good": 0, "bad": 0, "dropped": 0})
        );

        let mut faults = Faults::default();
        faults.insert(Fault::Gravity);
        faults.insert(Fault::EarthRate);
        let s = Snapshot {
            estimate: Estimate {
                status: Status::Fault,
                lat_deg: Some(50.45),
                sigma_deg: Some(0.05),
                faults,
                ..Estimate::EMPTY
            },
            frames: FrameCounts {
                good: 10,
                crc: 2,
                parse: 1,
                dropped: 3,
                ..FrameCounts::default()
            },
            restored: None,
            device: None,
            gnss: None,
        };
        let v: serde_json::Value = serde_json::from_str(&latitude_line(&s, t)).unwrap();
        assert_eq!(v["status"], "fault");
        assert_eq!(v["lat_dms"], "50°27'00.0\"N");
        assert_eq!(v["faults"], serde_json::json!(["earth_rate", "gravity"]));
        assert_eq!(
            v["frames"],
            serde_json::json!({"good": 10, "bad": 3, "dropped": 3})
        );
        assert!(latitude_line(&s, t).len() < MAX_LINE);
    }

    /// `restored.agrees`: within 3 combined σ of a converged fresh estimate.
    #[test]
    fn a_restored_result_agrees_within_three_combined_sigma() {
        let kept = Restored {
            lat_deg: 10.0,
            sigma_deg: 0.03,
            heading_deg: Some(90.0),
            at_unix_s: 0.0,
        };
        let at = |lat: f64| {
            let e = Estimate {
                status: Status::Converged,
                lat_deg: Some(lat),
                sigma_deg: Some(0.04),
                ..Estimate::EMPTY
            };
            restored_report(&kept, &e, UNIX_EPOCH).agrees
        };
        // 3 × 0.05 = 0.15°.
        assert_eq!(at(10.14), Some(true));
        assert_eq!(at(9.84), Some(false));
    }

    #[test]
    fn a_report_reads_back_as_the_estimate_it_was_made_of() {
        let mut faults = Faults::default();
        faults.insert(Fault::Stale);
        let s = Snapshot {
            estimate: Estimate {
                status: Status::Converging,
                lat_deg: Some(-33.9),
                sigma_deg: Some(0.2),
                waited_out: true,
                faults,
                gyro_bias_deg_h: [Some(0.5), None, Some(-0.25)],
                advice_turn_deg: Some(180.0),
                gyro_residual_deg_h: Some([0.5, -1.0, 0.25]),
                ..Estimate::EMPTY
            },
            frames: FrameCounts::default(),
            restored: Some(Restored {
                lat_deg: -33.95,
                sigma_deg: 0.05,
                heading_deg: None,
                at_unix_s: -100.0,
            }),
            device: None,
            gnss: None,
        };
        let line = latitude_line(&s, UNIX_EPOCH);
        let read: Latitude = serde_json::from_str(&line).unwrap();
        assert_eq!(read.estimate, s.estimate);
        assert_eq!(read, latitude(&s, UNIX_EPOCH));
        let r = read.restored.unwrap();
        // Not converged yet: the fresh estimate cannot tell.
        assert_eq!((r.age_s, r.agrees), (100.0, None));
        assert_eq!(read.advice.as_deref(), Some("turn about 180°"));
        // A report from a daemon that sends fewer fields still reads, with the rest empty.
        let old: Latitude = serde_json::from_str(
            r#"{"class":"LATITUDE","time":"t","status":"no_data","lat_deg":null,"lat_dms":null,
                "sigma_deg":null,"window_s":0.0,"samples":0,"eta_s":null,"faults":["gravity","x"],
                "frames":{"good":0,"bad":0,"dropped":0}}"#,
        )
        .unwrap();
        assert_eq!(
            old.estimate.faults.iter().collect::<Vec<_>>(),
            [Fault::Gravity]
        );
        assert_eq!(old.estimate.positions, 0);
    }

    #[test]
    fn requests() {
        assert_eq!(parse_request(r#"{"cmd":"poll"}"#), Ok(Request::Poll));
        assert_eq!(
            parse_request(r#" {"cmd" : "reset", "x": 1} "#),
            Ok(Request::Reset)
        );
        assert!(matches!(
            parse_request("{cmd:poll}"),
            Err(RequestError::Json(_))
        ));
        assert_eq!(parse_request(r#"{"cmd":5}"#), Err(RequestError::Shape));
        assert_eq!(parse_request(r#"["poll"]"#), Err(RequestError::Shape));
        assert_eq!(
            parse_request(r#"{"cmd":"fly"}"#),
            Err(RequestError::Unknown("fly".into()))
        );
        assert_eq!(
            parse_request(&"x".repeat(MAX_LINE + 1)),
            Err(RequestError::TooLong)
        );
        let err = error_line(&RequestError::Unknown("fly".into()).to_string());
        let v: serde_json::Value = serde_json::from_str(&err).unwrap();
        assert_eq!(v["class"], "ERROR");
        assert!(v["message"].as_str().unwrap().contains("fly"));
        assert_eq!(ack_line("reset"), r#"{"class":"ACK","cmd":"reset"}"#);
    }

    #[test]
    fn sample_requests() {
        let sub = |decimate, mode| Ok(Request::Samples(Some(Subscription { decimate, mode })));
        assert_eq!(
            parse_request(r#"{"cmd":"samples"}"#),
            sub(1, Decimation::Pick)
        );
        assert_eq!(
            parse_request(r#"{"cmd":"samples","decimate":10,"mode":"mean"}"#),
            sub(10, Decimation::Mean)
        );
        assert_eq!(
            parse_request(r#"{"cmd":"samples","enable":false,"decimate":0}"#),
            Ok(Request::Samples(None))
        );
        for (bad, says) in [
            (
                r#"{"cmd":"samples","decimate":0}"#,
                "from 1 to 10000, not 0",
            ),
            (r#"{"cmd":"samples","decimate":2.5}"#, "not 2.5"),
            (r#"{"cmd":"samples","decimate":10001}"#, "not 10001"),
            (
                r#"{"cmd":"samples","mode":"median"}"#,
                "\"pick\" or \"mean\", not \"median\"",
            ),
            (r#"{"cmd":"samples","enable":"yes"}"#, "true or false"),
        ] {
            match parse_request(bad) {
                Err(RequestError::Samples(why)) => assert!(why.contains(says), "{bad}: {why}"),
                other => panic!("{bad}: {other:?}"),
            }
        }
    }
}
