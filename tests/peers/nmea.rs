//! `[nmea]` end to end: the daemon on the simulator at heading 137° writes its sentences to a
//! real pty, and a third-party parser (pynmea2, from PyPI, in a fresh venv) reads every line
//! with its checksum.

use crate::common;

use common::{Daemon, Pty, status};
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// The common fast simulator, tilted and at heading 137°, with `[nmea]` on a pty.
fn config() -> String {
    common::sim_config(50.45, "[nmea]\ndevice = \"{dir}/nmea\"\ninterval_s = 0.2\n").replace(
        "latitude_deg = 50.45\n",
        "latitude_deg = 50.45\nroll_deg = 2.5\npitch_deg = -1.2\nheading_deg = 137.0\n",
    )
}

/// Reads each line pynmea2 is given and prints its type and fields as JSON. pynmea2 1.19 has
/// no THS (IEC 61162-1's "true heading and status"); it is declared here with the standard's
/// two fields, as pynmea2 lets a user add a sentence type. Framing and checksums are pynmea2's.
const CHECKER: &str = r#"
import json, sys, pynmea2

class THS(pynmea2.TalkerSentence):
    fields = (("Heading", "heading", float), ("Mode indicator", "mode"))

for line in sys.stdin:
    m = pynmea2.parse(line.rstrip("\r\n"), check=True)
    if isinstance(m, pynmea2.ProprietarySentence):
        # pynmea2 keeps a proprietary sentence's fields after an empty first one.
        kind, data = "P" + m.manufacturer, m.data[1:]
    else:
        kind, data = m.sentence_type, m.data
    print(json.dumps({"type": kind, "data": data}))
"#;

fn pynmea2() -> std::path::PathBuf {
    let venv = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/nmea-venv");
    let python = venv.join("bin/python");
    let have = Command::new(&python)
        .args(["-c", "import pynmea2"])
        .status()
        .is_ok_and(|s| s.success());
    if !have {
        // Made afresh: a venv another Python made (its links point at that Python) or a
        // half-made one cannot be repaired by `venv` over it.
        let _ = std::fs::remove_dir_all(&venv);
        let (code, out, err) =
            common::run(Command::new("python3").arg("-m").arg("venv").arg(&venv));
        assert_eq!(code, 0, "python3 -m venv:\n{out}\n{err}");
        let (code, out, err) = common::run(Command::new(&python).args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "pynmea2==1.19.0",
        ]));
        assert_eq!(code, 0, "pip install pynmea2:\n{out}\n{err}");
    }
    python
}

#[test]
fn the_simulator_s_heading_goes_out_as_nmea_that_pynmea2_reads() {
    let python = pynmea2();
    let dir = tempfile::tempdir().unwrap();
    let pty = Pty::open(&dir.path().join("nmea"));
    let lines = {
        let out = BufReader::new(pty.master.try_clone().unwrap());
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in out.lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        rx
    };
    let daemon = Daemon::start_in(dir, &config(), &[]);
    let mut sub = daemon.client();
    sub.until(Duration::from_secs(60), |v| status(v) == "converged");
    // Two seconds more of converged sentences, then the report they should agree with.
    std::thread::sleep(Duration::from_secs(2));
    let report = sub.poll_until(Duration::from_secs(5), |v| status(v) == "converged");
    let heading = report["heading_deg"].as_f64().unwrap();
    let mut got = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(1);
    while let Ok(l) = lines.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
        got.push(l);
    }
    assert!(got.len() > 30, "{got:?}");
    // The first line may be cut by the reader's start; every whole one goes to pynmea2.
    let whole: Vec<&str> = got
        .iter()
        .map(|l| l.trim_end_matches('\r'))
        .filter(|l| l.starts_with('$'))
        .collect();
    let mut child = Command::new(&python)
        .args(["-c", CHECKER])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    {
        use std::io::Write;
        let mut stdin = child.stdin.take().unwrap();
        for l in &whole {
            writeln!(stdin, "{l}").unwrap();
        }
    }
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "pynmea2 refused a line: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let parsed: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(parsed.len(), whole.len());

    // Each interval: HDT (while the heading is valid), THS, PGYL. THS is `V` until converged,
    // then `S` (the simulator) with an HDT before it.
    let mut last_hdt = None;
    let (mut before, mut after) = (0, 0);
    for (i, m) in parsed.iter().enumerate() {
        let field = |k: usize| m["data"][k].as_str().unwrap_or("").to_string();
        match m["type"].as_str().unwrap() {
            "HDT" => last_hdt = Some(field(0).parse::<f64>().unwrap()),
            "THS" => {
                let pgyl = parsed.get(i + 1).filter(|p| p["type"] == "PGYL");
                let Some(pgyl) = pgyl else { continue };
                let converged = pgyl["data"][2] == "converged";
                let hdt_before = i > 0 && parsed[i - 1]["type"] == "HDT";
                if converged {
                    assert_eq!((field(1).as_str(), hdt_before), ("S", true), "{m} {pgyl}");
                    after += 1;
                } else {
                    assert_eq!((field(1).as_str(), hdt_before), ("V", false), "{m} {pgyl}");
                    before += 1;
                }
            }
            "PGYL" => {
                let lat = field(0);
                if !lat.is_empty() {
                    let (lat, sigma): (f64, f64) =
                        (lat.parse().unwrap(), field(1).parse().unwrap());
                    assert!((lat - 50.45).abs() < 4.0 * sigma + 0.05, "{m}");
                }
            }
            other => panic!("an unexpected sentence {other}: {m}"),
        }
    }
    assert!(
        before > 0 && after > 5,
        "{before} before, {after} after converging"
    );
    let hdt = last_hdt.expect("no HDT");
    assert!(
        (hdt - heading).abs() < 0.5,
        "HDT {hdt} against the report's {heading}"
    );
    assert!((hdt - 137.0).abs() < 2.0, "HDT {hdt}");
    let log = daemon.log_text();
    assert!(log.contains("nmea: writing to"), "{log}");
}

/// A port that takes nothing (a pty nobody reads) fills up: the sentences it has no room for
/// are counted lost, and the port stays open (no "closed", no reopening), the estimate going on.
#[test]
fn a_port_that_does_not_drain_loses_sentences_and_stays_open() {
    let dir = tempfile::tempdir().unwrap();
    let _pty = Pty::open(&dir.path().join("nmea"));
    let config = common::sim_config(
        50.45,
        "[nmea]\ndevice = \"{dir}/nmea\"\ninterval_s = 0.001\n[log]\nsummary_s = 0.5\n",
    );
    let daemon = Daemon::start_in(dir, &config, &[]);
    let lost = |log: &str| -> u64 {
        log.lines()
            .filter_map(|l| l.split("sentences written, ").nth(1))
            .filter_map(|l| l.split(' ').next()?.parse().ok())
            .next_back()
            .unwrap_or(0)
    };
    let deadline = Instant::now() + Duration::from_secs(20);
    while lost(&daemon.log_text()) == 0 {
        assert!(
            Instant::now() < deadline,
            "nothing lost: {}",
            daemon.log_text()
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    let log = daemon.log_text();
    assert!(
        !log.lines()
            .any(|l| l.contains("nmea: ") && l.contains("closed (")),
        "{log}"
    );
    assert_eq!(log.matches("nmea: writing to").count(), 1, "{log}");
    let mut sub = daemon.client();
    sub.poll_until(Duration::from_secs(10), |v| v["samples"].as_u64() > Some(0));
}
