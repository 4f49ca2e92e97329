//! gyrolat-ros2 on a real device's bytes: a KVH 1750 capture (`gyrolat simulate`'s, byte for
//! byte the device's format A frames) replayed by the daemon at its recorded pace, read by
//! Cyclone DDS in a network namespace of the test's own (see `dds.rs`): `imu/data_raw` at
//! 1 kHz, and `/diagnostics` through converging, converged, the device's own fault and the
//! daemon's stop.

mod common;

use common::{bin, daemon_on, messages, python, raw_is_the_stream, read_in_netns, stop_after};
use serde_json::Value;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// The simulator's navigation-grade IMU's own figures, and no turn-on bias (it has none).
const SENSOR: &str = "[sensor]\ngyro_arw_deg_rt_h = 0.002\ngyro_bias_instability_deg_h = 0.003\n\
                      accel_vrw_m_s_rt_h = 0.01\naccel_bias_instability_m_s2 = 0.0002\n\
                      gyro_turn_on_bias_deg_h = 0.0\naccel_turn_on_bias_m_s2 = 0.0\n";

/// The daemon's `[source]` replaying `capture` at `speed` times its pace, a KVH at `rate_hz`.
fn replay(capture: &Path, rate_hz: f64, speed: f64) -> String {
    format!(
        "[source]\nkind = \"replay\"\nfile = {capture:?}\nprotocol = \"kvh1750\"\n\
         speed = {speed}\n[source.kvh1750]\nrate_hz = {rate_hz}\n"
    )
}

/// `seconds` of KVH 1750 format A frames at `rate_hz`, at 50.45° N, tilted and turned.
fn kvh(dir: &Path, rate_hz: f64, seconds: f64, seed: u64) -> Vec<u8> {
    let out = dir.join(format!("sim-{seed}.kvh"));
    let status = Command::new(bin("gyrolat"))
        .args(["simulate", "--protocol", "kvh1750", "--latitude", "50.45"])
        .args(["--roll", "3", "--pitch", "-2", "--heading", "137"])
        .args([
            "--rate",
            &rate_hz.to_string(),
            "--duration",
            &seconds.to_string(),
        ])
        .args(["--seed", &seed.to_string(), "--out"])
        .arg(&out)
        .status()
        .expect("gyrolat simulate");
    assert!(status.success(), "gyrolat simulate");
    std::fs::read(out).unwrap()
}

/// A KVH 1750 capture replayed at 1 kHz, its recorded pace: every message the sample of its
/// stamp, at 1000 /s within 5 %.
#[test]
fn a_kvh_capture_replayed_at_1_khz_reaches_a_reader_sample_for_sample() {
    python();
    let dir = tempfile::tempdir().unwrap();
    let capture = dir.path().join("capture.kvh");
    std::fs::write(&capture, kvh(dir.path(), 1000.0, 20.0, 3)).unwrap();
    let gyrolatd = daemon_on(dir.path(), &replay(&capture, 1000.0, 1.0));
    let (n, rate) = raw_is_the_stream(dir.path(), gyrolatd, 1000.0, 8.0);
    eprintln!("a KVH capture at 1 kHz: {n} messages at {rate:.1} /s");
}

/// Format A frames whose status byte flags gyro Z (0x73: every channel valid but gyro Z), their
/// CRC made again, as tests/daemon/serial_pty.rs makes them.
fn flag_gyro_z(frames: &mut [u8]) {
    let crc32 = crc::Crc::<u32>::new(&crc::CRC_32_MPEG_2);
    for f in frames.chunks_mut(36) {
        f[28] = 0x73;
        let crc = crc32.checksum(&f[..32]);
        f[32..].copy_from_slice(&crc.to_be_bytes());
    }
}

/// One status per message, and the message's arrival.
fn statuses(lines: Vec<Value>) -> Vec<(f64, Value)> {
    messages(lines)
        .into_iter()
        .map(|m| {
            let s = &m["status"];
            assert_eq!(s.as_array().map(Vec::len), Some(1), "{m}");
            (m["received"].as_f64().unwrap(), s[0].clone())
        })
        .collect()
}

