//! gyrolat-ros2 read by another DDS: Eclipse Cyclone DDS (PyPI's `cyclonedds`, whose wheel
//! carries the C library), by the ROS 2 type names, in a network namespace this test makes
//! (`netns.sh`): DDS discovers by multicast, and nothing of it may reach the machine's own
//! interfaces. The daemon runs outside; its Unix socket reaches in. `rosbags` (PyPI, ROS 2's
//! CDR in pure Python) holds one payload to the bytes ROS 2 would write. Needs `unshare`, `ip`
//! (`netns.sh`), and PyPI once (the venv is kept under `target/`).

use gyrolat_client::{Estimate, ImuSample, SamplesInfo, Subscriber};
use gyrolat_ros2::msg::{self, Header, Imu, Latitude, Time};
use gyrolat_ros2::orient;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use rustdds::CDRSerializerAdapter;
use rustdds::no_key::SerializerAdapter;
use serde_json::Value;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};
use time::format_description::well_known::Rfc3339;

const BRIDGE: &str = env!("CARGO_BIN_EXE_gyrolat-ros2");

/// The workspace's target folder (this binary's grandparent).
fn target() -> PathBuf {
    Path::new(BRIDGE)
        .ancestors()
        .nth(2)
        .expect("a target folder")
        .to_path_buf()
}

/// `gyrolatd`, built beside the bridge (a workspace `cargo test` builds it; `-p gyrolat-ros2`
/// alone builds it here).
fn gyrolatd() -> PathBuf {
    let bin = Path::new(BRIDGE).with_file_name("gyrolatd");
    if !bin.exists() {
        let status = Command::new(env!("CARGO"))
            .args(["build", "-p", "gyrolat", "--bin", "gyrolatd"])
            .status()
            .expect("cargo");
        assert!(status.success(), "cargo build -p gyrolat --bin gyrolatd");
    }
    bin
}

/// A Python with cyclonedds and rosbags, in a venv of its own under `target/`, made once. Each
/// test asks for it before it starts anything it times: on a fresh machine pip takes a while.
fn python() -> &'static Path {
    static PYTHON: OnceLock<PathBuf> = OnceLock::new();
    PYTHON.get_or_init(|| {
        let venv = target().join("dds-venv");
        let python = venv.join("bin/python");
        let have = Command::new(&python)
            .args(["-c", "import cyclonedds, rosbags"])
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if !have {
            let _ = std::fs::remove_dir_all(&venv);
            let ok = Command::new("python3")
                .args(["-m", "venv"])
                .arg(&venv)
                .status()
                .is_ok_and(|s| s.success());
            assert!(
                ok,
                "python3 -m venv (bash tests/run.sh installs python3-venv)"
            );
            let ok = Command::new(&python)
                .args([
                    "-m",
                    "pip",
                    "install",
                    "--quiet",
                    "--disable-pip-version-check",
                ])
                .args(["cyclonedds==11.0.1", "rosbags==0.11.9"])
                .status()
                .is_ok_and(|s| s.success());
            assert!(ok, "pip install cyclonedds==11.0.1 rosbags==0.11.9");
        }
        python
    })
}

/// The daemon on the simulator at `rate_hz`, tilted and turned, `more` added to its
/// `[source]`, its socket in `dir`.
fn daemon(dir: &Path, rate_hz: f64, more: &str) -> Child {
    let config = dir.join("gyrolatd.toml");
    let socket = dir.join("gyrolat.sock");
    std::fs::write(
        &config,
        format!(
            "[source]\nkind = \"simulator\"\nrate_hz = {rate_hz}\nlatitude_deg = 50.45\n\
             roll_deg = 3.0\npitch_deg = -2.0\nheading_deg = 137.0\n{more}\n\
             [publish]\nsocket = {socket:?}\ninterval_s = 0.5\n"
        ),
    )
    .unwrap();
    start(dir)
}

/// `gyrolatd` on `dir`'s config, once its socket is there.
fn start(dir: &Path) -> Child {
    let (config, socket) = (dir.join("gyrolatd.toml"), dir.join("gyrolat.sock"));
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join("gyrolatd.log"))
        .unwrap();
    let child = Command::new(gyrolatd())
        .arg("--config")
        .arg(&config)
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .expect("gyrolatd");
    let until = Instant::now() + Duration::from_secs(10);
    while !socket.exists() {
        assert!(Instant::now() < until, "gyrolatd made no socket");
        std::thread::sleep(Duration::from_millis(20));
    }
    child
}

/// Runs, in a namespace of its own, the bridge on `socket` with the config `bridge` and, `late`
/// seconds after it, a reliable Cyclone reader of `topic` for `seconds`; the reader's JSON
/// lines (its "started" line first), and the bridge's log.
fn read_in_netns(
    socket: &Path,
    topic: &str,
    (late, seconds): (f64, f64),
    bridge: &str,
) -> (Vec<Value>, String) {
    let netns = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/netns.sh");
    let reader = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/cyclone_read.py");
    let config = socket.with_file_name("gyrolat-ros2.toml");
    std::fs::write(&config, bridge).unwrap();
    let script = format!(
        "{BRIDGE:?} --socket {socket:?} --config {config:?} 2>&1 & bridge=$!\n\
         sleep {late}; {python:?} {reader:?} {topic} {seconds} reliable\n\
         kill -TERM $bridge; wait $bridge",
        python = python(),
    );
    let out = Command::new("bash")
        .arg(netns)
        .args(["bash", "-c", &script])
        .stdin(Stdio::null())
        .output()
        .expect("netns.sh");
    let text = String::from_utf8_lossy(&out.stdout);
    let (mut lines, mut log) = (Vec::new(), String::new());
    for line in text.lines() {
        match serde_json::from_str::<Value>(line) {
            Ok(v) if v.is_object() => lines.push(v),
            _ => log.push_str(&format!("{line}\n")),
        }
    }
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "netns.sh: {}\n{log}\n{err}",
        out.status
    );
    (lines, log)
}

