//! What the daemon costs the machine it runs on, beside its yardstick `cat`: both read the
//! same paced KVH stream from a pty of their own, in one run, measured from /proc
//! (docs/BENCHMARKS.md, "The daemon's cost").
//!
//!     cargo bench --bench daemon_cost                              # 60 s
//!     GYROLAT_BENCH_SECONDS=600 cargo bench --bench daemon_cost    # the 10-minute run
//!     GYROLAT_BENCH_RECORD=1 cargo bench --bench daemon_cost       # with [record] on
//!     GYROLAT_BENCH_STATE=1 cargo bench --bench daemon_cost        # with [state] on
//!     GYROLAT_BENCH_SAMPLES=1 cargo bench --bench daemon_cost      # and a second daemon,
//!                                                                  # with a sample reader
//!
//! The stream: KVH 1750 Format A at 5000 Hz, written every millisecond in chunks of 5 frames
//! (180 bytes), as a fast UART delivers it, to two ptys at once. `gyrolatd` reads one (serial
//! source, 4147200 baud, `window_s = 600`) with 64 subscribers connected, each reading every
//! report; `cat` reads the other into /dev/null. After a warm-up of 5 s, the CPU time of each
//! (`/proc/PID/task/*/schedstat`, ns), its context switches (`voluntary_ctxt_switches` +
//! `nonvoluntary_ctxt_switches` of every thread) and its resident memory are taken over the
//! rest of the run. At the end, `frames.good` must equal the frames written.
//!
//! With `GYROLAT_BENCH_SAMPLES=1` a second `gyrolatd`, the same config and subscribers, reads a
//! third pty of the same stream with one more client reading its sample stream (every sample):
//! the cost of the stream is that daemon's CPU over the first's, in the same run. The reader
//! must get every sample written after it asked, and be told of no loss.

use nix::sys::termios;
use std::io::{BufRead, BufReader, Write};
use std::os::fd::{AsRawFd, OwnedFd};
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

const RATE_HZ: usize = 5000;
/// Frames per millisecond chunk.
const PER_CHUNK: usize = RATE_HZ / 1000;
/// Bytes written each millisecond.
const CHUNK_LEN: usize = PER_CHUNK * gyrolat::frame::kvh::KvhFormat::A.frame_len();
const SUBSCRIBERS: usize = 64;
const WARM_UP: Duration = Duration::from_secs(5);

/// A pty in raw mode: the master to write, the slave's path to read.
fn pty() -> (std::fs::File, OwnedFd, String) {
    let pty = nix::pty::openpty(None, None).unwrap();
    for fd in [&pty.master, &pty.slave] {
        nix::fcntl::fcntl(
            fd,
            nix::fcntl::FcntlArg::F_SETFD(nix::fcntl::FdFlag::FD_CLOEXEC),
        )
        .unwrap();
    }
    let mut t = termios::tcgetattr(&pty.slave).unwrap();
    termios::cfmakeraw(&mut t);
    termios::tcsetattr(&pty.slave, termios::SetArg::TCSANOW, &t).unwrap();
    let name = std::fs::read_link(format!("/proc/self/fd/{}", pty.slave.as_raw_fd()))
        .unwrap()
        .to_string_lossy()
        .into_owned();
    (std::fs::File::from(pty.master), pty.slave, name)
}

/// CPU time (ns) and context switches of every thread of `pid`.
fn usage(pid: u32) -> (u64, u64) {
    let (mut cpu, mut switches) = (0, 0);
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return (0, 0);
    };
    for task in tasks.flatten() {
        let dir = task.path();
        if let Ok(s) = std::fs::read_to_string(dir.join("schedstat")) {
            cpu += s
                .split_whitespace()
                .next()
                .and_then(|x| x.parse::<u64>().ok())
                .unwrap_or(0);
        }
        if let Ok(s) = std::fs::read_to_string(dir.join("status")) {
            for l in s.lines() {
                if let Some(v) = l
                    .strip_prefix("voluntary_ctxt_switches:")
                    .or_else(|| l.strip_prefix("nonvoluntary_ctxt_switches:"))
                {
                    switches += v.trim().parse::<u64>().unwrap_or(0);
                }
            }
        }
    }
    (cpu, switches)
}

