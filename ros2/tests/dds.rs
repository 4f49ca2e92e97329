//! gyrolat-ros2 read by another DDS: Eclipse Cyclone DDS (PyPI's `cyclonedds`, whose wheel
//! carries the C library), by the ROS 2 type names, in a network namespace this test makes
//! (`netns.sh`): DDS discovers by multicast, and nothing of it may reach the machine's own
//! interfaces. The daemon runs outside; its Unix socket reaches in. `rosbags` (PyPI, ROS 2's
//! CDR in pure Python) holds one payload to the bytes ROS 2 would write. Needs `unshare`, `ip`
//! (`netns.sh`), and PyPI once (the venv is kept under `target/`).

mod common;

use common::{
    BRIDGE, block_on, daemon, floats, messages, python, raw_is_the_stream, read_in_netns, stamp_ns,
    start, stop_after,
};
use gyrolat_client::{Estimate, Subscriber};
use gyrolat_ros2::msg::{self, Header, Imu, Latitude, Time};
use gyrolat_ros2::orient;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use rustdds::CDRSerializerAdapter;
use rustdds::no_key::SerializerAdapter;
use serde_json::Value;
use std::collections::HashMap;
use std::path::Path;
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use time::format_description::well_known::Rfc3339;

/// The simulator at 200 Hz, read for 8 s.
#[test]
fn a_cyclone_reader_gets_every_sample_at_its_rate_and_equal_to_the_stream() {
    python();
    let dir = tempfile::tempdir().unwrap();
    let gyrolatd = daemon(dir.path(), 200.0, "");
    raw_is_the_stream(dir.path(), gyrolatd, 200.0, 8.0);
}

/// The daemon's reports, straight from its socket, by their time, until `stop` is set; after
/// `reset_after`, a `reset`, so that a reader started meanwhile sees the averaging begin.
fn reports(socket: &Path, stop: &AtomicBool, reset_after: Duration) -> HashMap<i64, Estimate> {
    block_on(async {
        let mut sub = Subscriber::connect(socket).await.unwrap();
        let mut out = HashMap::new();
        let reset_at = Instant::now() + reset_after;
        let mut reset = false;
        while !stop.load(Ordering::Relaxed) {
            if !reset && Instant::now() >= reset_at {
                sub.reset()
                    .await
                    .expect("reset (the test runs as root or the daemon's user)");
                reset = true;
            }
            let Ok(Some(Ok(r))) = tokio::time::timeout(Duration::from_secs(5), sub.next()).await
            else {
                break;
            };
            let t = time::OffsetDateTime::parse(&r.time, &Rfc3339).unwrap();
            out.insert(t.unix_timestamp_nanos() as i64, r.estimate);
        }
        out
    })
}

fn vector(v: &Value) -> Vector3<f64> {
    Vector3::from_vec(floats(v))
}

fn rotation(m: &Value) -> UnitQuaternion<f64> {
    let q = floats(&m["orientation"]);
    UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2]))
}