/// `f` run to its end on a runtime of its own.
fn block_on<F: std::future::Future>(f: F) -> F::Output {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    runtime.block_on(f)
}

/// The daemon's own samples, straight from its socket, by stamp, until `stop` is set, and the
/// stream's info.
fn samples(socket: &Path, stop: &AtomicBool) -> (HashMap<i64, ImuSample>, SamplesInfo) {
    block_on(async {
        let mut sub = Subscriber::connect(socket).await.unwrap();
        let mut stream = sub.samples();
        let mut out = HashMap::new();
        while !stop.load(Ordering::Relaxed) {
            match tokio::time::timeout(Duration::from_secs(5), stream.next()).await {
                Ok(Some(Ok(s))) => out.insert(s.time_ns, s),
                _ => break,
            };
        }
        (out, stream.info().expect("a SAMPLES_INFO").clone())
    })
}

/// The reader's messages, without its "started" line.
fn messages(lines: Vec<Value>) -> Vec<Value> {
    lines
        .into_iter()
        .filter(|v| v.get("sec").is_some())
        .collect()
}

/// A row-major 3×3 with `v` on its diagonal.
fn diagonal(v: f64) -> Vec<f64> {
    vec![v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, v]
}

fn stamp_ns(m: &Value) -> i64 {
    m["sec"].as_i64().unwrap() * 1_000_000_000 + m["nanosec"].as_i64().unwrap()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn a_cyclone_reader_gets_every_sample_at_its_rate_and_equal_to_the_stream() {
    python();
    let dir = tempfile::tempdir().unwrap();
    let mut gyrolatd = daemon(dir.path(), 200.0, "");
    let socket = dir.path().join("gyrolat.sock");
    let stop = Arc::new(AtomicBool::new(false));
    let direct = {
        let (socket, stop) = (socket.clone(), stop.clone());
        std::thread::spawn(move || samples(&socket, &stop))
    };
    let (got, log) = read_in_netns(&socket, "rt/imu/data_raw", (0.0, 8.0), "");
    let got = messages(got);
    stop.store(true, Ordering::Relaxed);
    let (direct, info) = direct.join().unwrap();
    let _ = gyrolatd.kill();
    let _ = gyrolatd.wait();
    assert!(got.len() > 400, "{} messages\n{log}", got.len());
    // The rate, from the messages' stamps.
    let stamps: Vec<i64> = got.iter().map(stamp_ns).collect();
    let span_s = (stamps[stamps.len() - 1] - stamps[0]) as f64 / 1e9;
    let rate = (stamps.len() - 1) as f64 / span_s;
    assert!((rate - 200.0).abs() < 10.0, "rate {rate} /s\n{log}");
    // Each message is the sample with its stamp, value for value.
    let mut matched = 0;
    for m in &got {
        assert_eq!(m["frame_id"], "imu_link");
        assert_eq!(floats(&m["orientation_covariance"])[0], -1.0);
        let Some(s) = direct.get(&stamp_ns(m)) else {
            continue;
        };
        assert_eq!(floats(&m["gyro"]), s.gyro.to_vec(), "gyro at {}", s.seq);
        assert_eq!(floats(&m["accel"]), s.accel.to_vec(), "accel at {}", s.seq);
        matched += 1;
    }
    assert_eq!(
        matched,
        got.len(),
        "messages with a sample of the same stamp"
    );
    // The covariances are the stream's per-sample σ², on the diagonal.
    let (g, a) = (info.noise.gyro_sigma_rad_s, info.noise.accel_sigma_m_s2);
    assert!(g > 0.0 && a > 0.0, "{info:?}");
    for m in &got {
        assert_eq!(floats(&m["gyro_covariance"]), diagonal(g * g));
        assert_eq!(floats(&m["accel_covariance"]), diagonal(a * a));
    }
    let rate_s = format!("{rate:.1}");
    eprintln!(
        "imu/data_raw: {} messages at {rate_s} /s, each the sample of its stamp",
        got.len()
    );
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
    let mut gyrolatd = daemon(dir.path(), 200.0, "");
    let socket = dir.path().join("gyrolat.sock");
    let restart = {
        let dir = dir.path().to_path_buf();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_secs(6));
            let pid = nix::unistd::Pid::from_raw(gyrolatd.id() as i32);
            nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).unwrap();
            gyrolatd.wait().unwrap();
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
    let stopper = std::thread::spawn(move || {
        let mut gyrolatd = gyrolatd;
        std::thread::sleep(Duration::from_secs(5));
        let pid = nix::unistd::Pid::from_raw(gyrolatd.id() as i32);
        nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).unwrap();
        gyrolatd.wait().unwrap();
    });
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
