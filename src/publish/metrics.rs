//! `[metrics]`: the daemon's state as a Prometheus text file for node_exporter's textfile
//! collector (INTERFACE.md §2, `[metrics]`), so that a fleet's Prometheus sees every vehicle
//! while the daemon stays off the network. [`textfile`] makes the text from a report, pure;
//! [`run`] writes it every interval, off the loop, atomically.

use super::protocol;
use super::server::{Hub, Served};
use crate::config::MetricsConfig;
use gyrolat_proto::{CHANNELS, Latitude, Status};
use std::fmt::Write as _;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::SystemTime;
use tokio_util::sync::CancellationToken;

/// Every status, in the order of INTERFACE.md §3: one gauge each, 1 for the report's.
const STATUSES: [Status; 5] = [
    Status::NoData,
    Status::Moving,
    Status::Converging,
    Status::Converged,
    Status::Fault,
];

/// One metric's `# HELP` and `# TYPE` lines, then its samples; nothing when it has none (a value
/// the report has as null is left out, as the textfile collector expects of a missing value).
struct Family<'a> {
    name: &'a str,
    kind: &'a str,
    help: &'a str,
    samples: Vec<(String, f64)>,
}

impl Family<'_> {
    fn write(&self, out: &mut String) {
        if self.samples.is_empty() {
            return;
        }
        let _ = writeln!(out, "# HELP {} {}", self.name, self.help);
        let _ = writeln!(out, "# TYPE {} {}", self.name, self.kind);
        for (labels, v) in &self.samples {
            let _ = writeln!(out, "{}{labels} {}", self.name, number(*v));
        }
    }
}

/// A sample's value as Prometheus reads it (Go's float syntax: `NaN`, `+Inf`, `-Inf`).
fn number(v: f64) -> String {
    if v.is_nan() {
        "NaN".into()
    } else if v.is_infinite() {
        if v > 0.0 { "+Inf" } else { "-Inf" }.into()
    } else {
        v.to_string()
    }
}

/// A gauge of one sample with no label, if there is a value.
fn gauge<'a>(name: &'a str, help: &'a str, v: Option<f64>) -> Family<'a> {
    Family {
        name,
        kind: "gauge",
        help,
        samples: v.map(|v| (String::new(), v)).into_iter().collect(),
    }
}

