//! `[metrics]` read by Prometheus' own programs, Debian's: node_exporter with only its textfile
//! collector, scraped over loopback, serves every metric INTERFACE.md §2 names with the report's
//! values and no scrape error; `promtool check metrics` finds nothing to say of the file. Both
//! are unpacked from their Debian packages by `bash tests/run.sh` (into `target/peer-debs/`, not
//! installed: installing them would start their services).

use crate::common;

use common::{Daemon, free_port, metric, status};
use serde_json::Value;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A program of the Debian packages tests/run.sh unpacks.
fn unpacked(path: &str) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/peer-debs/root");
    let bin = root.join(path);
    assert!(
        bin.exists(),
        "{} is needed: bash tests/run.sh unpacks it from Debian's package",
        bin.display()
    );
    bin
}

/// node_exporter with the textfile collector alone, on `dir`, at 127.0.0.1:`port`.
fn node_exporter(dir: &Path, port: u16) -> Child {
    let child = Command::new(unpacked("usr/bin/prometheus-node-exporter"))
        .arg("--collector.disable-defaults")
        .arg("--collector.textfile")
        .arg(format!("--collector.textfile.directory={}", dir.display()))
        .arg(format!("--web.listen-address=127.0.0.1:{port}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("prometheus-node-exporter");
    let deadline = Instant::now() + Duration::from_secs(10);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(Instant::now() < deadline, "node_exporter did not listen");
        std::thread::sleep(Duration::from_millis(50));
    }
    child
}

/// One scrape: `GET /metrics` over loopback, the body.
fn scrape(port: u16) -> String {
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    write!(
        s,
        "GET /metrics HTTP/1.0\r\nHost: 127.0.0.1\r\nAccept: text/plain\r\n\r\n"
    )
    .unwrap();
    let mut text = String::new();
    s.read_to_string(&mut text).unwrap();
    let (head, body) = text.split_once("\r\n\r\n").expect("an HTTP answer");
    assert!(
        head.starts_with("HTTP/1.0 200") || head.starts_with("HTTP/1.1 200"),
        "{head}"
    );
    body.to_owned()
}

/// The metrics INTERFACE.md §2 names, each with the report's field it is of (a JSON pointer;
/// "" for one that is always there).
fn documented() -> Vec<(String, String)> {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/INTERFACE.md"))
            .unwrap();
    let table = common::markdown::tables(&text)
        .into_iter()
        .find(|t| t.subsection == "The textfile's metrics")
        .expect("INTERFACE.md §2's table of the metrics");
    let of = |name: &str| match name {
        "gyrolat_latitude_degrees" => "/lat_deg",
        "gyrolat_latitude_sigma_degrees" => "/sigma_deg",
        "gyrolat_latitude_sigma_floor_degrees" => "/sigma_floor_deg",
        "gyrolat_heading_degrees" => "/heading_deg",
        "gyrolat_device_channel_invalid" => "/device",
        "gyrolat_device_temperature_celsius" => "/device/temperature_c",
        "gyrolat_gnss_z" => "/gnss/z",
        _ => "",
    };
    table
        .rows
        .iter()
        .map(|r| {
            let name = r[0].code[0].clone();
            let field = of(&name).to_owned();
            (name, field)
        })
        .collect()
}

/// A KVH capture replayed to its end (its estimate then stays), the daemon writing its textfile
/// into node_exporter's folder: the scrape has every documented metric whose value the report
/// has, none of those it has as null, the report's values, and no scrape error.
#[test]
fn node_exporter_serves_every_documented_metric_with_the_report_s_values() {
    let dir = tempfile::tempdir().unwrap();
    let textfiles = dir.path().join("node-exporter");
    std::fs::create_dir(&textfiles).unwrap();
    let config = common::kvh_replay(
        dir.path(),
        23,
        "[metrics]\ntextfile = \"node-exporter/gyrolat.prom\"\ninterval_s = 0.2\n",
    );
    let daemon = Daemon::start_in(dir, &config, &[]);
    let mut sub = daemon.client();
    let report: Value = sub.poll_until(Duration::from_secs(20), |v| v["frames"]["good"] == 6000);
    let file = textfiles.join("gyrolat.prom");
    let deadline = Instant::now() + Duration::from_secs(5);
    while !std::fs::read_to_string(&file)
        .is_ok_and(|t| metric(&t, "gyrolat_frames_total{kind=\"good\"}") == Some(6000.0))
    {
        assert!(
            Instant::now() < deadline,
            "no textfile of the whole capture"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let port = free_port();
    let mut exporter = node_exporter(&textfiles, port);
    let body = scrape(port);
    let _ = exporter.kill();
    let _ = exporter.wait();
    assert_eq!(
        metric(&body, "node_textfile_scrape_error"),
        Some(0.0),
        "{body}"
    );
    let heading_valid = status(&report) == "converged"
        && report["heading_sigma_deg"]
            .as_f64()
            .is_some_and(|s| s <= 1.0);
    for (name, field) in documented() {
        let has = body
            .lines()
            .any(|l| l.starts_with(&format!("{name} ")) || l.starts_with(&format!("{name}{{")));
        let expected = match field.as_str() {
            "" => true,
            "/heading_deg" => heading_valid,
            f => !report.pointer(f).is_none_or(Value::is_null),
        };
        assert_eq!(
            has, expected,
            "{name} (of {field:?}) in the scrape:\n{body}\n{report}"
        );
        if has && field.len() > 1 && !report.pointer(&field).unwrap().is_object() {
            assert_eq!(
                metric(&body, &name),
                report.pointer(&field).unwrap().as_f64(),
                "{name}"
            );
        }
    }
    let s = status(&report);
    assert_eq!(
        metric(&body, &format!("gyrolat_status{{status=\"{s}\"}}")),
        Some(1.0)
    );
    // promtool's lint of the file as written: nothing to say.
    let text = std::fs::read(&file).unwrap();
    let mut check = Command::new(unpacked("usr/bin/promtool"))
        .args(["check", "metrics"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("promtool");
    check.stdin.take().unwrap().write_all(&text).unwrap();
    let out = check.wait_with_output().unwrap();
    let said = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.status.success() && said.trim().is_empty(),
        "promtool: {said}"
    );
    eprintln!(
        "node_exporter served {} gyrolat_ samples, promtool clean",
        body.lines().filter(|l| l.starts_with("gyrolat_")).count()
    );
}