/// 40 s of good frames and 6 s of frames flagging gyro Z, replayed at twice their pace, then
/// the daemon stopped: `/diagnostics`, once a second, goes WARN (converging), OK (converged),
/// ERROR naming the channel, and ERROR once the daemon cannot be reached, with the values
/// behind each.
#[test]
fn diagnostics_follow_the_daemon_through_convergence_a_device_fault_and_its_stop() {
    python();
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = kvh(dir.path(), 200.0, 40.0, 5);
    let mut flagged = kvh(dir.path(), 200.0, 6.0, 6);
    flag_gyro_z(&mut flagged);
    bytes.extend(flagged);
    let capture = dir.path().join("capture.kvh");
    std::fs::write(&capture, bytes).unwrap();
    let config = replay(&capture, 200.0, 2.0)
        + "[averaging]\nwindow_s = 60.0\nmin_duration_s = 10.0\n"
        + SENSOR;
    let gyrolatd = daemon_on(dir.path(), &config);
    let stopper = stop_after(gyrolatd, Duration::from_secs(27));
    let socket = dir.path().join("gyrolat.sock");
    let (lines, log) = read_in_netns(&socket, "rt/diagnostics", (0.0, 32.0), "");
    let stopped = stopper.join().unwrap();
    let got = statuses(lines);
    for (t, s) in &got {
        eprintln!(
            "DBG {t:.1} {} {} {}",
            s["level"], s["message"], s["values"]["samples_lost"]
        );
    }
    assert!(got.len() > 20, "{} messages\n{log}", got.len());
    // Once a second.
    let span = got[got.len() - 1].0 - got[0].0;
    let per_s = (got.len() - 1) as f64 / span;
    assert!((per_s - 1.0).abs() < 0.1, "{per_s:.2} /s\n{log}");
    for (_, s) in &got {
        assert_eq!(s["name"], "gyrolat: latitude", "{s}");
    }
    // The levels in their order, each kind of status once.
    let kind = |s: &Value| {
        let message = s["message"].as_str().unwrap();
        let word = message.split([' ', ':', ',']).next().unwrap_or("");
        (s["level"].as_u64().unwrap(), word.to_owned())
    };
    let mut seen: Vec<(u64, String)> = Vec::new();
    for (_, s) in &got {
        if seen.last() != Some(&kind(s)) {
            seen.push(kind(s));
        }
    }
    let want = [
        (1, "converging"),
        (0, "converged"),
        (2, "fault"),
        (2, "gyrolatd"),
    ];
    let mut at = 0;
    for (level, word) in &seen {
        if at < want.len() && (*level, word.as_str()) == (want[at].0, want[at].1) {
            at += 1;
        }
    }
    assert_eq!(at, want.len(), "the levels went {seen:?}\n{log}");
    let find = |word: &str| {
        got.iter()
            .map(|(_, s)| s)
            .find(|s| kind(s).1 == word)
            .unwrap()
            .clone()
    };
    let converged = find("converged");
    let values = &converged["values"];
    let lat: f64 = values["latitude_deg"].as_str().unwrap().parse().unwrap();
    let sigma: f64 = values["sigma_deg"].as_str().unwrap().parse().unwrap();
    assert!((lat - 50.45).abs() <= 3.0 * sigma, "{converged}");
    assert_eq!(converged["hardware_id"], "kvh1750");
    assert_eq!(values["status_word"], "0x77", "{converged}");
    let fault = find("fault");
    assert_eq!(
        fault["message"], "fault: sensor_status (gyro_z invalid)",
        "{fault}"
    );
    assert_eq!(fault["values"]["invalid_channels"], "gyro_z");
    assert_eq!(fault["values"]["status_word"], "0x73");
    // Unreachable within two seconds of the stop.
    let (gone_at, gone) = got.iter().find(|(_, s)| kind(s).1 == "gyrolatd").unwrap();
    assert!(
        gone["message"]
            .as_str()
            .unwrap()
            .starts_with("gyrolatd unreachable: ")
    );
    let delay = gone_at - stopped;
    assert!(
        delay < 2.0,
        "unreachable {delay:.2} s after the stop\n{log}"
    );
    eprintln!(
        "/diagnostics: {} messages at {per_s:.2} /s, went {seen:?}; unreachable {delay:.2} s \
         after the daemon stopped",
        got.len()
    );
}