/// The simulator's navigation-grade IMU (with its own `[sensor]` figures, so that the heading
/// becomes valid), tilted and turned, at twenty times real time: `imu/data`'s orientation applied
/// to the IMU's mean vectors puts the force up and the rate's horizontal part north, its yaw
/// is 90° − the report's heading, its covariance the report's σ², and `-1` before the heading
/// is valid.
#[test]
fn imu_data_turns_the_imu_s_axes_to_enu_by_the_report_s_attitude() {
    python();
    let dir = tempfile::tempdir().unwrap();
    let more = "speed = 20.0\n\n[sensor]\ngyro_arw_deg_rt_h = 0.002\n\
                gyro_bias_instability_deg_h = 0.003\naccel_vrw_m_s_rt_h = 0.01\n\
                accel_bias_instability_m_s2 = 0.0002\ngyro_turn_on_bias_deg_h = 0.0\n\
                accel_turn_on_bias_m_s2 = 0.0";
    let mut gyrolatd = daemon(dir.path(), 200.0, more);
    let socket = dir.path().join("gyrolat.sock");
    let stop = Arc::new(AtomicBool::new(false));
    let direct = {
        let (socket, stop) = (socket.clone(), stop.clone());
        std::thread::spawn(move || reports(&socket, &stop, Duration::from_secs(8)))
    };
    // imu/data_raw, which nobody reads here, at 200 /s rather than the simulator's 4000.
    let bridge = "[ros2]\ndecimate = 20\nmode = \"mean\"\n";
    let (got, log) = read_in_netns(&socket, "rt/imu/data", (0.0, 25.0), bridge);
    let got = messages(got);
    stop.store(true, Ordering::Relaxed);
    let reports = direct.join().unwrap();
    let _ = gyrolatd.kill();
    let _ = gyrolatd.wait();
    assert!(got.len() > 20, "{} messages\n{log}", got.len());
    let (mut before, mut valid) = (0, Vec::new());
    for m in &got {
        let cov = floats(&m["orientation_covariance"]);
        let Some(e) = reports.get(&stamp_ns(m)) else {
            continue;
        };
        let Some(heading) = e.valid_heading_deg() else {
            assert_eq!(cov[0], -1.0, "no valid heading yet: {e:?}");
            before += 1;
            continue;
        };
        let (t, h) = (
            e.tilt_sigma_deg.unwrap().to_radians(),
            e.heading_sigma_deg.unwrap().to_radians(),
        );
        assert!(
            (cov[0] - t * t).abs() <= 1e-12 * t * t && cov[4] == cov[0],
            "{cov:?}"
        );
        assert!(
            (cov[8] - h * h).abs() <= 1e-12 * h * h,
            "{cov:?} against {h}"
        );
        let x = rotation(m) * Vector3::x();
        let yaw = x.y.atan2(x.x).to_degrees();
        let off = (yaw - (90.0 - heading) + 540.0).rem_euclid(360.0) - 180.0;
        assert!(off.abs() < 0.01, "yaw {yaw}° with a heading of {heading}°");
        valid.push(m);
    }
    assert!(before > 0, "every report had a valid heading already");
    let last = reports.iter().max_by_key(|(t, _)| **t).map(|(_, e)| e);
    assert!(
        valid.len() >= 5,
        "{} of {} with a valid heading, {before} before; the last report {last:?}\n{log}",
        valid.len(),
        got.len()
    );
    // The mean vectors of the messages with a valid heading, turned by the last one's rotation.
    let n = valid.len() as f64;
    let force = valid
        .iter()
        .map(|m| vector(&m["accel"]))
        .sum::<Vector3<f64>>()
        / n;
    let rate = valid
        .iter()
        .map(|m| vector(&m["gyro"]))
        .sum::<Vector3<f64>>()
        / n;
    let q = rotation(valid[valid.len() - 1]);
    let up = (q * force).angle(&Vector3::z()).to_degrees();
    assert!(up < 0.1, "the force {up}° off up");
    let w = q * rate;
    let north = Vector3::new(w.x, w.y, 0.0)
        .angle(&Vector3::y())
        .to_degrees();
    assert!(north < 1.0, "the rate's horizontal part {north}° off north");
    eprintln!(
        "imu/data: {} messages, {before} before the heading was valid, {} after; the force \
         {up:.2e}° off up, the rate {north:.3}° off north",
        got.len(),
        valid.len()
    );
}

/// The daemon stopped (SIGTERM) and started again while the bridge runs: the bridge publishes
/// again within 5 s of the daemon's return, and says once that it went and once that it is back.
#[test]
fn the_bridge_publishes_again_within_5_s_of_the_daemon_s_return() {
    python();
    let dir = tempfile::tempdir().unwrap();
    let gyrolatd = daemon(dir.path(), 200.0, "");
    let socket = dir.path().join("gyrolat.sock");
    let restart = {
        let dir = dir.path().to_path_buf();
        std::thread::spawn(move || {
            stop_after(gyrolatd, Duration::from_secs(6)).join().unwrap();
            std::thread::sleep(Duration::from_secs(3));
            let again = start(&dir);
            let back = std::time::SystemTime::now();
            (again, back)
        })
    };
    let (got, log) = read_in_netns(&socket, "rt/imu/data_raw", (0.0, 16.0), "");
    let got = messages(got);
    let (mut gyrolatd, back) = restart.join().unwrap();
    let _ = gyrolatd.kill();
    let _ = gyrolatd.wait();
    let back = back
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64();
    let first = got
        .iter()
        .map(|m| m["received"].as_f64().unwrap())
        .find(|t| *t > back)
        .unwrap_or_else(|| panic!("nothing after the daemon came back\n{log}"));
    let delay = first - back;
    assert!(
        delay < 5.0,
        "published again {delay:.2} s after the daemon's return\n{log}"
    );
    assert_eq!(log.matches("gyrolatd went away").count(), 1, "{log}");
    assert_eq!(log.matches("gyrolatd is back").count(), 1, "{log}");
    eprintln!("imu/data_raw again {delay:.2} s after the daemon's return");
}

