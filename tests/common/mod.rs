//! Helpers for the integration tests: the real `gyrolatd` in a temporary directory, real
//! subscribers on its real socket, real ptys.
#![allow(dead_code)]

pub mod cli;
pub mod markdown;
pub mod record;
pub mod table;

use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::os::fd::{AsRawFd, OwnedFd};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub const GYROLATD: &str = env!("CARGO_BIN_EXE_gyrolatd");
pub const GYROLAT: &str = env!("CARGO_BIN_EXE_gyrolat");

/// A fast simulator config at `latitude_deg`: a navigation-grade IMU at 100 Hz, ten times real
/// time, configured with its own datasheet figures; converges in a few seconds of wall time.
/// `extra` is appended (more sections, e.g. `[publish]`).
pub fn sim_config(latitude_deg: f64, extra: &str) -> String {
    format!(
        r#"
[source]
kind = "simulator"
latitude_deg = {latitude_deg}
grade = "navigation"
rate_hz = 100.0
speed = 10.0
[averaging]
window_s = 60.0
min_duration_s = 5.0
{SIM_SENSOR}
{extra}
"#
    )
}

/// `[sensor]` for the simulator's navigation-grade IMU: its own datasheet figures, and no
/// turn-on bias (the simulated IMU has none, as if calibrated).
pub const SIM_SENSOR: &str = "[sensor]
gyro_arw_deg_rt_h = 0.002
gyro_bias_instability_deg_h = 0.003
accel_vrw_m_s_rt_h = 0.01
accel_bias_instability_m_s2 = 0.0002
gyro_turn_on_bias_deg_h = 0.0
accel_turn_on_bias_m_s2 = 0.0";

/// A running daemon; killed (SIGKILL) on drop if still running.
pub struct Daemon {
    pub child: Child,
    pub dir: tempfile::TempDir,
    pub socket: PathBuf,
    pub config: PathBuf,
    pub log: PathBuf,
}

impl Daemon {
    /// Writes `config` (with `{dir}` replaced by the temp dir) and starts gyrolatd on it; waits
    /// until its socket answers.
    pub fn start(config: &str) -> Daemon {
        Daemon::start_in(tempfile::tempdir().unwrap(), config, &[])
    }

    pub fn start_in(dir: tempfile::TempDir, config: &str, env: &[(&str, &str)]) -> Daemon {
        let d = Daemon::spawn(dir, config, env);
        d.wait_for_socket();
        d
    }

