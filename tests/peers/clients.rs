//! The client libraries as their users run them, against the real daemon on the demo config:
//! a new cargo project outside the workspace that depends on `gyrolat-client` by path, and the
//! Python module installed with pip into a fresh venv. Both must keep reading across a daemon
//! restart.

use crate::common;

use common::Daemon;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The demo config (the README's first command), on a socket in the test's folder.
fn demo() -> String {
    std::fs::read_to_string(Path::new(ROOT).join("config/demo.toml"))
        .unwrap()
        .replace("/tmp/gyrolat-demo.sock", "{dir}/gyrolat.sock")
}

/// Starts `cmd` with its stdout piped; the lines it writes there, as they come.
fn spawn_lines(cmd: &mut Command) -> (std::process::Child, mpsc::Receiver<String>) {
    let mut child = cmd.stdout(Stdio::piped()).spawn().unwrap();
    let out = BufReader::new(child.stdout.take().unwrap());
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in out.lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    (child, rx)
}

/// Reads lines until one starts with `prefix`; panics after `within`, with what came.
fn expect_line(rx: &mpsc::Receiver<String>, prefix: &str, within: Duration) -> String {
    let deadline = std::time::Instant::now() + within;
    let mut seen = Vec::new();
    while let Some(left) = deadline.checked_duration_since(std::time::Instant::now()) {
        match rx.recv_timeout(left) {
            Ok(line) if line.starts_with(prefix) => return line,
            Ok(line) => seen.push(line),
            Err(_) => break,
        }
    }
    panic!("no line starting {prefix:?} within {within:?}; got {seen:#?}");
}

/// Restarts the daemon in its folder (SIGTERM, then a new process on the same socket), as
/// `systemctl restart` does.
fn restart(d: Daemon, config: &str) -> Daemon {
    let dir = d.end_with(nix::sys::signal::Signal::SIGTERM);
    std::thread::sleep(Duration::from_millis(500));
    Daemon::start_in(dir, config, &[])
}

const PROGRAM: &str = r#"
// Prints the reports of gyrolatd until three have come after a reconnection; with a second
// argument `samples`, every 50th of its samples (and the first of each run) until three of a
// second run have come.
#[tokio::main(flavor = "current_thread")]
async fn main() {
    let path = std::env::args().nth(1).expect("the socket's path");
    let mut sub = gyrolat_client::Subscriber::connect(&path).await.expect("subscribe");
    if std::env::args().nth(2).as_deref() == Some("samples") {
        let mut samples = sub.samples();
        let (mut runs, mut run, mut printed) = (0, String::new(), 0);
        while let Some(s) = samples.next().await {
            match s {
                Ok(s) => {
                    let info = samples.info().expect("an info before the samples");
                    if info.run != run {
                        (run, runs) = (info.run.clone(), runs + 1);
                    } else if s.seq % 50 != 0 {
                        continue;
                    }
                    println!("sample {} {} {} {} {}", info.run, s.seq, s.time_ns, s.gyro[0], samples.lost());
                    if runs == 2 {
                        printed += 1;
                        if printed == 3 {
                            return;
                        }
                    }
                }
                Err(e) => println!("error {e}"),
            }
        }
        return;
    }
    println!("version {}", sub.version().proto_major);
    // The daemon runs as this program's user, which may reset.
    let polled = sub.poll().await.expect("poll");
    println!("polled {}", polled.class);
    sub.reset().await.expect("reset");
    println!("reset");
    let mut after_reconnect = 0;
    while let Some(report) = sub.next().await {
        match report {
            Ok(r) => {
                let e: &gyrolat_client::Estimate = &r.estimate;
                println!("report {} {} {} {}", sub.reconnects(), e.status, e.window_s, r.extra.len());
                if sub.reconnects() > 0 {
                    after_reconnect += 1;
                    if after_reconnect == 3 {
                        break;
                    }
                }
            }
            Err(e) => println!("error {e}"),
        }
    }
}
"#;

/// Writes and builds the external program; its binary.
fn build_external_program() -> PathBuf {
    let dir = tempfile::tempdir().unwrap().keep();
    std::fs::create_dir_all(dir.join("src")).unwrap();
    let manifest = format!(
        r#"[package]
name = "subscriber"
version = "0.0.0"
edition = "2024"

[dependencies]
gyrolat-client = {{ path = "{ROOT}/client" }}
tokio = {{ version = "1", features = ["rt", "macros"] }}

# Not part of any workspace around it.
[workspace]
"#
    );
    std::fs::write(dir.join("Cargo.toml"), manifest).unwrap();
    std::fs::write(dir.join("src/main.rs"), PROGRAM).unwrap();
    // The workspace's lock, so that the crates are the ones already fetched (offline); the
    // target folder is kept under ours, so that a second run builds nothing.
    std::fs::copy(Path::new(ROOT).join("Cargo.lock"), dir.join("Cargo.lock")).unwrap();
    let target = Path::new(ROOT).join("target/external-client");
    let (code, out, err) = common::run(
        Command::new(env!("CARGO"))
            .args(["build", "--offline", "--quiet"])
            .current_dir(&dir)
            .env("CARGO_TARGET_DIR", &target)
            .env_remove("RUSTFLAGS"),
    );
    assert_eq!(
        code, 0,
        "the external program does not build:\n{out}\n{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
    target.join("debug/subscriber")
}

#[test]
fn an_external_rust_program_keeps_reading_across_a_daemon_restart() {
    let program = build_external_program();
    let config = demo();
    let d = Daemon::start(&config);
    let (mut child, rx) = spawn_lines(Command::new(&program).arg(&d.socket));
    assert_eq!(
        expect_line(&rx, "version", Duration::from_secs(10)),
        "version 1"
    );
    assert_eq!(
        expect_line(&rx, "polled", Duration::from_secs(10)),
        "polled LATITUDE"
    );
    expect_line(&rx, "reset", Duration::from_secs(10));
    let first = expect_line(&rx, "report 0 ", Duration::from_secs(10));
    // Today's daemon sends nothing its own client does not know.
    assert!(first.ends_with(" 0"), "{first}");
    expect_line(&rx, "report 0 ", Duration::from_secs(10));

    let d = restart(d, &config);
    let said = expect_line(&rx, "error ", Duration::from_secs(10));
    assert!(said.contains("reconnecting"), "{said}");
    for _ in 0..3 {
        expect_line(&rx, "report 1 ", Duration::from_secs(15));
    }
    let status = child.wait().unwrap();
    assert!(status.success(), "{status}");
    drop(d);
}

/// Reads `sample <run> <seq> <time_ns> <gyro x> <lost>` lines from a client across a daemon
/// restart: every 50th sample, the run's first, and the seq counting again in the new run.
fn samples_across_a_restart(rx: &mpsc::Receiver<String>, d: Daemon, config: &str) -> Daemon {
    let parse = |line: String| {
        let f: Vec<String> = line.split(' ').map(String::from).collect();
        let seq: u64 = f[2].parse().unwrap();
        let time_ns: i64 = f[3].parse().unwrap();
        assert!(f[4].parse::<f64>().unwrap().is_finite(), "{line}");
        assert_eq!(f[5], "0", "nothing lost: {line}");
        (f[1].clone(), seq, time_ns)
    };
    let (run, first, _) = parse(expect_line(rx, "sample ", Duration::from_secs(10)));
    let mut last = first;
    for _ in 0..4 {
        let (r, seq, time_ns) = parse(expect_line(rx, "sample ", Duration::from_secs(10)));
        let now_ns = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos() as i64;
        assert!(
            (now_ns - time_ns).abs() < 2_000_000_000,
            "time {time_ns} at {now_ns}"
        );
        assert_eq!((r.as_str(), seq % 50), (run.as_str(), 0));
        assert!(seq > last);
        last = seq;
    }
    let d = restart(d, config);
    let (r, again, _) = parse(expect_line(rx, "sample ", Duration::from_secs(15)));
    assert_ne!(r, run, "a new run of the daemon");
    assert!(
        again < last,
        "seq counts again in a new run: {again} after {last}"
    );
    for _ in 0..2 {
        let (r2, seq, _) = parse(expect_line(rx, "sample ", Duration::from_secs(10)));
        assert_eq!(r2, r);
        assert!(seq > again);
    }
    d
}

#[test]
fn the_rust_client_s_samples_go_on_across_a_daemon_restart() {
    let program = build_external_program();
    let config = demo();
    let d = Daemon::start(&config);
    let (mut child, rx) = spawn_lines(Command::new(&program).arg(&d.socket).arg("samples"));
    let d = samples_across_a_restart(&rx, d, &config);
    let status = child.wait().unwrap();
    assert!(status.success(), "{status}");
    drop(d);
}

const SCRIPT: &str = r#"
import sys, gyrolat_client
from gyrolat_client import Client, Report

client = Client(sys.argv[1])
after_reconnect = 0
checked = False
for r in client.reports():
    assert isinstance(r, Report)
    for key, value in r.raw.items():
        assert getattr(r, key) == value, key
    # Every field the daemon sends is one this client knows, and the other way round.
    assert set(r.raw) == set(gyrolat_client._FIELDS), set(r.raw) ^ set(gyrolat_client._FIELDS)
    print("report", client.reconnects, r.status, r.window_s, r.frames["good"], flush=True)
    if not checked:
        checked = True
        polled = client.poll()
        print("polled", polled.raw["class"], flush=True)
        client.reset()
        print("reset", client.version["proto_major"], flush=True)
    if client.reconnects > 0:
        after_reconnect += 1
        if after_reconnect == 3:
            break
"#;

/// A fresh venv with the Python client installed in it by pip; the venv and its python.
fn python_client() -> (tempfile::TempDir, PathBuf) {
    let venv = tempfile::tempdir().unwrap();
    let (code, out, err) = common::run(
        Command::new("python3")
            .arg("-m")
            .arg("venv")
            .arg(venv.path()),
    );
    assert_eq!(
        code, 0,
        "python3 -m venv (bash tests/run.sh installs python3-venv):\n{out}\n{err}"
    );
    let python = venv.path().join("bin/python");
    // pip builds a local folder in place (build/, *.egg-info): from a copy, so that the test
    // leaves the source tree as it was.
    let copy = venv.path().join("python-client");
    std::fs::create_dir_all(copy.join("gyrolat_client")).unwrap();
    for f in ["pyproject.toml", "README.md", "gyrolat_client/__init__.py"] {
        std::fs::copy(Path::new(ROOT).join("clients/python").join(f), copy.join(f)).unwrap();
    }
    let (code, out, err) = common::run(
        Command::new(&python)
            .args([
                "-m",
                "pip",
                "install",
                "--quiet",
                "--disable-pip-version-check",
            ])
            .arg(&copy),
    );
    assert_eq!(code, 0, "pip install ./clients/python:\n{out}\n{err}");

    (venv, python)
}

#[test]
fn the_python_client_installs_with_pip_and_keeps_reading_across_a_daemon_restart() {
    let (venv, python) = python_client();
    let config = demo();
    let d = Daemon::start(&config);
    // From another folder, so that the module comes from the venv, not the source tree.
    let (mut child, rx) = spawn_lines(
        Command::new(&python)
            .args(["-c", SCRIPT])
            .arg(&d.socket)
            .current_dir(venv.path()),
    );
    expect_line(&rx, "report 0 ", Duration::from_secs(10));
    assert_eq!(
        expect_line(&rx, "polled", Duration::from_secs(10)),
        "polled LATITUDE"
    );
    assert_eq!(
        expect_line(&rx, "reset", Duration::from_secs(10)),
        "reset 1"
    );
    expect_line(&rx, "report 0 ", Duration::from_secs(10));

    let d = restart(d, &config);
    for _ in 0..3 {
        expect_line(&rx, "report 1 ", Duration::from_secs(15));
    }
    let status = child.wait().unwrap();
    assert!(status.success(), "the script failed: {status}");
    drop(d);
}

const SAMPLES_SCRIPT: &str = r#"
import sys
from gyrolat_client import Client, Sample

client = Client(sys.argv[1])
runs, run, printed = 0, None, 0
for s in client.samples(decimate=1):
    assert isinstance(s, Sample) and len(s.gyro) == 3 and len(s.accel) == 3 and s.invalid == ()
    info = client.samples_info
    if info["run"] != run:
        run, runs = info["run"], runs + 1
    elif s.seq % 50 != 0:
        continue
    print("sample", run, s.seq, s.time_ns, s.gyro[0], client.lost, flush=True)
    if runs == 2:
        printed += 1
        if printed == 3:
            break
"#;

#[test]
fn the_python_client_s_samples_go_on_across_a_daemon_restart() {
    let (venv, python) = python_client();
    let config = demo();
    let d = Daemon::start(&config);
    let (mut child, rx) = spawn_lines(
        Command::new(&python)
            .args(["-c", SAMPLES_SCRIPT])
            .arg(&d.socket)
            .current_dir(venv.path()),
    );
    let d = samples_across_a_restart(&rx, d, &config);
    let status = child.wait().unwrap();
    assert!(status.success(), "the script failed: {status}");
    drop(d);
}
