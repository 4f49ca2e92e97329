//! `[metrics]`: the textfile for node_exporter's collector, as the real daemon writes it.

use crate::common;

use common::{Daemon, metric, status};
use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::time::{Duration, Instant};

/// Waits until the file at `path` satisfies `pred`; its text.
fn wait_for_file(path: &Path, timeout: Duration, pred: impl Fn(&str) -> bool) -> String {
    let deadline = Instant::now() + timeout;
    loop {
        let text = std::fs::read_to_string(path).unwrap_or_default();
        if pred(&text) {
            return text;
        }
        assert!(
            Instant::now() < deadline,
            "{}: not as expected within {timeout:?}:\n{text}",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A KVH capture replayed to its end, so that the estimate no longer moves: the file's values
/// are the report's, value for value, it is readable by all, and it is replaced whole (no
/// temporary file is left beside it).
#[test]
fn the_textfile_holds_the_report_s_values() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("node-exporter")).unwrap();
    let config = common::kvh_replay(
        dir.path(),
        21,
        "[metrics]\ntextfile = \"node-exporter/gyrolat.prom\"\ninterval_s = 0.2\n",
    );
    let mut daemon = Daemon::start_in(dir, &config, &[]);
    let mut sub = daemon.client();
    let report = sub.poll_until(Duration::from_secs(20), |v| v["frames"]["good"] == 6000);
    let path = daemon.dir.path().join("node-exporter/gyrolat.prom");
    // A file written after the whole capture, and since this client connected.
    let text = wait_for_file(&path, Duration::from_secs(5), |t| {
        metric(t, "gyrolat_frames_total{kind=\"good\"}") == Some(6000.0)
            && metric(t, "gyrolat_clients") >= Some(1.0)
    });
    for (name, key) in [
        ("gyrolat_latitude_degrees", "lat_deg"),
        ("gyrolat_latitude_sigma_degrees", "sigma_deg"),
        ("gyrolat_window_seconds", "window_s"),
        ("gyrolat_positions", "positions"),
    ] {
        assert_eq!(metric(&text, name), report[key].as_f64(), "{name}\n{text}");
    }
    let s = status(&report);
    assert_eq!(
        metric(&text, &format!("gyrolat_status{{status=\"{s}\"}}")),
        Some(1.0),
        "{text}"
    );
    assert!(metric(&text, "gyrolat_clients") >= Some(1.0), "{text}");
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64();
    let at = metric(&text, "gyrolat_report_timestamp_seconds").unwrap();
    assert!((now - at).abs() < 5.0, "stamped {at}, now {now}");
    let mode = std::fs::metadata(&path).unwrap().permissions().mode();
    assert_eq!(mode & 0o777, 0o644, "{mode:o}");
    daemon.stop();
    let names: Vec<String> = std::fs::read_dir(path.parent().unwrap())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["gyrolat.prom"]);
}

/// A folder that is not there yet: the daemon says so once and goes on; once it is made, the
/// file comes, and the log says so.
#[test]
fn a_textfile_that_cannot_be_written_is_tried_again() {
    let config = common::sim_config(
        45.0,
        "[metrics]\ntextfile = \"{dir}/later/gyrolat.prom\"\ninterval_s = 0.1\n",
    );
    let daemon = Daemon::start(&config);
    daemon.wait_for_log(Duration::from_secs(5), |l| {
        l.contains("metrics: cannot write")
    });
    std::thread::sleep(Duration::from_millis(500));
    std::fs::create_dir(daemon.dir.path().join("later")).unwrap();
    let path = daemon.dir.path().join("later/gyrolat.prom");
    wait_for_file(&path, Duration::from_secs(5), |t| {
        t.contains("gyrolat_status")
    });
    let log = daemon.wait_for_log(Duration::from_secs(5), |l| l.contains("written again"));
    assert_eq!(log.matches("metrics: cannot write").count(), 1, "{log}");
    let mut sub = daemon.client();
    let r = sub.poll_until(Duration::from_secs(5), |_| true);
    assert!(!r["status"].is_null());
}