    /// Starts without waiting for the socket.
    pub fn spawn(dir: tempfile::TempDir, config: &str, env: &[(&str, &str)]) -> Daemon {
        let socket = dir.path().join("gyrolat.sock");
        let text = config.replace("{dir}", dir.path().to_str().unwrap());
        let text = if text.contains("[publish]") {
            text
        } else {
            format!("{text}\n[publish]\nsocket = \"{}\"\n", socket.display())
        };
        let config = dir.path().join("gyrolatd.toml");
        std::fs::write(&config, text).unwrap();
        let log = dir.path().join("gyrolatd.log");
        let mut cmd = Command::new(GYROLATD);
        cmd.arg("--config")
            .arg(&config)
            .env("RUST_LOG", "debug")
            .env_remove("NOTIFY_SOCKET")
            .env_remove("LISTEN_FDS")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap());
        for (k, v) in env {
            cmd.env(k, v);
        }
        let child = cmd.spawn().unwrap();
        Daemon {
            child,
            dir,
            socket,
            config,
            log,
        }
    }

    pub fn wait_for_socket(&self) {
        let deadline = Instant::now() + Duration::from_secs(20);
        while Instant::now() < deadline {
            if UnixStream::connect(&self.socket).is_ok() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        panic!(
            "gyrolatd did not listen on {}; log:\n{}",
            self.socket.display(),
            self.log_text()
        );
    }

    pub fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Waits until the log satisfies `pred`, and returns it; panics with the log after
    /// `timeout`. For what the daemon says once it has done something (a reload, an open), where
    /// a fixed sleep would guess how long that takes.
    pub fn wait_for_log(&self, timeout: Duration, pred: impl Fn(&str) -> bool) -> String {
        let deadline = Instant::now() + timeout;
        loop {
            let log = self.log_text();
            if pred(&log) {
                return log;
            }
            assert!(
                Instant::now() < deadline,
                "the log did not show it within {timeout:?}:\n{log}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    pub fn client(&self) -> Client {
        Client::connect(&self.socket)
    }

    pub fn signal(&self, sig: nix::sys::signal::Signal) {
        nix::sys::signal::kill(nix::unistd::Pid::from_raw(self.pid()), sig).unwrap();
    }

    /// SIGTERM, then the exit status (panics after 10 s).
    pub fn stop(&mut self) -> std::process::ExitStatus {
        self.signal(nix::sys::signal::Signal::SIGTERM);
        self.wait(Duration::from_secs(10))
    }

    pub fn wait(&mut self, timeout: Duration) -> std::process::ExitStatus {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return status;
            }
            if Instant::now() > deadline {
                panic!("gyrolatd did not exit; log:\n{}", self.log_text());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Sends `sig`, waits for the exit, and gives back the folder (to start again in it).
    pub fn end_with(mut self, sig: nix::sys::signal::Signal) -> tempfile::TempDir {
        self.signal(sig);
        self.wait(Duration::from_secs(10));
        std::mem::replace(&mut self.dir, tempfile::tempdir().unwrap())
    }

    /// Open file descriptors of the daemon.
    pub fn fd_count(&self) -> usize {
        std::fs::read_dir(format!("/proc/{}/fd", self.pid()))
            .unwrap()
            .count()
    }

    /// The CPU time the daemon has used so far (user and system), from `/proc/PID/stat`.
    pub fn cpu_time(&self) -> Duration {
        let stat = std::fs::read_to_string(format!("/proc/{}/stat", self.pid())).unwrap();
        // Fields 14 and 15 (utime, stime), counted after the command name's closing paren.
        let rest = &stat[stat.rfind(')').unwrap() + 2..];
        let f: Vec<u64> = rest
            .split(' ')
            .skip(11)
            .take(2)
            .map(|v| v.parse().unwrap())
            .collect();
        // SAFETY: sysconf has no preconditions.
        let hz = unsafe { nix::libc::sysconf(nix::libc::_SC_CLK_TCK) } as f64;
        Duration::from_secs_f64((f[0] + f[1]) as f64 / hz)
    }

    /// Resident memory, kB.
    pub fn rss_kb(&self) -> u64 {
        let status = std::fs::read_to_string(format!("/proc/{}/status", self.pid())).unwrap();
        status
            .lines()
            .find_map(|l| l.strip_prefix("VmRSS:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .unwrap()
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A subscriber: reads lines with a timeout.
pub struct Client {
    pub reader: BufReader<UnixStream>,
    pub writer: UnixStream,
}

impl Client {
    pub fn connect(path: &Path) -> Client {
        let s = UnixStream::connect(path).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        Client {
            writer: s.try_clone().unwrap(),
            reader: BufReader::new(s),
        }
    }

    /// The next JSON line; None at EOF or timeout.
    pub fn next(&mut self) -> Option<Value> {
        let mut line = String::new();
        match self.reader.read_line(&mut line) {
            Ok(0) | Err(_) => None,
            Ok(_) => Some(
                serde_json::from_str(&line).unwrap_or_else(|e| panic!("bad line {line:?}: {e}")),
            ),
        }
    }

    pub fn send(&mut self, line: &str) {
        self.writer.write_all(line.as_bytes()).unwrap();
        self.writer.write_all(b"\n").unwrap();
    }

    /// Reads until a message satisfies `pred`, within `timeout`; returns it and what came before.
    pub fn until(
        &mut self,
        timeout: Duration,
        mut pred: impl FnMut(&Value) -> bool,
    ) -> (Value, Vec<Value>) {
        let deadline = Instant::now() + timeout;
        let mut seen = Vec::new();
        while Instant::now() < deadline {
            match self.next() {
                Some(v) if pred(&v) => return (v, seen),
                Some(v) => seen.push(v),
                None => break,
            }
        }
        panic!(
            "no matching message within {timeout:?}; last: {:?}",
            seen.iter().rev().take(3).collect::<Vec<_>>()
        );
    }

    /// Polls until a LATITUDE report satisfies `pred`.
    pub fn poll_until(&mut self, timeout: Duration, mut pred: impl FnMut(&Value) -> bool) -> Value {
        let deadline = Instant::now() + timeout;
        let mut last = None;
        while Instant::now() < deadline {
            self.send(r#"{"cmd":"poll"}"#);
            loop {
                let v = self.next().expect("connection closed");
                if v["class"] == "LATITUDE" {
                    if pred(&v) {
                        return v;
                    }
                    last = Some(v);
                    break;
                }
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!("poll: condition not met within {timeout:?}; last {last:?}");
    }
}

pub fn status(v: &Value) -> &str {
    v["status"].as_str().unwrap_or("")
}

/// A pty whose slave end is reachable through a symlink at `link` (as udev's
/// /dev/serial/by-id links are), so that "unplugging" (closing the master) and "plugging in"
/// (a new pty) keep the path the daemon opens.
pub struct Pty {
    pub master: std::fs::File,
    _slave: OwnedFd,
}

impl Pty {
    pub fn open(link: &Path) -> Pty {
        let pty = nix::pty::openpty(None, None).unwrap();
        // openpty(3) does not set close-on-exec: without it a daemon spawned later would hold
        // the master open, and closing it here would not unplug anything.
        for fd in [&pty.master, &pty.slave] {
            nix::fcntl::fcntl(
                fd,
                nix::fcntl::FcntlArg::F_SETFD(nix::fcntl::FdFlag::FD_CLOEXEC),
            )
            .unwrap();
        }
        // Raw mode on the slave so that bytes written before the daemon opens it are not
        // line-edited or echoed.
        let mut t = nix::sys::termios::tcgetattr(&pty.slave).unwrap();
        nix::sys::termios::cfmakeraw(&mut t);
        nix::sys::termios::tcsetattr(&pty.slave, nix::sys::termios::SetArg::TCSANOW, &t).unwrap();
        let name = std::fs::read_link(format!("/proc/self/fd/{}", pty.slave.as_raw_fd())).unwrap();
        let tmp = link.with_extension("new");
        let _ = std::fs::remove_file(&tmp);
        std::os::unix::fs::symlink(&name, &tmp).unwrap();
        std::fs::rename(&tmp, link).unwrap();
        Pty {
            master: std::fs::File::from(pty.master),
            _slave: pty.slave,
        }
    }

    pub fn write(&mut self, bytes: &[u8]) {
        self.master.write_all(bytes).unwrap();
    }
}

/// Runs a command, returning (exit code, stdout, stderr).
pub fn run(cmd: &mut Command) -> (i32, String, String) {
    let out = cmd.output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The value of the sample `name` (its labels included) in a Prometheus text exposition.
pub fn metric(text: &str, name: &str) -> Option<f64> {
    text.lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.parse().ok())
}

/// A port nobody listens on now (on 127.0.0.1).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Writes `capture.bin` into `dir`: 30 s of a navigation-grade KVH 1750 at 200 Hz (`gyrolat
/// simulate`, seed `seed`); returns a config that replays it as fast as possible (so that the
/// estimate then stays), with the simulated IMU's own `[sensor]` figures and `extra` after.
pub fn kvh_replay(dir: &Path, seed: u64, extra: &str) -> String {
    let (code, _, err) = run(Command::new(GYROLAT)
        .args([
            "simulate",
            "--protocol",
            "kvh1750",
            "--rate",
            "200",
            "--duration",
            "30",
        ])
        .args([
            "--seed",
            &seed.to_string(),
            "--pitch",
            "3",
            "--heading",
            "75",
            "--out",
        ])
        .arg(dir.join("capture.bin")));
    assert_eq!(code, 0, "gyrolat simulate: {err}");
    format!(
        "[source]\nkind = \"replay\"\nfile = \"capture.bin\"\nprotocol = \"kvh1750\"\n\
         speed = 0.0\n[source.kvh1750]\nrate_hz = 200.0\n[averaging]\nwindow_s = 60.0\n\
         min_duration_s = 5.0\n{SIM_SENSOR}\n{extra}"
    )
}