/// Resident memory, KiB, and its peak.
fn rss_kib(pid: u32) -> (u64, u64) {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    let field = |name: &str| {
        s.lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .unwrap_or(0)
    };
    (field("VmRSS:"), field("VmHWM:"))
}

/// A child that is killed and reaped when dropped, on a panic too: a daemon left behind would
/// hold on to its pty path, which the next pty may reuse.
struct Killed(Child);

impl Killed {
    fn id(&self) -> u32 {
        self.0.id()
    }
}

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

struct Measured {
    cpu_share: f64,
    switches_per_s: f64,
    rss_kib: u64,
    peak_kib: u64,
}

fn measure(pid: u32, from: (u64, u64), to: (u64, u64), seconds: f64) -> Measured {
    let (rss_kib, peak_kib) = rss_kib(pid);
    Measured {
        cpu_share: (to.0 - from.0) as f64 * 1e-9 / seconds,
        switches_per_s: (to.1 - from.1) as f64 / seconds,
        rss_kib,
        peak_kib,
    }
}

/// The daemon's last report, asked for with a poll.
fn poll(socket: &Path) -> serde_json::Value {
    let s = UnixStream::connect(socket).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut w = s.try_clone().unwrap();
    w.write_all(b"{\"cmd\":\"poll\"}\n").unwrap();
    for line in BufReader::new(s).lines() {
        let v: serde_json::Value = serde_json::from_str(&line.unwrap()).unwrap();
        if v["class"] == "LATITUDE" {
            return v;
        }
    }
    panic!("no report");
}

/// `frames` KVH Format A frames of a tactical IMU (the KVH's own class), parked and tilted:
/// the estimator does its usual work.
fn kvh_stream(frames: usize) -> Vec<u8> {
    let settings = gyrolat::frame::kvh::KvhSettings {
        rate_hz: RATE_HZ as f64,
        ..Default::default()
    };
    let sim = gyrolat::sim::Simulator::new(
        gyrolat::sim::ImuSpec::grade(gyrolat::sim::Grade::Tactical),
        gyrolat::sim::Scenario::still(50.45, 1.5, -2.0, 40.0),
        RATE_HZ as f64,
        1,
    );
    let mut stream = Vec::with_capacity(frames * gyrolat::frame::kvh::KvhFormat::A.frame_len());
    for (i, s) in sim.take(frames).enumerate() {
        gyrolat::frame::kvh::encode(
            &s,
            &settings,
            gyrolat::frame::kvh::KvhFormat::A,
            (i % 128) as u8,
            &mut stream,
        );
    }
    stream
}

/// A client of `socket` that sends `request` (if any), then gives each line it reads to `each`
/// until `stop`.
fn client(
    socket: &Path,
    request: &[u8],
    stop: &Arc<AtomicBool>,
    mut each: impl FnMut(&str) + Send + 'static,
) -> std::thread::JoinHandle<()> {
    let s = UnixStream::connect(socket).unwrap();
    s.set_read_timeout(Some(Duration::from_millis(500)))
        .unwrap();
    (&s).write_all(request).unwrap();
    let stop = stop.clone();
    std::thread::spawn(move || {
        let mut r = BufReader::new(s);
        let mut line = String::new();
        while !stop.load(Ordering::Relaxed) {
            line.clear();
            match r.read_line(&mut line) {
                Ok(0) => break,
                Ok(_) => each(&line),
                Err(_) => {}
            }
        }
    })
}

/// [`SUBSCRIBERS`] clients of `socket`, each counting the lines it reads into `lines` until
/// `stop`.
fn subscribe(
    socket: &Path,
    stop: &Arc<AtomicBool>,
    lines: &Arc<AtomicU64>,
) -> Vec<std::thread::JoinHandle<()>> {
    (0..SUBSCRIBERS)
        .map(|_| {
            let lines = lines.clone();
            client(socket, b"", stop, move |_| {
                lines.fetch_add(1, Ordering::Relaxed);
            })
        })
        .collect()
}