/// The text of the file for report `r`, made at Unix time `report_unix_s`, with what the
/// socket serves: no timestamps (the collector stamps the scrape), `gyrolat_` before every
/// name, units in the names, counters ending in `_total`.
pub(crate) fn textfile(r: &Latitude, report_unix_s: f64, served: Served) -> String {
    let e = &r.estimate;
    let status = Family {
        name: "gyrolat_status",
        kind: "gauge",
        help: "1 for the report's status, 0 for the others.",
        samples: STATUSES
            .iter()
            .map(|s| {
                let on = f64::from(u8::from(*s == e.status));
                (format!("{{status=\"{}\"}}", s.as_str()), on)
            })
            .collect(),
    };
    let frames = Family {
        name: "gyrolat_frames_total",
        kind: "counter",
        help: "Frames since the daemon started: good (used), bad (unusable), dropped (lost).",
        samples: [
            ("good", r.frames.good),
            ("bad", r.frames.bad),
            ("dropped", r.frames.dropped),
        ]
        .iter()
        .map(|(k, n)| (format!("{{kind=\"{k}\"}}"), *n as f64))
        .collect(),
    };
    let invalid = Family {
        name: "gyrolat_device_channel_invalid",
        kind: "gauge",
        help: "1 for a channel the device flags invalid, 0 for the others.",
        samples: match &r.device {
            Some(d) => CHANNELS
                .iter()
                .map(|c| {
                    let on = d.invalid.iter().any(|i| i == c);
                    (format!("{{channel=\"{c}\"}}"), f64::from(u8::from(on)))
                })
                .collect(),
            None => Vec::new(),
        },
    };
    let device = r.device.as_ref();
    let gnss = r.gnss.as_ref();
    let families = [
        gauge(
            "gyrolat_latitude_degrees",
            "The latitude, degrees north.",
            e.lat_deg,
        ),
        gauge(
            "gyrolat_latitude_sigma_degrees",
            "The latitude's 1-sigma, degrees.",
            e.sigma_deg,
        ),
        gauge(
            "gyrolat_latitude_sigma_floor_degrees",
            "The least 1-sigma more averaging can reach, degrees.",
            e.sigma_floor_deg,
        ),
        gauge(
            "gyrolat_heading_degrees",
            "The true heading of the IMU's x axis while it is valid, degrees.",
            e.valid_heading_deg(),
        ),
        gauge(
            "gyrolat_window_seconds",
            "The averaging window, seconds of data.",
            Some(e.window_s),
        ),
        gauge(
            "gyrolat_positions",
            "Still positions combined in the estimate.",
            Some(f64::from(e.positions)),
        ),
        status,
        frames,
        gauge(
            "gyrolat_clients",
            "Clients connected to the socket.",
            Some(served.clients as f64),
        ),
        Family {
            name: "gyrolat_samples_lost_total",
            kind: "counter",
            help: "Samples the sample readers lost by reading too slowly, since the start.",
            samples: vec![(String::new(), served.samples_lost as f64)],
        },
        invalid,
        gauge(
            "gyrolat_device_temperature_celsius",
            "The device's temperature, degrees Celsius.",
            device.and_then(|d| d.temperature_c),
        ),
        gauge(
            "gyrolat_gnss_z",
            "The latitude's difference from gpsd's fix over their combined sigma.",
            gnss.and_then(|g| g.z),
        ),
        gauge(
            "gyrolat_report_timestamp_seconds",
            "When the daemon made the report the file is of, Unix seconds: a stale file shows.",
            Some(report_unix_s),
        ),
    ];
    let mut out = String::new();
    for f in &families {
        f.write(&mut out);
    }
    out
}

/// The name the file is written under first, in its folder: not ending in `.prom`, so that the
/// collector never reads it half written; a rename then makes it the file.
fn temporary(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "metrics".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.tmp"))
}

