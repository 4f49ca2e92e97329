//! gyrolatd as systemd runs it: sd_notify, socket activation, SIGHUP reload, signals.

use crate::common;

use common::{Daemon, status};
use nix::sys::signal::Signal;
use std::os::unix::net::UnixDatagram;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Collects notification datagrams until `until` holds for the set so far.
fn collect(
    sock: &UnixDatagram,
    timeout: Duration,
    until: impl Fn(&[String]) -> bool,
) -> Vec<String> {
    sock.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let deadline = Instant::now() + timeout;
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    while Instant::now() < deadline && !until(&got) {
        if let Ok(n) = sock.recv(&mut buf) {
            got.extend(
                String::from_utf8_lossy(&buf[..n])
                    .lines()
                    .map(str::to_owned),
            );
        }
    }
    got
}

fn has(lines: &[String], prefix: &str) -> bool {
    lines.iter().any(|l| l.starts_with(prefix))
}

#[test]
fn notifies_ready_status_watchdog_and_stopping() {
    let dir = tempfile::tempdir().unwrap();
    let notify_path = dir.path().join("notify.sock");
    let notify = UnixDatagram::bind(&notify_path).unwrap();
    let env = [
        ("NOTIFY_SOCKET", notify_path.to_str().unwrap()),
        ("WATCHDOG_USEC", "400000"),
    ];
    let mut daemon = Daemon::start_in(dir, &common::sim_config(10.0, ""), &env);
    let got = collect(&notify, Duration::from_secs(10), |l| {
        has(l, "READY=1")
            && has(l, "STATUS=")
            && l.iter().filter(|x| *x == "WATCHDOG=1").count() >= 3
    });
    assert!(has(&got, "READY=1"), "{got:?}");
    assert!(has(&got, "STATUS="), "{got:?}");
    // Half of WatchdogSec: 0.2 s, so three pings within about a second.
    assert!(
        got.iter().filter(|x| *x == "WATCHDOG=1").count() >= 3,
        "{got:?}"
    );
    // The socket is listening by the time READY=1 is sent.
    assert!(daemon.socket.exists());
    // Status changes update STATUS=.
    let got = collect(&notify, Duration::from_secs(20), |l| {
        l.iter().any(|x| x.starts_with("STATUS=converged"))
    });
    assert!(
        got.iter().any(|x| x.starts_with("STATUS=converged")),
        "{got:?}"
    );
    daemon.signal(Signal::SIGTERM);
    let got = collect(&notify, Duration::from_secs(10), |l| has(l, "STOPPING=1"));
    assert!(has(&got, "STOPPING=1"), "{got:?}");
    assert_eq!(daemon.wait(Duration::from_secs(10)).code(), Some(0));
}

#[test]
fn takes_the_socket_systemd_passes() {
    let dir = tempfile::tempdir().unwrap();
    let socket = dir.path().join("activated.sock");
    let config = dir.path().join("gyrolatd.toml");
    // The config names another path: under socket activation the passed socket wins.
    std::fs::write(
        &config,
        format!(
            "{}\n[publish]\nsocket = \"{}/unused.sock\"\n",
            common::sim_config(10.0, ""),
            dir.path().display()
        ),
    )
    .unwrap();
    let mut child = Command::new("systemd-socket-activate")
        .arg("-l")
        .arg(&socket)
        .arg(common::GYROLATD)
        .arg("--config")
        .arg(&config)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("systemd-socket-activate (from the systemd package) is needed");
    let deadline = Instant::now() + Duration::from_secs(10);
    while !socket.exists() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    // The first connection starts the daemon, which serves it on the passed socket.
    let mut c = common::Client::connect(&socket);
    assert_eq!(c.next().unwrap()["class"], "VERSION");
    c.until(Duration::from_secs(10), |v| v["class"] == "LATITUDE");
    assert!(
        !dir.path().join("unused.sock").exists(),
        "bound its own socket too"
    );
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(child.id() as i32),
        Signal::SIGTERM,
    )
    .unwrap();
    let _ = child.wait();
}