/// Prints the run: the daemons against `cat` (`paced.measured[0]`), and each daemon's counts;
/// exits 1 if one lost frames.
fn report_run(
    reports: &[serde_json::Value],
    frames: usize,
    paced: &Paced,
    lines: u64,
    logs: &[std::path::PathBuf],
) {
    println!(
        "daemon cost: KVH Format A at {RATE_HZ} Hz in 1 ms chunks of {CHUNK_LEN} bytes, \
         {SUBSCRIBERS} subscribers, window_s 600; {:.0} s measured after {:.0} s of \
         warm-up (the writer was at most {:.1} ms late)",
        paced.measured_s,
        WARM_UP.as_secs_f64(),
        paced.late.as_secs_f64() * 1e3
    );
    println!(
        "  {:10} {:>14} {:>18} {:>10} {:>10}",
        "", "CPU % of a core", "context switches/s", "RSS MiB", "peak MiB"
    );
    let names = ["cat", "gyrolatd", "+ samples"];
    for (name, m) in names
        .iter()
        .zip(&paced.measured)
        .skip(1)
        .chain(std::iter::once((&names[0], &paced.measured[0])))
    {
        println!(
            "  {name:10} {:>14.2} {:>18.0} {:>10.1} {:>10.1}",
            m.cpu_share * 100.0,
            m.switches_per_s,
            m.rss_kib as f64 / 1024.0,
            m.peak_kib as f64 / 1024.0
        );
    }
    let (d, c) = (&paced.measured[1], &paced.measured[0]);
    println!(
        "  gyrolatd / cat: CPU {:.2}×, context switches {:.2}×",
        d.cpu_share / c.cpu_share,
        d.switches_per_s / c.switches_per_s
    );
    for (report, log) in reports.iter().zip(logs) {
        let good = report["frames"]["good"].as_u64().unwrap_or(0);
        println!(
            "  frames written {frames}, good {good}, bad {}, dropped {}; {} report lines read \
             by the subscribers; status {}",
            report["frames"]["bad"], report["frames"]["dropped"], lines, report["status"]
        );
        if good != frames as u64 {
            println!("  FRAMES LOST: {} of {frames}", frames as u64 - good);
            println!("{}", std::fs::read_to_string(log).unwrap_or_default());
            std::process::exit(1);
        }
    }
}

/// The daemon's config: the serial source on `tty`, the socket at `socket`, [`SUBSCRIBERS`]
/// and two more clients (a poll, a sample reader), and `[record]` and `[state]` into `dir` when the environment asks.
fn daemon_config(dir: &Path, tty: &str, socket: &Path) -> String {
    format!(
        "[source]\nkind = \"serial\"\ndevice = \"{tty}\"\nbaud = 4147200\n\
         [source.kvh1750]\nrate_hz = {RATE_HZ}.0\n[averaging]\nwindow_s = 600.0\n\
         [checks]\nstale_s = 5.0\n[publish]\nsocket = \"{}\"\nmax_clients = {}\n\
         [log]\nsummary_s = 0.0\n{}{}",
        socket.display(),
        SUBSCRIBERS + 2,
        // GYROLAT_BENCH_RECORD=1: [record] on, into the run's folder.
        if std::env::var_os("GYROLAT_BENCH_RECORD").is_some() {
            format!("[record]\ndir = \"{}\"\n", dir.join("record").display())
        } else {
            String::new()
        },
        // GYROLAT_BENCH_STATE=1: [state] on, into the run's folder.
        if std::env::var_os("GYROLAT_BENCH_STATE").is_some() {
            format!("[state]\nfile = \"{}\"\n", dir.join("state").display())
        } else {
            String::new()
        }
    )
}

