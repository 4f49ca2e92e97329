//! `gyrolat probe` on real ptys fed at the device's pace: a KVH at 1000 Hz, a STIM300 at
//! 2000 Hz, text at 200 Hz, each named with its rate and settings in a `[source]` section that
//! `gyrolatd --check-config` accepts; noise: exit 1, saying what it saw.

use crate::common;

use common::{GYROLAT, GYROLATD, Pty, run};
use gyrolat::Sample;
use gyrolat::frame::kvh::{self, KvhFormat, KvhSettings};
use gyrolat::frame::stim300::{self, AccelRange, GyroOutput, LineEnd, Stim300Settings};
use gyrolat::frame::text::{self, AccelUnit, GyroUnit, TextSettings};
use gyrolat::sim::{Grade, ImuSpec, Scenario, Simulator};
use std::io::Write;
use std::os::fd::AsFd;
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// A still navigation-grade IMU, tilted, at 48° N.
fn samples(rate_hz: f64, seconds: f64) -> Vec<Sample> {
    let scenario = Scenario::still(48.0, 3.0, -2.0, 40.0);
    Simulator::new(ImuSpec::grade(Grade::Navigation), scenario, rate_hz, 7)
        .take((seconds * rate_hz) as usize)
        .collect()
}

/// A pty at `dir/imu` whose master is written `frame_bytes` (one frame after another,
/// `rate_hz` frames a second) every 10 ms until the returned flag is set. The writer never
/// catches up: with no one reading, the bytes of a full pty are lost, as a UART's would be.
fn feed(
    dir: &std::path::Path,
    frames: Vec<Vec<u8>>,
    rate_hz: f64,
) -> (Arc<AtomicBool>, std::path::PathBuf) {
    let link = dir.join("imu");
    let pty = Pty::open(&link);
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    std::thread::spawn(move || {
        let mut pty = pty;
        let fd = pty.master.as_fd().try_clone_to_owned().unwrap();
        let flags = nix::fcntl::fcntl(&fd, nix::fcntl::FcntlArg::F_GETFL).unwrap();
        let flags = nix::fcntl::OFlag::from_bits_retain(flags) | nix::fcntl::OFlag::O_NONBLOCK;
        nix::fcntl::fcntl(&fd, nix::fcntl::FcntlArg::F_SETFL(flags)).unwrap();
        let tick = Duration::from_millis(10);
        let per_tick = rate_hz * tick.as_secs_f64();
        let start = Instant::now();
        let (mut next, mut sent, mut ticks) = (start, 0usize, 0u64);
        while !flag.load(Ordering::Relaxed) {
            ticks += 1;
            let due = (ticks as f64 * per_tick) as usize;
            let mut chunk = Vec::new();
            while sent < due {
                chunk.extend_from_slice(&frames[sent % frames.len()]);
                sent += 1;
            }
            let _ = pty.master.write(&chunk);
            next += tick;
            let now = Instant::now();
            if next > now {
                std::thread::sleep(next - now);
            } else {
                next = now;
            }
        }
    });
    (stop, link)
}

/// `gyrolat probe` with `args`: (exit code, stdout, stderr).
fn probe(args: &[&str]) -> (i32, String, String) {
    run(Command::new(GYROLAT).arg("probe").args(args))
}

/// Probes the fed pty: the JSON finding, and the `--toml` section (which must pass
/// `gyrolatd --check-config`) parsed.
fn probe_both(dir: &std::path::Path, link: &std::path::Path) -> (serde_json::Value, toml::Table) {
    let link = link.to_str().unwrap();
    let (code, out, err) = probe(&[link, "--json"]);
    assert_eq!(code, 0, "{out}{err}");
    let found: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    let (code, section, err) = probe(&[link, "--toml"]);
    assert_eq!(code, 0, "{section}{err}");
    assert!(section.starts_with("# gyrolat probe "), "{section}");
    let file = dir.join("probed.toml");
    std::fs::write(&file, &section).unwrap();
    let (code, out, err) = run(Command::new(GYROLATD)
        .arg("--check-config")
        .arg("--config")
        .arg(&file));
    assert_eq!(code, 0, "{section}\n{out}{err}");
    (found, toml::from_str(&section).unwrap())
}

fn within_5_percent(seen: &serde_json::Value, rate_hz: f64) {
    let seen = seen.as_f64().unwrap_or_else(|| panic!("no rate: {seen}"));
    assert!(
        (seen / rate_hz - 1.0).abs() < 0.05,
        "{seen} Hz, not {rate_hz}"
    );
}

