//! What the DDS tests share: the daemon and the bridge as processes, the network namespace
//! with a Cyclone DDS reader in it (`netns.sh`, `cyclone_read.py`), the venv that reader needs,
//! and the reader's JSON lines.
#![allow(dead_code)]

use gyrolat_client::{ImuSample, SamplesInfo, Subscriber};
use serde_json::Value;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

pub const BRIDGE: &str = env!("CARGO_BIN_EXE_gyrolat-ros2");

/// The workspace's target folder (this binary's grandparent).
pub fn target() -> PathBuf {
    Path::new(BRIDGE)
        .ancestors()
        .nth(2)
        .expect("a target folder")
        .to_path_buf()
}

/// `gyrolatd` or `gyrolat` (`name`), built beside the bridge (a workspace `cargo test` builds
/// them; `-p gyrolat-ros2` alone builds them here).
pub fn bin(name: &str) -> PathBuf {
    let bin = Path::new(BRIDGE).with_file_name(name);
    if !bin.exists() {
        let status = Command::new(env!("CARGO"))
            .args(["build", "-p", "gyrolat", "--bin", name])
            .status()
            .expect("cargo");
        assert!(status.success(), "cargo build -p gyrolat --bin {name}");
    }
    bin
}

/// A Python with cyclonedds and rosbags, in a venv of its own under `target/`, made once. Each
/// test asks for it before it starts anything it times: on a fresh machine pip takes a while.
pub fn python() -> &'static Path {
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
pub fn daemon(dir: &Path, rate_hz: f64, more: &str) -> Child {
    let source = format!(
        "[source]\nkind = \"simulator\"\nrate_hz = {rate_hz}\nlatitude_deg = 50.45\n\
         roll_deg = 3.0\npitch_deg = -2.0\nheading_deg = 137.0\n{more}\n"
    );
    daemon_on(dir, &source)
}

/// The daemon on the config `source` (its `[source]` and whatever else but `[publish]`), its
/// socket in `dir`, reporting twice a second.
pub fn daemon_on(dir: &Path, source: &str) -> Child {
    let socket = dir.join("gyrolat.sock");
    let publish = format!("[publish]\nsocket = {socket:?}\ninterval_s = 0.5\n");
    std::fs::write(dir.join("gyrolatd.toml"), format!("{source}\n{publish}")).unwrap();
    start(dir)
}

/// `gyrolatd` on `dir`'s config, once its socket is there.
pub fn start(dir: &Path) -> Child {
    let (config, socket) = (dir.join("gyrolatd.toml"), dir.join("gyrolat.sock"));
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join("gyrolatd.log"))
        .unwrap();
    let child = Command::new(bin("gyrolatd"))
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
pub fn read_in_netns(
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
pub fn block_on<F: std::future::Future>(f: F) -> F::Output {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    runtime.block_on(f)
}

/// The daemon's own samples, straight from its socket, by stamp, until `stop` is set, and the
/// stream's info.
pub fn samples(socket: &Path, stop: &AtomicBool) -> (HashMap<i64, ImuSample>, SamplesInfo) {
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
pub fn messages(lines: Vec<Value>) -> Vec<Value> {
    lines
        .into_iter()
        .filter(|v| v.get("sec").is_some())
        .collect()
}

/// A row-major 3×3 with `v` on its diagonal.
pub fn diagonal(v: f64) -> Vec<f64> {
    vec![v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, v]
}

pub fn stamp_ns(m: &Value) -> i64 {
    m["sec"].as_i64().unwrap() * 1_000_000_000 + m["nanosec"].as_i64().unwrap()
}

pub fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// Stops `gyrolatd` (SIGTERM) `after` from now, on a thread of its own; the thread ends once it
/// has exited, with the time of its exit, s since the Unix epoch.
pub fn stop_after(mut gyrolatd: Child, after: Duration) -> std::thread::JoinHandle<f64> {
    std::thread::spawn(move || {
        std::thread::sleep(after);
        let pid = nix::unistd::Pid::from_raw(gyrolatd.id() as i32);
        nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).unwrap();
        gyrolatd.wait().unwrap();
        let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH);
        now.unwrap().as_secs_f64()
    })
}

/// A Cyclone reader of `imu/data_raw` for `seconds`, beside the daemon's own sample stream:
/// the messages come at the daemon's `rate_hz` within 5 %, each equal to the sample of its stamp,
/// with the stream's σ² as covariances. Stops `gyrolatd`; the number of messages and their rate.
pub fn raw_is_the_stream(
    dir: &Path,
    mut gyrolatd: Child,
    rate_hz: f64,
    seconds: f64,
) -> (usize, f64) {
    let socket = dir.join("gyrolat.sock");
    let stop = Arc::new(AtomicBool::new(false));
    let direct = {
        let (socket, stop) = (socket.clone(), stop.clone());
        std::thread::spawn(move || samples(&socket, &stop))
    };
    let (got, log) = read_in_netns(&socket, "rt/imu/data_raw", (0.0, seconds), "");
    let got = messages(got);
    stop.store(true, Ordering::Relaxed);
    let (direct, info) = direct.join().unwrap();
    let _ = gyrolatd.kill();
    let _ = gyrolatd.wait();
    assert!(
        got.len() as f64 > 0.8 * seconds * rate_hz,
        "{} messages\n{log}",
        got.len()
    );
    // The rate, from the messages' stamps.
    let stamps: Vec<i64> = got.iter().map(stamp_ns).collect();
    let span_s = (stamps[stamps.len() - 1] - stamps[0]) as f64 / 1e9;
    let rate = (stamps.len() - 1) as f64 / span_s;
    assert!(
        (rate - rate_hz).abs() < 0.05 * rate_hz,
        "rate {rate} /s\n{log}"
    );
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
    (got.len(), rate)
}
