//! `/diagnostics`: the daemon's state as a `diagnostic_msgs/DiagnosticStatus`, for
//! `diagnostic_aggregator`, `rqt_robot_monitor` and whatever else watches a ROS 2 vehicle's health.
//! Pure: the bridge says what it knows of the daemon, and this says what level that is.

use crate::msg::{DiagnosticStatus, ERROR, KeyValue, OK, WARN};
use gyrolat_client::{Fault, Report, Status};

/// What the bridge knows of its link to the daemon when a status is due.
#[derive(Clone, Debug, PartialEq)]
pub enum Link {
    /// Connected, and reports come.
    Up,
    /// Connected, but no report for this long, s (the daemon hangs, or its host is frozen).
    Silent(f64),
    /// Not connected: why.
    Unreachable(String),
}

/// The status of the daemon seen over `link`, named `name`, from its latest `report` (if one
/// came), with `lost` samples the bridge did not read in time. ERROR when the daemon cannot be
/// heard, has no data or reports a fault; WARN while it converges (with its advice) or the
/// vehicle moves; OK once converged.
pub fn status(name: &str, link: &Link, report: Option<&Report>, lost: u64) -> DiagnosticStatus {
    let (level, message) = match (link, report) {
        (Link::Unreachable(why), _) => (ERROR, format!("gyrolatd unreachable: {why}")),
        (Link::Silent(s), _) => (ERROR, format!("no report from gyrolatd for {s:.0} s")),
        (Link::Up, None) => (WARN, "connected to gyrolatd, no report yet".to_owned()),
        (Link::Up, Some(r)) => level_of(r),
    };
    let mut values = report.map(values).unwrap_or_default();
    values.push(kv("samples_lost", lost.to_string()));
    let hardware_id = report
        .and_then(|r| r.device.as_ref())
        .map(|d| d.kind.clone())
        .unwrap_or_default();
    DiagnosticStatus {
        level,
        name: name.to_owned(),
        message,
        hardware_id,
        values,
    }
}

/// A report's level and its message.
fn level_of(r: &Report) -> (u8, String) {
    let e = &r.estimate;
    let advice = r
        .advice
        .as_deref()
        .map(|a| format!("; {a}"))
        .unwrap_or_default();
    match e.status {
        Status::Converged => {
            let (lat, sigma) = (
                e.lat_deg.unwrap_or(f64::NAN),
                e.sigma_deg.unwrap_or(f64::NAN),
            );
            (OK, format!("converged: {lat:.4}° ± {sigma:.4}°"))
        }
        Status::Converging => {
            let sigma = e
                .sigma_deg
                .map(|s| format!(", σ {s:.4}°"))
                .unwrap_or_default();
            let eta = e
                .eta_s
                .map(|s| format!(", about {s:.0} s more"))
                .unwrap_or_default();
            (WARN, format!("converging{sigma}{eta}{advice}"))
        }
        Status::Moving => (
            WARN,
            format!("moving: the average starts again once the vehicle is still{advice}"),
        ),
        Status::NoData => (ERROR, "no data from the IMU".to_owned()),
        Status::Fault => {
            let invalid = r.device.as_ref().map(|d| d.invalid.join(", "));
            let faults: Vec<String> = e
                .faults
                .iter()
                .map(|f| match (f, &invalid) {
                    (Fault::SensorStatus, Some(i)) if !i.is_empty() => {
                        format!("{} ({i} invalid)", f.as_str())
                    }
                    _ => f.as_str().to_owned(),
                })
                .collect();
            (ERROR, format!("fault: {}", faults.join(", ")))
        }
    }
}

fn kv(key: &str, value: String) -> KeyValue {
    KeyValue {
        key: key.to_owned(),
        value,
    }
}

/// A number as text, all its digits; "" for none.
fn number(v: Option<f64>) -> String {
    v.map(|v| v.to_string()).unwrap_or_default()
}

