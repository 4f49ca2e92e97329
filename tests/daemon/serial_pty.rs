//! gyrolatd end to end over real ptys: KVH frames and text lines in, a subscriber's reports out.

use crate::common;

use common::{Daemon, Pty, status};
use gyrolat::frame::kvh::{self, KvhFormat, KvhSettings};
use gyrolat::frame::text::{self, TextSettings};
use gyrolat::sim::{Grade, ImuSpec, Scenario, Simulator};
use rand::{RngExt, SeedableRng};
use std::time::Duration;

const RATE_HZ: f64 = 200.0;

/// Navigation-grade IMU frames at `lat` in a seeded random attitude, `seconds` long.
fn samples(lat: f64, seconds: f64, seed: u64) -> Vec<gyrolat::Sample> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let scenario = Scenario::still(
        lat,
        rng.random_range(-30.0..30.0),
        rng.random_range(-30.0..30.0),
        rng.random_range(0.0..360.0),
    );
    Simulator::new(ImuSpec::grade(Grade::Navigation), scenario, RATE_HZ, seed)
        .take((seconds * RATE_HZ) as usize)
        .collect()
}

fn kvh_bytes(samples: &[gyrolat::Sample]) -> Vec<u8> {
    let settings = KvhSettings {
        rate_hz: RATE_HZ,
        ..KvhSettings::default()
    };
    let mut out = Vec::new();
    for (i, s) in samples.iter().enumerate() {
        kvh::encode(s, &settings, KvhFormat::A, (i % 128) as u8, &mut out);
    }
    out
}

fn config(protocol: &str) -> String {
    format!(
        r#"
[source]
kind = "serial"
device = "{{dir}}/imu"
protocol = "{protocol}"
[source.kvh1750]
rate_hz = {RATE_HZ}
[averaging]
window_s = 60.0
min_duration_s = 10.0
{sensor}
[checks]
stale_s = 10.0
"#,
        sensor = common::SIM_SENSOR
    )
}

/// Writes `bytes` to a fresh pty at the daemon's device path, then watches a subscriber see
/// `converging` then `converged`; returns the final report (after all frames are counted).
fn run_pty(protocol: &str, bytes: &[u8], frames: u64, lat: f64) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let mut pty = Pty::open(&dir.path().join("imu"));
    let daemon = Daemon::start_in(dir, &config(protocol), &[]);
    let mut sub = daemon.client();
    let (version, _) = sub.until(Duration::from_secs(5), |v| v["class"] == "VERSION");
    assert_eq!(version["proto_major"], 1);
    let writer = std::thread::spawn({
        let bytes = bytes.to_vec();
        move || {
            for chunk in bytes.chunks(4096) {
                pty.write(chunk);
            }
            pty
        }
    });
    let (_, before) = sub.until(Duration::from_secs(60), |v| status(v) == "converged");
    assert!(
        before.iter().any(|v| status(v) == "converging"),
        "no converging before converged: {before:?}"
    );
    let _pty = writer.join().unwrap();
    let last = sub.poll_until(Duration::from_secs(20), |v| {
        v["frames"]["good"].as_u64() == Some(frames)
    });
    assert_eq!(status(&last), "converged", "{last}\n{}", daemon.log_text());
    let (got, sigma) = (
        last["lat_deg"].as_f64().unwrap(),
        last["sigma_deg"].as_f64().unwrap(),
    );
    assert!(
        (got - lat).abs() <= 3.0 * sigma,
        "lat {got} ± {sigma} vs {lat}"
    );
    last
}

#[test]
fn kvh_frames_over_a_pty_converge() {
    let lat = 47.3;
    let s = samples(lat, 40.0, 11);
    let last = run_pty("kvh1750", &kvh_bytes(&s), s.len() as u64, lat);
    assert_eq!(last["frames"]["bad"], 0);
    assert_eq!(last["frames"]["dropped"], 0);
}

#[test]
fn text_lines_over_a_pty_converge() {
    let lat = -23.5;
    let s = samples(lat, 40.0, 12);
    let mut bytes = b"# t gx gy gz ax ay az (deg/h, m/s2)\n".to_vec();
    for (i, x) in s.iter().enumerate() {
        text::encode(
            x,
            &TextSettings::default(),
            if i % 2 == 0 {
                text::Checksum::Appended
            } else {
                text::Checksum::Omitted
            },
            &mut bytes,
        );
    }
    run_pty("text", &bytes, s.len() as u64, lat);
}