/// Writes `text` to `path` atomically: a temporary file beside it, readable by all (the
/// collector runs as a user of its own; the unit's umask would make it the daemon's alone), then
/// a rename over the file.
pub(crate) fn write_atomically(path: &Path, text: &str) -> std::io::Result<()> {
    let tmp = temporary(path);
    let written = std::fs::write(&tmp, text)
        .and_then(|()| std::fs::set_permissions(&tmp, std::fs::Permissions::from_mode(0o644)))
        .and_then(|()| std::fs::rename(&tmp, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// Writes the file of `hub`'s latest report every `config.interval` until cancelled, each
/// write on a blocking thread (a slow disk never holds the loop). A write that fails is logged
/// once per run of failures and tried again at the next interval.
pub(crate) async fn run(config: MetricsConfig, hub: Arc<Hub>, cancel: CancellationToken) {
    let (path, interval) = (config.textfile, config.interval);
    let mut tick = tokio::time::interval(interval);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut failing = false;
    loop {
        tokio::select! {
            _ = cancel.cancelled() => return,
            _ = tick.tick() => {}
        }
        let now = SystemTime::now();
        let report = protocol::latitude(&hub.snapshot(), now);
        let text = textfile(&report, protocol::unix_s(now), hub.served());
        let to = path.clone();
        let done = tokio::task::spawn_blocking(move || write_atomically(&to, &text)).await;
        match done {
            Ok(Ok(())) if failing => {
                tracing::info!("metrics: {} written again", path.display());
                failing = false;
            }
            Ok(Ok(())) => {}
            Ok(Err(e)) if !failing => {
                tracing::warn!(
                    "metrics: cannot write {} ({e}); trying again every {interval:?}",
                    path.display()
                );
                failing = true;
            }
            Ok(Err(_)) => {}
            Err(e) => tracing::error!("metrics: the writer's thread: {e}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(json: &str) -> Latitude {
        serde_json::from_str(json).unwrap()
    }

    /// Every metric of a full report, with its value; one line per sample, none stamped.
    #[test]
    fn a_report_s_values_are_its_metrics() {
        let r = report(
            r#"{"class":"LATITUDE","time":"t","status":"converged","lat_deg":50.4512,
            "sigma_deg":0.0213,"sigma_floor_deg":0.007,"window_s":300.0,"positions":2,
            "heading_deg":137.0,"heading_sigma_deg":0.4,"faults":[],
            "frames":{"good":300000,"bad":3,"dropped":1},
            "device":{"kind":"kvh1750","invalid":["gyro_z"],"temperature_c":41.5},
            "gnss":{"lat_deg":50.45,"diff_deg":0.0012,"z":0.05,"consistent":true,"age_s":0.2}}"#,
        );
        let served = Served {
            clients: 3,
            samples_lost: 17,
        };
        let text = textfile(&r, 1_798_000_000.25, served);
        for line in [
            "gyrolat_latitude_degrees 50.4512",
            "gyrolat_latitude_sigma_degrees 0.0213",
            "gyrolat_latitude_sigma_floor_degrees 0.007",
            "gyrolat_heading_degrees 137",
            "gyrolat_window_seconds 300",
            "gyrolat_positions 2",
            "gyrolat_status{status=\"converged\"} 1",
            "gyrolat_status{status=\"converging\"} 0",
            "gyrolat_frames_total{kind=\"good\"} 300000",
            "gyrolat_frames_total{kind=\"bad\"} 3",
            "gyrolat_frames_total{kind=\"dropped\"} 1",
            "gyrolat_clients 3",
            "gyrolat_samples_lost_total 17",
            "gyrolat_device_channel_invalid{channel=\"gyro_z\"} 1",
            "gyrolat_device_channel_invalid{channel=\"accel_x\"} 0",
            "gyrolat_device_temperature_celsius 41.5",
            "gyrolat_gnss_z 0.05",
            "gyrolat_report_timestamp_seconds 1798000000.25",
            "# TYPE gyrolat_frames_total counter",
            "# TYPE gyrolat_status gauge",
        ] {
            assert!(text.lines().any(|l| l == line), "{line} not in:\n{text}");
        }
        for l in text.lines().filter(|l| !l.starts_with('#')) {
            assert!(l.starts_with("gyrolat_"), "{l}");
            assert_eq!(l.split(' ').count(), 2, "a timestamp in {l}");
        }
    }

    /// A null in the report is a metric left out, not a zero.
    #[test]
    fn a_null_is_left_out() {
        let r = report(r#"{"class":"LATITUDE","time":"t","status":"no_data"}"#);
        let text = textfile(&r, 1.0, Served::default());
        for name in [
            "gyrolat_latitude_degrees",
            "gyrolat_heading_degrees",
            "gyrolat_device_channel_invalid",
            "gyrolat_gnss_z",
        ] {
            assert!(!text.contains(name), "{name} in:\n{text}");
        }
        assert!(
            text.contains("gyrolat_status{status=\"no_data\"} 1"),
            "{text}"
        );
    }

    /// The file is replaced whole: the temporary name does not end in `.prom`, and none is left.
    #[test]
    fn the_file_is_written_under_another_name_then_renamed() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("gyrolat.prom");
        assert!(!temporary(&path).to_string_lossy().ends_with(".prom"));
        write_atomically(&path, "a 1\n").unwrap();
        write_atomically(&path, "a 2\n").unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "a 2\n");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1);
        let mode = std::fs::metadata(&path).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o644);
    }
}