/// Three Cyclone readers of `imu/data_raw` at once: a reliable one, a best-effort one, and a
/// reliable one that never takes and is frozen (SIGSTOP) after a second, so that it stops
/// acknowledging too. The two others both get the samples at their rate: the stalled one slows
/// neither them nor the bridge.
#[test]
fn a_reliable_and_a_best_effort_reader_are_served_beside_one_that_stalls() {
    python();
    let dir = tempfile::tempdir().unwrap();
    let mut gyrolatd = daemon(dir.path(), 200.0, "");
    let socket = dir.path().join("gyrolat.sock");
    let netns = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/netns.sh");
    let reader = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/cyclone_read.py");
    let out = |kind: &str| dir.path().join(format!("{kind}.jsonl"));
    let script = format!(
        "{BRIDGE:?} --socket {socket:?} 2>&1 & bridge=$!\n\
         {python:?} {reader:?} rt/imu/data_raw 10 stalled 10 > {stalled:?} & stalled=$!\n\
         (sleep 1; kill -STOP $stalled) &\n\
         {python:?} {reader:?} rt/imu/data_raw 10 best_effort > {best:?} & best=$!\n\
         {python:?} {reader:?} rt/imu/data_raw 10 reliable > {reliable:?}\n\
         kill -CONT $stalled; wait $stalled $best; kill -TERM $bridge; wait $bridge",
        python = python(),
        stalled = out("stalled"),
        best = out("best_effort"),
        reliable = out("reliable"),
    );
    let run = Command::new("bash")
        .arg(netns)
        .args(["bash", "-c", &script])
        .output()
        .expect("netns.sh");
    let _ = gyrolatd.kill();
    let _ = gyrolatd.wait();
    let log = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "{}\n{log}", run.status);
    for kind in ["reliable", "best_effort"] {
        let text = std::fs::read_to_string(out(kind)).unwrap();
        let stamps: Vec<i64> = text
            .lines()
            .filter_map(|l| serde_json::from_str::<Value>(l).ok())
            .filter(|v| v.get("sec").is_some())
            .map(|m| stamp_ns(&m))
            .collect();
        assert!(
            stamps.len() > 1000,
            "{kind}: {} messages\n{log}",
            stamps.len()
        );
        let span_s = (stamps[stamps.len() - 1] - stamps[0]) as f64 / 1e9;
        let per_s = (stamps.len() - 1) as f64 / span_s;
        // Every sample of its span, give or take a few a best-effort reader may lose.
        assert!(per_s > 195.0, "{kind}: {per_s:.1} /s\n{log}");
        eprintln!(
            "{kind}: {} messages, {per_s:.1} /s beside a stalled reader",
            stamps.len()
        );
    }
}