/// The report's values that matter to someone watching the vehicle, each as text ("" where the
/// report has none), in a fixed order.
fn values(r: &Report) -> Vec<KeyValue> {
    let e = &r.estimate;
    let faults: Vec<&str> = e.faults.iter().map(Fault::as_str).collect();
    let mut out = vec![
        kv("status", e.status.as_str().to_owned()),
        kv("latitude_deg", number(e.lat_deg)),
        kv("sigma_deg", number(e.sigma_deg)),
        kv("sigma_floor_deg", number(e.sigma_floor_deg)),
        kv(
            "converged_by",
            e.converged_by.map_or("", |c| c.as_str()).to_owned(),
        ),
        kv("eta_s", number(e.eta_s)),
        kv("window_s", e.window_s.to_string()),
        kv("positions", e.positions.to_string()),
        kv("heading_deg", number(e.valid_heading_deg())),
        kv("heading_sigma_deg", number(e.heading_sigma_deg)),
        kv("faults", faults.join(",")),
        kv("frames_good", r.frames.good.to_string()),
        kv("frames_bad", r.frames.bad.to_string()),
        kv("frames_dropped", r.frames.dropped.to_string()),
    ];
    let d = r.device.clone().unwrap_or_default();
    let bit = d.bit.as_ref().map_or(String::new(), |b| {
        if b.passed {
            "passed".to_owned()
        } else {
            let tests: Vec<String> = b.failed_tests.iter().map(u32::to_string).collect();
            format!("failed: tests {}", tests.join(","))
        }
    });
    out.extend([
        kv("device", d.kind),
        kv("invalid_channels", d.invalid.join(",")),
        kv(
            "status_word",
            d.status_word.map_or(String::new(), |w| format!("{w:#x}")),
        ),
        kv("conditions", d.conditions.join(", ")),
        kv("bit", bit),
        kv("temperature_c", number(d.temperature_c)),
    ]);
    let g = r.gnss.as_ref();
    out.extend([
        kv("gnss_latitude_deg", number(g.map(|g| g.lat_deg))),
        kv("gnss_diff_deg", number(g.and_then(|g| g.diff_deg))),
        kv(
            "gnss_consistent",
            g.and_then(|g| g.consistent)
                .map_or(String::new(), |c| c.to_string()),
        ),
        kv("advice", r.advice.clone().unwrap_or_default()),
    ]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(json: &str) -> Report {
        serde_json::from_str(json).unwrap()
    }

    fn value<'a>(s: &'a DiagnosticStatus, key: &str) -> &'a str {
        let kv = s.values.iter().find(|kv| kv.key == key);
        &kv.unwrap_or_else(|| panic!("no {key} in {s:?}")).value
    }

    /// Each status of the report has its level; a daemon that cannot be heard is an ERROR
    /// whatever its last report said.
    #[test]
    fn the_level_follows_the_status_and_the_link() {
        let converged = report(
            r#"{"class":"LATITUDE","time":"t","status":"converged","lat_deg":50.4512,
            "sigma_deg":0.0213,"faults":[],"frames":{"good":9,"bad":1,"dropped":0}}"#,
        );
        let s = status("gyrolat: latitude", &Link::Up, Some(&converged), 3);
        assert_eq!(s.level, OK, "{s:?}");
        assert_eq!(s.message, "converged: 50.4512° ± 0.0213°");
        assert_eq!(value(&s, "latitude_deg"), "50.4512");
        assert_eq!(value(&s, "frames_bad"), "1");
        assert_eq!(value(&s, "samples_lost"), "3");
        assert_eq!(value(&s, "gnss_consistent"), "");
        let converging = report(
            r#"{"class":"LATITUDE","time":"t","status":"converging","sigma_deg":0.5,
            "eta_s":120.0,"advice":"turn 180° and hold still","faults":[]}"#,
        );
        let s = status("n", &Link::Up, Some(&converging), 0);
        assert_eq!(s.level, WARN);
        assert_eq!(
            s.message,
            "converging, σ 0.5000°, about 120 s more; turn 180° and hold still"
        );
        let moving = report(r#"{"class":"LATITUDE","time":"t","status":"moving"}"#);
        assert_eq!(status("n", &Link::Up, Some(&moving), 0).level, WARN);
        let none = report(r#"{"class":"LATITUDE","time":"t","status":"no_data"}"#);
        assert_eq!(status("n", &Link::Up, Some(&none), 0).level, ERROR);
        let fault = report(
            r#"{"class":"LATITUDE","time":"t","status":"fault","faults":["sensor_status"],
            "device":{"kind":"kvh1750","invalid":["gyro_z"],"status_word":115,
            "temperature_c":71.0,"bit":{"passed":false,"message":"bit","failed_tests":[11]}}}"#,
        );
        let s = status("n", &Link::Up, Some(&fault), 0);
        assert_eq!((s.level, s.hardware_id.as_str()), (ERROR, "kvh1750"));
        assert_eq!(s.message, "fault: sensor_status (gyro_z invalid)");
        assert_eq!(value(&s, "status_word"), "0x73");
        assert_eq!(value(&s, "bit"), "failed: tests 11");
        assert_eq!(value(&s, "temperature_c"), "71");
        for link in [Link::Silent(7.2), Link::Unreachable("no socket".into())] {
            let s = status("n", &link, Some(&converged), 0);
            assert_eq!(s.level, ERROR, "{s:?}");
        }
        let s = status("n", &Link::Unreachable("no socket".into()), None, 0);
        assert_eq!(s.message, "gyrolatd unreachable: no socket");
        assert_eq!(s.values.len(), 1);
    }
}