#[test]
fn corrupted_bytes_lose_only_the_frames_they_hit() {
    let lat = 61.0;
    let s = samples(lat, 40.0, 13);
    let mut bytes = kvh_bytes(&s);
    let frame_len = bytes.len() / s.len();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
    let mut hit = std::collections::BTreeSet::new();
    for _ in 0..bytes.len() / 100 {
        let i = rng.random_range(0..bytes.len());
        bytes[i] ^= rng.random_range(1..=255u8);
        hit.insert(i / frame_len);
    }
    let intact = s.len() as u64 - hit.len() as u64;
    let last = run_pty("kvh1750", &bytes, intact, lat);
    assert!(last["frames"]["bad"].as_u64().unwrap() > 0, "{last}");
    // Every lost frame shows up as a sequence gap.
    assert_eq!(
        last["frames"]["dropped"].as_u64().unwrap(),
        hit.len() as u64,
        "{last}"
    );
}

#[test]
fn a_device_that_falls_silent_goes_stale_and_comes_back() {
    // The port stays open and simply stops sending (a device that hangs, a cable cut beyond
    // the USB adapter): after stale_s the estimate is no_data with the `stale` fault, once, and
    // frames that come again revive it.
    let dir = tempfile::tempdir().unwrap();
    let mut pty = Pty::open(&dir.path().join("imu"));
    let cfg = config("kvh1750").replace("stale_s = 10.0", "stale_s = 1.5");
    let daemon = Daemon::start_in(dir, &cfg, &[]);
    let mut sub = daemon.client();
    let bytes = kvh_bytes(&samples(40.0, 2.0, 16));
    pty.write(&bytes);
    sub.until(Duration::from_secs(10), |v| status(v) == "converging");
    let t = std::time::Instant::now();
    let (stale, _) = sub.until(Duration::from_secs(10), |v| status(v) == "no_data");
    let waited = t.elapsed();
    assert!(
        waited < Duration::from_secs(4),
        "stale after {waited:?}: {stale}"
    );
    let faults = stale["faults"].as_array().unwrap();
    assert!(faults.iter().any(|f| f == "stale"), "{stale}");
    pty.write(&bytes);
    sub.until(Duration::from_secs(10), |v| status(v) == "converging");
    assert_eq!(
        daemon.log_text().matches("no valid frames for").count(),
        1,
        "{}",
        daemon.log_text()
    );
}

#[test]
fn unplug_and_replug_twenty_times_without_leaking() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("imu");
    let mut pty = Some(Pty::open(&link));
    let daemon = Daemon::start_in(dir, &config("kvh1750"), &[]);
    let mut sub = daemon.client();
    let bytes = kvh_bytes(&samples(40.0, 5.0, 14));
    let mut fds = Vec::new();
    for cycle in 0..20 {
        pty.as_mut().unwrap().write(&bytes);
        sub.until(Duration::from_secs(10), |v| status(v) == "converging");
        // Counted while the port is open and in use, the same moment every cycle.
        fds.push(daemon.fd_count());
        // Unplug: the master goes away.
        drop(pty.take());
        let t = std::time::Instant::now();
        sub.until(Duration::from_secs(2), |v| status(v) == "no_data");
        assert!(t.elapsed() < Duration::from_secs(2), "cycle {cycle}");
        pty = Some(Pty::open(&link));
    }
    // A leak raises the count for good (by one a cycle for a lost port); a descriptor the
    // runtime holds for a moment can show in one sample (seen once in CI under load: 14, then
    // one 15). So: the floor of the later cycles is the first count, and no sample is far above.
    let floor = fds[10..].iter().min().copied();
    assert_eq!(
        floor,
        Some(fds[0]),
        "descriptors grew over the cycles: {fds:?}"
    );
    assert!(
        fds.iter().all(|&n| n <= fds[0] + 2),
        "descriptors grew over the cycles: {fds:?}"
    );
    let log = daemon.log_text();
    // One warning per outage, not one per retry.
    let outages = log.matches("closed (").count();
    assert_eq!(outages, 20, "{log}");
}