#[test]
fn a_kvh_at_1000_hz_is_named_with_its_rate() {
    let dir = tempfile::tempdir().unwrap();
    let settings = KvhSettings::default();
    let frames: Vec<Vec<u8>> = samples(1000.0, 8.0)
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let mut out = Vec::new();
            kvh::encode(s, &settings, KvhFormat::A, (i % 128) as u8, &mut out);
            out
        })
        .collect();
    let (stop, link) = feed(dir.path(), frames, 1000.0);
    let (found, section) = probe_both(dir.path(), &link);
    stop.store(true, Ordering::Relaxed);
    assert_eq!(found["protocol"], "kvh1750", "{found}");
    assert_eq!(found["baud"], 921_600);
    within_5_percent(&found["stream_rate_hz"], 1000.0);
    // Format A has no clock of its own: the rate is the stream's.
    assert!(found["device_rate_hz"].is_null(), "{found}");
    assert!(found["good_share"].as_f64().unwrap() > 0.95, "{found}");
    let source = &section["source"];
    assert_eq!(source["kind"].as_str(), Some("serial"));
    assert_eq!(source["protocol"].as_str(), Some("kvh1750"));
    assert_eq!(source["device"].as_str(), link.to_str());
    let k = &source["kvh1750"];
    assert_eq!(k["rotation"].as_str(), Some("delta_rad"));
    assert_eq!(k["acceleration"].as_str(), Some("g"));
    within_5_percent(&serde_json::json!(k["rate_hz"].as_float()), 1000.0);
}

#[test]
fn a_stim300_at_2000_hz_is_named_with_its_settings() {
    let dir = tempfile::tempdir().unwrap();
    // Not the factory settings: increments from a 30 g part, which the magnitudes must find.
    let settings = Stim300Settings {
        gyro_output: GyroOutput::Increment,
        accel_range_g: AccelRange::G30,
        ..Stim300Settings::default()
    };
    let frames: Vec<Vec<u8>> = samples(2000.0, 4.0)
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let mut out = Vec::new();
            stim300::encode(s, &settings, 0x93, i as u8, LineEnd::CrLf, &mut out).unwrap();
            out
        })
        .collect();
    let (stop, link) = feed(dir.path(), frames, 2000.0);
    let (found, section) = probe_both(dir.path(), &link);
    stop.store(true, Ordering::Relaxed);
    assert_eq!(found["protocol"], "stim300", "{found}");
    within_5_percent(&found["stream_rate_hz"], 2000.0);
    // Its counter is a clock.
    within_5_percent(&found["device_rate_hz"], 2000.0);
    let st = &section["source"]["stim300"];
    assert_eq!(st["gyro_output"].as_str(), Some("increment"), "{section}");
    assert_eq!(
        st["accel_output"].as_str(),
        Some("acceleration"),
        "{section}"
    );
    assert_eq!(st["accel_range_g"].as_integer(), Some(30), "{section}");
    assert_eq!(st["rate_hz"].as_float(), Some(2000.0), "{section}");
}

#[test]
fn text_at_200_hz_is_named_with_its_units() {
    let dir = tempfile::tempdir().unwrap();
    let settings = TextSettings {
        gyro_unit: GyroUnit::RadS,
        accel_unit: AccelUnit::G,
    };
    let frames: Vec<Vec<u8>> = samples(200.0, 20.0)
        .iter()
        .map(|s| {
            let mut out = Vec::new();
            text::encode(s, &settings, text::Checksum::Appended, &mut out);
            out
        })
        .collect();
    let (stop, link) = feed(dir.path(), frames, 200.0);
    let (found, section) = probe_both(dir.path(), &link);
    stop.store(true, Ordering::Relaxed);
    assert_eq!(found["protocol"], "text", "{found}");
    within_5_percent(&found["stream_rate_hz"], 200.0);
    let t = &section["source"]["text"];
    assert_eq!(t["gyro_unit"].as_str(), Some("rad/s"), "{section}");
    assert_eq!(t["accel_unit"].as_str(), Some("g"), "{section}");
}

#[test]
fn noise_is_not_named_and_what_was_seen_is_said() {
    let dir = tempfile::tempdir().unwrap();
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    let noise: Vec<Vec<u8>> = (0..4096)
        .map(|_| {
            (0..12)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    x as u8
                })
                .collect()
        })
        .collect();
    // 12 bytes, 4000 times a second: 48 kB/s.
    let (stop, link) = feed(dir.path(), noise, 4000.0);
    let (code, out, err) = probe(&[link.to_str().unwrap(), "--seconds", "0.5"]);
    stop.store(true, Ordering::Relaxed);
    assert_eq!(code, 1, "{out}{err}");
    assert!(err.contains("no protocol found"), "{err}");
    assert!(
        err.contains("bytes/s") && err.contains("best guess"),
        "{err}"
    );
    // Every baud rate was tried, each said as it was.
    assert_eq!(err.matches(" baud: ").count(), 11, "{err}");
}

#[test]
fn a_port_that_cannot_be_opened_is_said() {
    let (code, _, err) = probe(&["/nonexistent/tty", "--seconds", "0.5"]);
    assert_eq!(code, 1);
    assert!(err.contains("/nonexistent/tty"), "{err}");
    let (code, _, err) = probe(&["/dev/null", "--seconds", "0"]);
    assert_eq!(code, 2, "{err}");
    let (code, _, err) = probe(&["/dev/null", "--baud", "0"]);
    assert_eq!(code, 2, "{err}");
}