/// `gyrolatd` on `config`, its log in `log`.
fn spawn_daemon(config: &Path, log: &Path) -> Killed {
    Killed(
        Command::new(env!("CARGO_BIN_EXE_gyrolatd"))
            .arg("--config")
            .arg(config)
            .env("RUST_LOG", "warn")
            .env_remove("NOTIFY_SOCKET")
            .env_remove("LISTEN_FDS")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(log).unwrap())
            .spawn()
            .unwrap(),
    )
}

/// Waits up to 20 s for the daemon to listen on `socket`.
fn wait_listening(socket: &Path) {
    let deadline = Instant::now() + Duration::from_secs(20);
    while UnixStream::connect(socket).is_err() {
        assert!(Instant::now() < deadline, "gyrolatd did not listen");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// What [`write_paced`] measured: each process's use after the warm-up, how long that was,
/// seconds, and how late the writer was at worst.
struct Paced {
    measured: Vec<Measured>,
    measured_s: f64,
    late: Duration,
}

/// The writer: every millisecond, the same chunk of `stream` to every pty; the use of each of
/// `pids` (the reader of each pty) from the end of the warm-up to the last chunk.
fn write_paced(stream: &[u8], masters: &mut [std::fs::File], pids: &[u32]) -> Paced {
    let start = Instant::now();
    let (mut before, mut began) = (None, start);
    let mut late = Duration::ZERO;
    for (k, chunk) in stream.chunks(CHUNK_LEN).enumerate() {
        let due = start + Duration::from_millis(k as u64);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        } else {
            late = late.max(now - due);
        }
        for m in masters.iter_mut() {
            m.write_all(chunk).unwrap();
        }
        if before.is_none() && start.elapsed() >= WARM_UP {
            began = Instant::now();
            before = Some(pids.iter().map(|&p| usage(p)).collect::<Vec<_>>());
        }
    }
    let after: Vec<_> = pids.iter().map(|&p| usage(p)).collect();
    let measured_s = began.elapsed().as_secs_f64();
    let before = before.expect("the run outlasts its warm-up");
    Paced {
        measured: (pids.iter().zip(before).zip(after))
            .map(|((&p, b), a)| measure(p, b, a, measured_s))
            .collect(),
        measured_s,
        late,
    }
}

/// One client of `socket` reading its sample stream until `stop`: the samples it read (the
/// `n` of each `SAMPLES` line) into `samples`, the largest `lost` it was told into `lost`.
fn read_samples(
    socket: &Path,
    stop: &Arc<AtomicBool>,
    (samples, lost): (&Arc<AtomicU64>, &Arc<AtomicU64>),
) -> std::thread::JoinHandle<()> {
    let (samples, lost) = (samples.clone(), lost.clone());
    client(socket, b"{\"cmd\":\"samples\"}\n", stop, move |line| {
        if line.starts_with(r#"{"class":"SAMPLES","#) {
            let v: serde_json::Value = serde_json::from_str(line).unwrap();
            samples.fetch_add(v["n"].as_u64().unwrap_or(0), Ordering::Relaxed);
            lost.fetch_max(v["lost"].as_u64().unwrap_or(0), Ordering::Relaxed);
        }
    })
}

/// A daemon on a pty of its own with its [`SUBSCRIBERS`]: its pty's master, the daemon, its
/// socket and log.
struct Run {
    master: std::fs::File,
    _slave: OwnedFd,
    daemon: Killed,
    socket: std::path::PathBuf,
    log: std::path::PathBuf,
}

/// Starts a daemon named `name` in `dir` and subscribes its [`SUBSCRIBERS`].
fn start(
    dir: &Path,
    name: &str,
    stop: &Arc<AtomicBool>,
    lines: &Arc<AtomicU64>,
) -> (Run, Vec<std::thread::JoinHandle<()>>) {
    let (master, slave, tty) = pty();
    let socket = dir.join(format!("{name}.sock"));
    let config = dir.join(format!("{name}.toml"));
    std::fs::write(&config, daemon_config(dir, &tty, &socket)).unwrap();
    let log = dir.join(format!("{name}.log"));
    let daemon = spawn_daemon(&config, &log);
    wait_listening(&socket);
    let subscribers = subscribe(&socket, stop, lines);
    let run = Run {
        master,
        _slave: slave,
        daemon,
        socket,
        log,
    };
    (run, subscribers)
}

fn main() {
    // `cargo bench` passes `--bench`; a filter that is not ours skips this benchmark.
    if std::env::args()
        .skip(1)
        .any(|a| !a.starts_with('-') && !"daemon_cost".contains(&a))
    {
        return;
    }
    let seconds: u64 = std::env::var("GYROLAT_BENCH_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60);
    let total = WARM_UP + Duration::from_secs(seconds);
    let frames = total.as_millis() as usize * PER_CHUNK;
    let stream = kvh_stream(frames);

    let dir = tempfile::tempdir().unwrap();
    let (stop, lines) = (
        Arc::new(AtomicBool::new(false)),
        Arc::new(AtomicU64::new(0)),
    );
    let (plain, mut threads) = start(dir.path(), "gyrolatd", &stop, &lines);
    // GYROLAT_BENCH_SAMPLES=1: the same daemon again, with a sample reader.
    let (sampled, read, lost) = (
        std::env::var_os("GYROLAT_BENCH_SAMPLES").map(|_| {
            let (run, more) = start(dir.path(), "sampled", &stop, &lines);
            threads.extend(more);
            run
        }),
        Arc::new(AtomicU64::new(0)),
        Arc::new(AtomicU64::new(0)),
    );
    if let Some(run) = &sampled {
        threads.push(read_samples(&run.socket, &stop, (&read, &lost)));
    }
    let (cat_master, cat_slave, cat_tty) = pty();
    let cat = Killed(
        Command::new("cat")
            .arg(&cat_tty)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let mut runs: Vec<Run> = std::iter::once(plain).chain(sampled).collect();
    let mut masters = vec![cat_master];
    let mut pids = vec![cat.id()];
    for r in &mut runs {
        masters.push(r.master.try_clone().unwrap());
        pids.push(r.daemon.id());
    }
    let paced = write_paced(&stream, &mut masters, &pids);

    // Let the daemons read the tail, then ask for their counts.
    std::thread::sleep(Duration::from_millis(500));
    let reports: Vec<_> = runs.iter().map(|r| poll(&r.socket)).collect();
    // The sample reader is behind the reports by its socket's buffer at most.
    let deadline = Instant::now() + Duration::from_secs(5);
    while runs.len() > 1
        && read.load(Ordering::Relaxed) < frames as u64
        && Instant::now() < deadline
    {
        std::thread::sleep(Duration::from_millis(20));
    }
    stop.store(true, Ordering::Relaxed);
    drop((cat, cat_slave));
    let logs: Vec<_> = runs.iter().map(|r| r.log.clone()).collect();
    drop(runs);
    for t in threads {
        let _ = t.join();
    }
    report_run(
        &reports,
        frames,
        &paced,
        lines.load(Ordering::Relaxed),
        &logs,
    );
    if reports.len() > 1 {
        report_samples(
            &paced,
            frames,
            read.load(Ordering::Relaxed),
            lost.load(Ordering::Relaxed),
        );
    }
}

/// The sample stream's cost: the second daemon's CPU over the first's; exits 1 if its reader
/// lost samples or missed more than the frames written before it asked.
fn report_samples(paced: &Paced, frames: usize, read: u64, lost: u64) {
    let (plain, sampled) = (&paced.measured[1], &paced.measured[2]);
    println!(
        "  with a sample reader / without: CPU {:.2}×, context switches {:.2}×, RSS {:+.1} MiB; \
         the reader read {read} samples of {frames} written, lost {lost}",
        sampled.cpu_share / plain.cpu_share,
        sampled.switches_per_s / plain.switches_per_s,
        (sampled.rss_kib as f64 - plain.rss_kib as f64) / 1024.0
    );
    // It asked before the first frame was written: it must have read every one.
    if lost > 0 || read != frames as u64 {
        println!("  SAMPLES LOST: read {read} of {frames}, told of {lost} lost");
        std::process::exit(1);
    }
}