#[test]
fn sighup_reloads_and_keeps_the_old_config_if_the_new_one_is_bad() {
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start_in(dir, &common::sim_config(10.0, ""), &[]);
    let mut c = daemon.client();
    c.until(Duration::from_secs(20), |v| status(v) == "converged");

    // An invalid file: logged, the daemon keeps running on the old config.
    std::fs::write(&daemon.config, "[source]\nkind = \"warp\"\n").unwrap();
    daemon.signal(Signal::SIGHUP);
    daemon.wait_for_log(Duration::from_secs(5), |log| log.contains("reload failed"));
    c.send(r#"{"cmd":"poll"}"#);
    let (v, _) = c.until(Duration::from_secs(2), |v| v["class"] == "LATITUDE");
    assert_eq!(status(&v), "converged");

    // A valid one at another latitude: the source restarts and the estimate follows.
    let moved = common::sim_config(-35.0, "");
    std::fs::write(
        &daemon.config,
        format!(
            "{moved}\n[publish]\nsocket = \"{}\"\n",
            daemon.socket.display()
        ),
    )
    .unwrap();
    daemon.signal(Signal::SIGHUP);
    let (v, _) = c.until(Duration::from_secs(30), |v| {
        status(v) == "converged" && v["lat_deg"].as_f64().is_some_and(|l| l < 0.0)
    });
    assert!((v["lat_deg"].as_f64().unwrap() + 35.0).abs() < 1.0, "{v}");
    assert!(daemon.log_text().contains("config reloaded"));
}

/// A reload is all or nothing: a new config that does not validate (an extreme value, a file
/// that cannot be read) is logged with its key and the daemon runs on as it was; a key that
/// needs a restart is said to, and the rest applies.
#[test]
fn a_bad_reload_keeps_the_old_config_whole() {
    let dir = tempfile::tempdir().unwrap();
    let good = common::sim_config(
        10.0,
        "[publish]\ninterval_s = 0.2\nsocket = \"{dir}/gyrolat.sock\"",
    );
    let daemon = Daemon::start_in(dir, &good, &[]);
    let mut c = daemon.client();
    c.until(Duration::from_secs(20), |v| status(v) == "converged");
    let written = std::fs::read_to_string(&daemon.config).unwrap();
    for (i, (bad, key)) in [
        ("interval_s = 0.2", "interval_s = 1e300"),
        ("interval_s = 0.2", "interval_s = 1e-300"),
        ("[averaging]", "[log]\nsummary_s = 1e300\n[averaging]"),
        ("[averaging]", "[checks]\nstale_s = 1e300\n[averaging]"),
    ]
    .map(|(from, to)| (written.replace(from, to), to))
    .into_iter()
    .enumerate()
    {
        std::fs::write(&daemon.config, &bad).unwrap();
        daemon.signal(Signal::SIGHUP);
        let log = daemon.wait_for_log(Duration::from_secs(5), |log| {
            log.matches("reload failed").count() == i + 1
        });
        let name = key.split(" =").next().unwrap().rsplit('\n').next().unwrap();
        assert!(log.contains(name), "{key}: {log}");
        // Still serving, at the old interval: several reports in a second.
        let start = std::time::Instant::now();
        let mut reports = 0;
        while start.elapsed() < Duration::from_secs(1) {
            if c.next().is_some_and(|v| v["class"] == "LATITUDE") {
                reports += 1;
            }
        }
        assert!(reports >= 3, "{key}: {reports} reports in a second");
    }
    // A file that cannot be read (a folder in its place).
    std::fs::remove_file(&daemon.config).unwrap();
    std::fs::create_dir(&daemon.config).unwrap();
    let failed = daemon.log_text().matches("reload failed").count();
    daemon.signal(Signal::SIGHUP);
    daemon.wait_for_log(Duration::from_secs(5), |log| {
        log.matches("reload failed").count() == failed + 1
    });
    c.send(r#"{"cmd":"poll"}"#);
    let (v, _) = c.until(Duration::from_secs(2), |v| v["class"] == "LATITUDE");
    assert_eq!(status(&v), "converged", "{v}");
    std::fs::remove_dir(&daemon.config).unwrap();
    // A key that needs a restart: said so, the socket stays where it is, the rest applies.
    let moved = written
        .replace("gyrolat.sock", "elsewhere.sock")
        .replace("interval_s = 0.2", "interval_s = 0.5");
    std::fs::write(&daemon.config, moved).unwrap();
    daemon.signal(Signal::SIGHUP);
    let log = daemon.wait_for_log(Duration::from_secs(5), |log| {
        log.contains("config reloaded")
    });
    assert!(log.contains("take effect at the next start"), "{log}");
    assert!(daemon.socket.exists());
    let mut again = daemon.client();
    again.until(Duration::from_secs(5), |v| v["class"] == "LATITUDE");
    assert!(daemon.log_text().matches("panicked").count() == 0);
}

#[test]
fn sigint_is_graceful_too() {
    let mut daemon = Daemon::start(&common::sim_config(10.0, ""));
    daemon.signal(Signal::SIGINT);
    assert_eq!(daemon.wait(Duration::from_secs(10)).code(), Some(0));
    assert!(!daemon.socket.exists());
}

#[test]
fn journald_logs_carry_no_timestamp() {
    let dir = tempfile::tempdir().unwrap();
    let mut daemon = Daemon::start_in(
        dir,
        &common::sim_config(10.0, ""),
        &[("JOURNAL_STREAM", "8:1234")],
    );
    daemon.wait_for_log(Duration::from_secs(5), |log| log.contains("source open"));
    daemon.stop();
    let log = daemon.log_text();
    // Each line opens with its syslog priority, which journald takes off and keeps as the
    // entry's PRIORITY; then the message, with no time or level of its own.
    for line in log.lines() {
        let rest = ["<4>", "<6>", "<7>"]
            .iter()
            .find_map(|p| line.strip_prefix(p))
            .unwrap_or_else(|| panic!("no priority prefix: {line}"));
        assert!(
            !rest.starts_with("20") && !rest.starts_with("INFO") && !rest.starts_with(' '),
            "a timestamp or level under journald: {line}"
        );
    }
    assert!(log.contains("<6>listening on"), "{log}");
    assert!(!log.contains('\u{1b}'), "colour codes under journald");
}

/// Under systemd, a port of a device group the unit's `DeviceAllow=` does not list is named at
/// start with the drop-in that would allow it (`/dev/null` stands for such a port: group `null`);
/// a pty's group (`pts`) is allowed, and says nothing.
#[test]
fn a_port_the_sandbox_would_refuse_is_named_with_its_drop_in() {
    let serial = |device: &str| {
        format!("[source]\nkind = \"serial\"\ndevice = \"{device}\"\nprotocol = \"kvh1750\"\n")
    };
    let env = [("INVOCATION_ID", "0123456789abcdef0123456789abcdef")];
    let mut d = Daemon::start_in(tempfile::tempdir().unwrap(), &serial("/dev/null"), &env);
    let log = d.wait_for_log(Duration::from_secs(5), |log| log.contains("DeviceAllow="));
    d.stop();
    let line = log
        .lines()
        .find(|l| l.contains("DeviceAllow="))
        .unwrap_or_else(|| panic!("no advice in:\n{log}"));
    assert!(line.contains("WARN"), "{line}");
    assert!(
        line.contains("/dev/null (null)")
            && line.contains("systemctl edit gyrolatd")
            && line.contains("[Service] DeviceAllow=char-null rw"),
        "{line}"
    );
    // It comes before the daemon is ready: among its first lines.
    let at = log
        .lines()
        .position(|l| l.contains("DeviceAllow="))
        .unwrap();
    assert!(at < 3, "line {at} of:\n{log}");

    let dir = tempfile::tempdir().unwrap();
    let _pty = common::Pty::open(&dir.path().join("imu"));
    let mut d = Daemon::start_in(dir, &serial("{dir}/imu"), &env);
    // Any advice comes before the open.
    let log = d.wait_for_log(Duration::from_secs(5), |log| log.contains("source open"));
    d.stop();
    assert!(!log.contains("DeviceAllow="), "a pty is allowed:\n{log}");
}

/// The example udev rule the package ships (`/usr/share/gyrolat/`): every line a rule of
/// `KEY==value` matches and `KEY+=`/`KEY=` assignments that names the IMU `/dev/imu` in the
/// group the unit reads serial ports as.
#[test]
fn the_example_udev_rule_is_well_formed_and_shipped() {
    let root = env!("CARGO_MANIFEST_DIR");
    let rules = std::fs::read_to_string(format!("{root}/config/99-gyrolat-imu.rules")).unwrap();
    let unit = std::fs::read_to_string(format!("{root}/systemd/gyrolatd.service")).unwrap();
    let group = unit
        .lines()
        .find_map(|l| l.strip_prefix("SupplementaryGroups="))
        .unwrap();
    let mut n = 0;
    for line in rules
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
    {
        n += 1;
        for pair in line.split(", ") {
            let (key, value) = ["==", "+=", "="]
                .iter()
                .find_map(|op| pair.split_once(op))
                .unwrap_or_else(|| panic!("no operator in {pair:?} of {line:?}"));
            assert!(
                key.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "{}_".contains(c)),
                "key {key:?} in {line:?}"
            );
            assert!(
                value.len() >= 2 && value.starts_with('"') && value.ends_with('"'),
                "value {value:?} in {line:?}"
            );
        }
        assert!(line.starts_with("SUBSYSTEM==\"tty\""), "{line}");
        assert!(line.contains("SYMLINK+=\"imu\""), "{line}");
        assert!(line.contains(&format!("GROUP=\"{group}\"")), "{line}");
    }
    assert!(n >= 2, "{n} rules");
    let manifest = std::fs::read_to_string(format!("{root}/Cargo.toml")).unwrap();
    assert!(
        manifest.contains("[\"config/99-gyrolat-imu.rules\", \"usr/share/gyrolat/\", \"644\"]")
    );
}

/// A reload whose config is a FIFO that a writer holds open and never writes (the read blocks
/// in the kernel): the reports keep their interval and the watchdog its pings while it hangs,
/// the reload is refused once its time is up (5 s, INTERFACE.md §1) with the reason, the old
/// config goes on, and a SIGTERM still stops the daemon at once.
#[test]
fn a_reload_that_never_reads_its_file_blocks_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let notify_path = dir.path().join("notify.sock");
    let notify = UnixDatagram::bind(&notify_path).unwrap();
    // Read all along, as systemd does (a full queue would hold up the daemon's notifications).
    let said = std::sync::Arc::new(std::sync::Mutex::new(Vec::<(Instant, String)>::new()));
    let reader = {
        let said = said.clone();
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while let Ok(n) = notify.recv(&mut buf) {
                let now = Instant::now();
                let text = String::from_utf8_lossy(&buf[..n]).into_owned();
                let mut said = said.lock().unwrap();
                said.extend(text.lines().map(|l| (now, l.to_owned())));
                if text.contains("STOPPING=1") {
                    break;
                }
            }
        })
    };
    let env = [
        ("NOTIFY_SOCKET", notify_path.to_str().unwrap()),
        ("WATCHDOG_USEC", "400000"),
    ];
    let config = common::sim_config(
        10.0,
        "[publish]\ninterval_s = 0.2\nsocket = \"{dir}/gyrolat.sock\"",
    );
    let mut daemon = Daemon::start_in(dir, &config, &env);
    let mut c = daemon.client();
    c.until(Duration::from_secs(30), |v| status(v) == "converged");

    std::fs::remove_file(&daemon.config).unwrap();
    nix::unistd::mkfifo(
        &daemon.config,
        nix::sys::stat::Mode::from_bits_truncate(0o600),
    )
    .unwrap();
    // Read and write: the open does not wait for a reader, and the daemon's read then waits for
    // bytes that never come (no EOF while a writer holds it).
    let _writer = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(&daemon.config)
        .unwrap();
    let sighup = Instant::now();
    daemon.signal(Signal::SIGHUP);
    let (mut last, mut worst, mut reports) = (Instant::now(), Duration::ZERO, 0);
    while sighup.elapsed() < Duration::from_secs(7) {
        let v = c.next().expect("the daemon stopped serving");
        if v["class"] == "LATITUDE" {
            worst = worst.max(last.elapsed());
            last = Instant::now();
            reports += 1;
            assert_eq!(status(&v), "converged", "{v}");
        }
    }
    assert!(
        worst <= Duration::from_millis(300),
        "a report came {worst:?} after the one before (interval 0.2 s)"
    );
    assert!(reports >= 30, "{reports} reports in 7 s at 0.2 s");
    let log = daemon.log_text();
    let refused = log
        .lines()
        .find(|l| l.contains("reload failed"))
        .unwrap_or_else(|| panic!("no refusal:\n{log}"));
    assert!(refused.contains("did not end within 5s"), "{refused}");
    let stop = Instant::now();
    assert_eq!(daemon.stop().code(), Some(0), "{}", daemon.log_text());
    assert!(
        stop.elapsed() < Duration::from_secs(5),
        "{:?}",
        stop.elapsed()
    );
    reader.join().unwrap();

    // The watchdog was fed all along, half of WATCHDOG_USEC apart; the reload began, and the
    // daemon said it was ready again once it was refused.
    let said = said.lock().unwrap();
    let after: Vec<&(Instant, String)> = said.iter().filter(|(t, _)| *t >= sighup).collect();
    let pings: Vec<Instant> = after
        .iter()
        .filter(|(_, l)| l == "WATCHDOG=1")
        .map(|(t, _)| *t)
        .collect();
    let gap = pings
        .windows(2)
        .map(|w| w[1] - w[0])
        .max()
        .unwrap_or(Duration::MAX);
    assert!(
        pings.len() >= 30 && gap <= Duration::from_millis(300),
        "{} pings, the largest gap {gap:?}",
        pings.len()
    );
    let at = |what: &str| {
        after
            .iter()
            .find(|(_, l)| l.starts_with(what))
            .map(|(t, _)| *t - sighup)
    };
    let (reloading, ready) = (at("RELOADING=1"), at("READY=1"));
    assert!(
        reloading.is_some_and(|t| t < Duration::from_secs(1)),
        "RELOADING=1 at {reloading:?}"
    );
    assert!(
        ready.is_some_and(|t| t >= Duration::from_secs(5) && t < Duration::from_secs(6)),
        "READY=1 at {ready:?}"
    );
}