#[test]
fn a_replay_of_the_bytes_gives_the_live_latitude() {
    let lat = 33.3;
    let s = samples(lat, 40.0, 15);
    let bytes = kvh_bytes(&s);
    let live = run_pty("kvh1750", &bytes, s.len() as u64, lat);

    let dir = tempfile::tempdir().unwrap();
    let capture = dir.path().join("capture.bin");
    std::fs::write(&capture, &bytes).unwrap();
    let cfg = dir.path().join("replay.toml");
    let replay_cfg = config("kvh1750").replace(
        "kind = \"serial\"\ndevice = \"{dir}/imu\"",
        "kind = \"replay\"\nfile = \"capture.bin\"\nspeed = 0.0",
    );
    std::fs::write(&cfg, &replay_cfg).unwrap();
    // The tool, as fast as possible.
    let (code, out, err) = common::run(std::process::Command::new(common::GYROLAT).args([
        "replay",
        "--config",
        cfg.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(code, 0, "{err}");
    let report: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(report["lat_deg"], live["lat_deg"], "{report}\n{live}");
    assert_eq!(report["sigma_deg"], live["sigma_deg"]);
    assert_eq!(report["frames"]["good"], live["frames"]["good"]);

    // The daemon on a replay source: ends the file, keeps serving the same final estimate.
    let replay_dir = tempfile::tempdir().unwrap();
    std::fs::write(replay_dir.path().join("capture.bin"), &bytes).unwrap();
    let daemon = Daemon::start_in(replay_dir, &replay_cfg, &[]);
    let mut sub = daemon.client();
    let first = sub.poll_until(Duration::from_secs(20), |v| {
        v["frames"]["good"] == live["frames"]["good"]
    });
    assert_eq!(first["lat_deg"], live["lat_deg"]);
    std::thread::sleep(Duration::from_secs(3));
    let later = sub.poll_until(Duration::from_secs(5), |_| true);
    assert_eq!(
        later["lat_deg"], live["lat_deg"],
        "the final estimate changed"
    );
    assert_eq!(status(&later), "converged", "{later}");
}

/// `[record]`: the bytes the port gave, in a file that replays to the live report, bit for bit.
/// A capture of a 200 Hz KVH replayed at its recorded pace is never taken for a silent
/// source: the samples come in parts well under `stale_s` (1 s by default), not in the
/// decoder's batches of 512 (2.6 s of this device), and the window grows.
#[test]
fn a_capture_replayed_at_its_pace_never_goes_stale() {
    let bytes = kvh_bytes(&samples(45.0, 8.0, 17));
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("capture.bin"), &bytes).unwrap();
    let cfg = config("kvh1750")
        .replace(
            "kind = \"serial\"\ndevice = \"{dir}/imu\"",
            "kind = \"replay\"\nfile = \"capture.bin\"\nspeed = 1.0",
        )
        .replace("stale_s = 10.0", "stale_s = 1.0");
    let daemon = Daemon::start_in(dir, &cfg, &[]);
    let mut sub = daemon.client();
    sub.until(Duration::from_secs(5), |v| status(v) == "converging");
    let (last, seen) = sub.until(Duration::from_secs(10), |v| {
        v["window_s"].as_f64().is_some_and(|w| w >= 5.0)
    });
    assert!(
        seen.iter().all(|v| status(v) == "converging"),
        "{seen:?}\n{}",
        daemon.log_text()
    );
    assert_eq!(status(&last), "converging", "{last}");
}

#[test]
fn the_recording_is_the_bytes_read_and_replays_to_the_live_report() {
    let lat = 41.0;
    let s = samples(lat, 30.0, 21);
    let bytes = kvh_bytes(&s);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().to_path_buf();
    let mut pty = Pty::open(&path.join("imu"));
    let cfg = config("kvh1750") + "[record]\ndir = \"rec\"\nmax_mib = 8.0\n";
    let mut daemon = Daemon::start_in(dir, &cfg, &[]);
    let mut sub = daemon.client();
    for chunk in bytes.chunks(4096) {
        pty.write(chunk);
    }
    let live = sub.poll_until(Duration::from_secs(30), |v| {
        v["frames"]["good"].as_u64() == Some(s.len() as u64)
    });
    // Stopping writes out what is buffered.
    daemon.stop();
    let files: Vec<std::path::PathBuf> = std::fs::read_dir(path.join("rec"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    let name = files[0].file_name().unwrap().to_str().unwrap();
    assert!(
        name.starts_with("gyrolat-") && name.ends_with(".kvh1750"),
        "{name}"
    );
    assert!(
        std::fs::read(&files[0]).unwrap() == bytes,
        "the recording is not the bytes sent"
    );
    let replay_cfg = config("kvh1750").replace(
        "kind = \"serial\"\ndevice = \"{dir}/imu\"",
        &format!(
            "kind = \"replay\"\nfile = \"{}\"\nspeed = 0.0",
            files[0].display()
        ),
    );
    let cfg_path = path.join("replay.toml");
    std::fs::write(&cfg_path, replay_cfg).unwrap();
    let (code, out, err) = common::run(std::process::Command::new(common::GYROLAT).args([
        "replay",
        "--config",
        cfg_path.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(code, 0, "{err}");
    let replay: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    for key in ["lat_deg", "sigma_deg", "status", "samples", "window_s"] {
        assert_eq!(replay[key], live[key], "{key}: {replay}\n{live}");
    }
    assert_eq!(replay["frames"]["good"], live["frames"]["good"]);
}

/// A recording folder that cannot be made is said once in the log; the estimate goes on.
#[test]
fn a_recording_that_cannot_be_written_never_stops_the_estimate() {
    let lat = -12.5;
    let s = samples(lat, 40.0, 8);
    let dir = tempfile::tempdir().unwrap();
    // A file where the folder would be: not even root can make it.
    std::fs::write(dir.path().join("blocked"), b"a file").unwrap();
    let path = dir.path().to_path_buf();
    let mut pty = Pty::open(&path.join("imu"));
    let cfg = config("kvh1750") + "[record]\ndir = \"blocked/rec\"\n";
    let daemon = Daemon::start_in(dir, &cfg, &[]);
    let mut sub = daemon.client();
    for chunk in kvh_bytes(&s).chunks(4096) {
        pty.write(chunk);
    }
    let last = sub.poll_until(Duration::from_secs(30), |v| {
        v["frames"]["good"].as_u64() == Some(s.len() as u64)
    });
    assert_eq!(status(&last), "converged", "{last}");
    let log = daemon.log_text();
    assert_eq!(log.matches("record:").count(), 1, "{log}");
    assert_eq!(std::fs::read(path.join("blocked")).unwrap(), b"a file");
}

/// A KVH whose status byte flags gyro Z at 71 °C, then sends a failing built-in test: the
/// report's `device` names the channel, the temperature and the failed test, beside the
/// `sensor_status` fault.
#[test]
fn a_kvh_flagging_gyro_z_at_71_c_and_failing_its_bit_is_named_in_the_report() {
    let mut bytes = kvh_bytes(&samples(45.0, 2.0, 5));
    let crc32 = crc::Crc::<u32>::new(&crc::CRC_32_MPEG_2);
    for f in bytes.chunks_mut(kvh::KvhFormat::A.frame_len()) {
        f[28] = 0x73;
        f[30..32].copy_from_slice(&71i16.to_be_bytes());
        let crc = crc32.checksum(&f[..32]);
        f[32..].copy_from_slice(&crc.to_be_bytes());
    }
    // Byte 1, bit 3 failed: test 11.
    kvh::encode_bit(
        kvh::BitMessage::Bit,
        &[0x7F, 0x77, 0x7F, 0x7F, 0x7F, 0x7F],
        &mut bytes,
    );
    let dir = tempfile::tempdir().unwrap();
    let mut pty = Pty::open(&dir.path().join("imu"));
    let daemon = Daemon::start_in(dir, &config("kvh1750"), &[]);
    let mut sub = daemon.client();
    sub.until(Duration::from_secs(5), |v| v["class"] == "VERSION");
    pty.write(&bytes);
    let last = sub.poll_until(Duration::from_secs(20), |v| !v["device"]["bit"].is_null());
    let d = &last["device"];
    assert_eq!(d["kind"], "kvh1750", "{last}");
    assert_eq!(d["invalid"], serde_json::json!(["gyro_z"]), "{last}");
    assert_eq!(d["status_word"], 0x73);
    assert_eq!(d["temperature_c"], 71.0);
    assert_eq!(
        d["bit"],
        serde_json::json!({"passed": false, "message": "bit", "failed_tests": [11]})
    );
    assert!(
        last["faults"]
            .as_array()
            .unwrap()
            .contains(&serde_json::json!("sensor_status")),
        "{last}"
    );
    // The journal's status line names the channel too.
    let log = daemon.log_text();
    assert!(log.contains("sensor_status (gyro_z invalid)"), "{log}");
}