/// One message as RustDDS puts it on the wire (the CDR_LE encapsulation header, then what its
/// CDR serialiser, the one ros2-client's writers use, makes of it) is byte for byte what
/// `rosbags` serialises for the same values as a `sensor_msgs/msg/Imu`.
#[test]
fn a_message_s_payload_is_what_rosbags_serialises() {
    let m = Imu {
        header: Header {
            stamp: Time::from_unix_ns(1_766_640_000_123_456_789),
            frame_id: "imu_link".into(),
        },
        orientation: orient::quaternion(&orient::imu_to_enu(3.0, -2.0, 137.0)),
        orientation_covariance: [1e-6, 0.0, 0.0, 0.0, 1e-6, 0.0, 0.0, 0.0, 3e-4],
        angular_velocity: [5.7e-5, -3.1e-5, 4.4e-5].into(),
        angular_velocity_covariance: msg::diagonal([6.77e-11; 3]),
        linear_acceleration: [0.34, -0.51, 9.79].into(),
        linear_acceleration_covariance: msg::diagonal([2.5e-7; 3]),
    };
    let ours = payload(&m);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/rosbags_cdr.py");
    let out = Command::new(python())
        .arg(script)
        .arg(serde_json::to_string(&m).unwrap())
        .output()
        .expect("rosbags_cdr.py");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "rosbags_cdr.py: {err}");
    let theirs = String::from_utf8_lossy(&out.stdout).trim().to_owned();
    assert_eq!(ours, theirs, "RustDDS's payload against rosbags'");
    eprintln!(
        "a sensor_msgs/Imu: {} bytes, the same as rosbags'",
        ours.len() / 2
    );
}

/// The CDR payload of `m` as RustDDS writes it (the CDR_LE header, then its serialiser's
/// bytes), in hex.
fn payload<M: serde::Serialize>(m: &M) -> String {
    let body = <CDRSerializerAdapter<M> as SerializerAdapter<M>>::to_bytes(m).unwrap();
    [0u8, 1, 0, 0]
        .iter()
        .chain(body.iter())
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// A `gyrolat/latitude` payload as RustDDS writes it reads with `rosbags`, its type taken from
/// the ROS package's own `.msg` file, as the same values.
#[test]
fn a_latitude_reads_with_rosbags_from_the_package_s_msg_file() {
    let m = Latitude {
        header: Header {
            stamp: Time::from_unix_ns(1_766_640_000_250_000_000),
            frame_id: "imu_link".into(),
        },
        status: "converged".into(),
        latitude_deg: 50.4512,
        sigma_deg: 0.0213,
        sigma_floor_deg: 0.0071,
        converged_by: "target".into(),
        heading_deg: 137.25,
        heading_sigma_deg: 0.42,
        positions: 2,
        advice: "turn 180° and hold still".into(),
    };
    let msg = Path::new(env!("CARGO_MANIFEST_DIR")).join("gyrolat_msgs/msg/Latitude.msg");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/rosbags_msg.py");
    let out = Command::new(python())
        .arg(script)
        .arg(msg)
        .arg(payload(&m))
        .output()
        .expect("rosbags_msg.py");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "rosbags_msg.py: {err}");
    let theirs: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(theirs, serde_json::to_value(&m).unwrap());
}

/// `gyrolat/latitude` is transient local: a reader that starts 10 s late, after the daemon has
/// stopped (so that no report is on its way), is given the last one at once (keeping the last
/// one, as a ROS 2 transient-local subscriber does).
#[test]
fn a_reader_started_late_gets_the_last_latitude_at_once() {
    python();
    let dir = tempfile::tempdir().unwrap();
    let gyrolatd = daemon(dir.path(), 200.0, "");
    let socket = dir.path().join("gyrolat.sock");
    let stop = Arc::new(AtomicBool::new(false));
    let direct = {
        let (socket, stop) = (socket.clone(), stop.clone());
        std::thread::spawn(move || reports(&socket, &stop, Duration::from_secs(3600)))
    };
    let stopper = stop_after(gyrolatd, Duration::from_secs(5));
    let (lines, log) = read_in_netns(&socket, "rt/gyrolat/latitude", (10.0, 3.0), "");
    stopper.join().unwrap();
    stop.store(true, Ordering::Relaxed);
    let reports = direct.join().unwrap();
    let started = lines[0]["started"].as_f64().expect("the reader's start");
    let got = messages(lines);
    let m = got.last().unwrap_or_else(|| panic!("nothing\n{log}"));
    let delay = m["received"].as_f64().unwrap() - started;
    assert!(delay < 1.0, "given {delay:.2} s after the reader started");
    let e = reports
        .get(&stamp_ns(m))
        .expect("the message is a report of the daemon's");
    assert_eq!(m["status"], e.status.as_str());
    assert_eq!(m["latitude_deg"].as_f64(), e.lat_deg);
    assert_eq!(m["frame_id"], "imu_link");
    eprintln!("gyrolat/latitude to a reader 10 s late: {delay:.2} s after it started");
}
