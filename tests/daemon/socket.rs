//! The socket protocol and its hygiene, against the real daemon on the simulator.

use crate::common;

use common::{Client, Daemon, status};
use std::io::{Read, Write};
use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::time::{Duration, Instant};

fn sim_config(extra: &str) -> String {
    common::sim_config(45.0, extra)
}

fn publish(dir: &std::path::Path, extra: &str) -> String {
    format!(
        "[publish]\nsocket = \"{}/gyrolat.sock\"\n{extra}",
        dir.display()
    )
}

#[test]
fn requests_are_answered_and_the_connection_kept() {
    let daemon = Daemon::start(&sim_config(""));
    let mut c = daemon.client();
    let (v, _) = c.until(Duration::from_secs(5), |v| v["class"] == "VERSION");
    assert_eq!(v["release"], env!("CARGO_PKG_VERSION"));
    assert!(v["proto_minor"].as_u64() >= Some(1), "{v}");
    let is_reply = |v: &serde_json::Value| v["class"] != "LATITUDE";

    // poll: one LATITUDE now (it may be preceded by a periodic one; the reply comes at once).
    c.send(r#"{"cmd":"poll"}"#);
    let t = Instant::now();
    let (v, _) = c.until(Duration::from_secs(2), |v| v["class"] == "LATITUDE");
    assert!(t.elapsed() < Duration::from_millis(900));
    for key in [
        "time",
        "status",
        "lat_deg",
        "lat_dms",
        "sigma_deg",
        "window_s",
        "samples",
        "eta_s",
        "earth_rate_deg_h",
        "gravity_m_s2",
        "faults",
        "frames",
    ] {
        assert!(v.get(key).is_some(), "LATITUDE lacks {key}: {v}");
    }

    c.until(Duration::from_secs(20), |v| status(v) == "converged");
    c.send(r#"{"cmd":"reset"}"#);
    let (ack, _) = c.until(Duration::from_secs(2), is_reply);
    assert_eq!(ack, serde_json::json!({"class": "ACK", "cmd": "reset"}));
    // The reset shows at once: averaging restarts, so the status leaves converged.
    let (after, _) = c.until(Duration::from_secs(2), |v| v["class"] == "LATITUDE");
    assert_ne!(status(&after), "converged", "{after}");
    assert!(after["window_s"].as_f64().unwrap() < 2.0, "{after}");

    for bad in [
        r#"{"cmd":"fly"}"#,
        "{not json",
        r#"["poll"]"#,
        &"x".repeat(10_000),
    ] {
        c.send(bad);
        let (err, _) = c.until(Duration::from_secs(2), is_reply);
        assert_eq!(err["class"], "ERROR", "{bad:.40}: {err}");
        assert!(!err["message"].as_str().unwrap().is_empty());
    }
    // Still connected and served.
    c.send(r#"{"cmd":"poll"}"#);
    c.until(Duration::from_secs(2), |v| v["class"] == "LATITUDE");
}

#[test]
fn sixty_four_subscribers_get_every_report_and_a_stalled_one_is_dropped() {
    let dir = tempfile::tempdir().unwrap();
    let extra = publish(dir.path(), "interval_s = 0.02\nmax_clients = 80");
    let daemon = Daemon::start_in(dir, &sim_config(&extra), &[]);
    // One that connects and never reads.
    let stalled = std::os::unix::net::UnixStream::connect(&daemon.socket).unwrap();
    let run_for = Duration::from_secs(30);
    let rss_start = daemon.rss_kb();
    let readers: Vec<_> = (0..64)
        .map(|_| {
            let mut c = daemon.client();
            std::thread::spawn(move || {
                let start = Instant::now();
                let mut times = Vec::new();
                while start.elapsed() < run_for {
                    let v = c.next().expect("a reading subscriber lost its connection");
                    if v["class"] == "LATITUDE" {
                        times.push(v["time"].as_str().unwrap().to_string());
                    }
                }
                times
            })
        })
        .collect();
    std::thread::sleep(run_for / 2);
    let rss_mid = daemon.rss_kb();
    let got: Vec<Vec<String>> = readers.into_iter().map(|r| r.join().unwrap()).collect();
    let rss_end = daemon.rss_kb();
    // Every subscriber saw the same reports, in order, with no gaps: compare the report times
    // over the span all of them were connected for.
    let first = got.iter().map(|t| t[0].clone()).max().unwrap();
    let last = got.iter().map(|t| t.last().unwrap().clone()).min().unwrap();
    let span = |t: &Vec<String>| -> Vec<String> {
        t.iter()
            .filter(|x| **x >= first && **x <= last)
            .cloned()
            .collect()
    };
    let reference = span(&got[0]);
    assert!(
        reference.len() > 1000,
        "only {} reports in 30 s at 50/s",
        reference.len()
    );
    for (i, t) in got.iter().enumerate() {
        assert_eq!(
            span(t),
            reference,
            "subscriber {i} missed or reordered reports"
        );
    }
    // The stalled client was dropped: what it has buffered ends in EOF, not a timeout.
    stalled
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    let mut sink = Vec::new();
    (&stalled)
        .read_to_end(&mut sink)
        .expect("the stalled client was not dropped");
    assert!(
        daemon.log_text().contains("not reading"),
        "{}",
        daemon.log_text()
    );
    // Memory stays bounded: no growth from the middle to the end of the run.
    assert!(
        rss_end < rss_mid + 4096,
        "RSS {rss_start} → {rss_mid} → {rss_end} kB"
    );
}

#[test]
fn a_client_beyond_max_clients_is_told_and_closed() {
    let dir = tempfile::tempdir().unwrap();
    let extra = publish(dir.path(), "max_clients = 2");
    let daemon = Daemon::start_in(dir, &sim_config(&extra), &[]);
    // The start-up probe's connection counts until the daemon sees it close: wait for a place.
    let admitted = || {
        let deadline = std::time::Instant::now() + Duration::from_secs(5);
        loop {
            let mut c = daemon.client();
            if c.next().unwrap()["class"] == "VERSION" {
                return c;
            }
            assert!(
                std::time::Instant::now() < deadline,
                "no place for a client"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    };
    let a = admitted();
    let mut b = admitted();
    let mut c = daemon.client();
    let v = c.next().unwrap();
    assert_eq!(v["class"], "ERROR");
    assert!(
        v["message"].as_str().unwrap().contains("too many clients"),
        "{v}"
    );
    assert!(c.next().is_none(), "the extra client was not closed");
    // The two admitted ones are unaffected; once one leaves, a new one gets in.
    drop(a);
    let _d = admitted();
    b.send(r#"{"cmd":"poll"}"#);
    b.until(Duration::from_secs(2), |v| v["class"] == "LATITUDE");
}

#[test]
fn socket_mode_and_removal_on_exit() {
    let dir = tempfile::tempdir().unwrap();
    let extra = publish(dir.path(), "socket_mode = \"0640\"");
    let mut daemon = Daemon::start_in(dir, &sim_config(&extra), &[]);
    let mode = std::fs::metadata(&daemon.socket)
        .unwrap()
        .permissions()
        .mode()
        & 0o777;
    assert_eq!(mode, 0o640);
    let status = daemon.stop();
    assert_eq!(status.code(), Some(0), "{}", daemon.log_text());
    assert!(!daemon.socket.exists(), "the socket file was left behind");
}

#[test]
fn a_live_socket_is_not_taken_over() {
    let dir = tempfile::tempdir().unwrap();
    let extra = publish(dir.path(), "");
    let first = Daemon::start_in(dir, &sim_config(&extra), &[]);
    let second_dir = tempfile::tempdir().unwrap();
    let mut second = Daemon::spawn(second_dir, &sim_config(&extra), &[]);
    let status = second.wait(Duration::from_secs(10));
    assert_eq!(status.code(), Some(1));
    assert!(
        second.log_text().contains("another gyrolatd is listening"),
        "{}",
        second.log_text()
    );
    // The first one still serves.
    let mut c = Client::connect(&first.socket);
    assert_eq!(c.next().unwrap()["class"], "VERSION");
}

#[test]
fn a_stale_socket_is_replaced() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("gyrolat.sock");
    drop(std::os::unix::net::UnixListener::bind(&path).unwrap()); // left behind by a crash
    let extra = publish(dir.path(), "");
    let daemon = Daemon::start_in(dir, &sim_config(&extra), &[]);
    assert_eq!(daemon.client().next().unwrap()["class"], "VERSION");
}

/// Starts a daemon whose socket path holds what `setup` put there, and checks that it exits 1
/// saying `says`, and that the path (and what a symbolic link points to) is untouched: the same
/// inode, the same content. `setup` returns what must stay alive meanwhile (a live socket).
fn refused<T>(says: &str, setup: impl FnOnce(&Path) -> T) {
    use std::os::unix::fs::MetadataExt;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("gyrolat.sock");
    let keep = setup(&path);
    let before = std::fs::symlink_metadata(&path).unwrap();
    let target = std::fs::metadata(&path).ok().map(|m| m.ino());
    // (Reading a FIFO would wait for a writer: only regular files are read.)
    let read = |path: &Path| {
        let file = std::fs::metadata(path).is_ok_and(|m| m.is_file());
        file.then(|| std::fs::read(path).unwrap())
    };
    let content = read(&path);
    let extra = publish(dir.path(), "");
    let mut daemon = Daemon::spawn(dir, &sim_config(&extra), &[]);
    let status = daemon.wait(Duration::from_secs(10));
    let log = daemon.log_text();
    assert_eq!(status.code(), Some(1), "{log}");
    assert!(log.contains(says), "{log}");
    let after = std::fs::symlink_metadata(&path).expect("the path was removed");
    assert_eq!((after.dev(), after.ino()), (before.dev(), before.ino()));
    assert_eq!(std::fs::metadata(&path).ok().map(|m| m.ino()), target);
    assert_eq!(read(&path), content);
    drop(keep);
}

#[test]
fn another_program_s_live_socket_of_any_type_is_left_alone() {
    use socket2::{Domain, SockAddr, Socket, Type};
    // A datagram socket (a path mistyped as /dev/log): a stream connect gives EPROTOTYPE.
    refused("not a stale gyrolatd socket", |path| {
        let s = std::os::unix::net::UnixDatagram::bind(path).unwrap();
        // It still works afterwards: checked by the caller's drop order, and here.
        let client = std::os::unix::net::UnixDatagram::unbound().unwrap();
        client.send_to(b"hello", path).unwrap();
        s
    });
    refused("not a stale gyrolatd socket", |path| {
        let s = Socket::new(Domain::UNIX, Type::SEQPACKET, None).unwrap();
        s.bind(&SockAddr::unix(path).unwrap()).unwrap();
        s.listen(1).unwrap();
        s
    });
    // A live stream socket of another program: it answers, so it is in use.
    refused("another gyrolatd is listening", |path| {
        std::os::unix::net::UnixListener::bind(path).unwrap()
    });
}

#[test]
fn a_fifo_a_directory_and_a_symbolic_link_are_left_alone() {
    refused("is a FIFO, not a socket", |path| {
        nix::unistd::mkfifo(path, nix::sys::stat::Mode::from_bits_truncate(0o600)).unwrap();
    });
    refused("is a directory, not a socket", |path| {
        std::fs::create_dir(path).unwrap();
    });
    // A link to a file elsewhere: neither the link nor its target is touched.
    let elsewhere = tempfile::tempdir().unwrap();
    let target = elsewhere.path().join("precious");
    std::fs::write(&target, b"someone else's").unwrap();
    refused("is a symbolic link, not a socket", |path| {
        std::os::unix::fs::symlink(&target, path).unwrap();
    });
    assert_eq!(std::fs::read(&target).unwrap(), b"someone else's");
    // A link to a stale socket is not followed either.
    let stale = elsewhere.path().join("stale.sock");
    drop(std::os::unix::net::UnixListener::bind(&stale).unwrap());
    refused("is a symbolic link, not a socket", |path| {
        std::os::unix::fs::symlink(&stale, path).unwrap();
    });
    assert!(stale.exists());
}

#[test]
fn a_file_that_is_not_a_socket_is_left_alone() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("gyrolat.sock");
    std::fs::File::create(&path)
        .unwrap()
        .write_all(b"not yours")
        .unwrap();
    let extra = publish(dir.path(), "");
    let mut daemon = Daemon::spawn(dir, &sim_config(&extra), &[]);
    let status = daemon.wait(Duration::from_secs(10));
    assert_eq!(status.code(), Some(1));
    assert!(
        daemon.log_text().contains("not a socket"),
        "{}",
        daemon.log_text()
    );
    assert_eq!(std::fs::read(&path).unwrap(), b"not yours");
}

/// Request lines of arbitrary bytes (seeded): each is answered by one `ERROR` (or, by chance,
/// a valid reply), in order, and the connection stays up and served.
#[test]
fn arbitrary_request_bytes_are_each_answered_and_the_connection_kept() {
    use rand::{RngExt, SeedableRng};
    let daemon = Daemon::start(&sim_config(""));
    let mut c = daemon.client();
    c.until(Duration::from_secs(5), |v| v["class"] == "VERSION");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(14);
    for i in 0..300 {
        let len = rng.random_range(0..if i % 10 == 0 { 6000 } else { 200 });
        let mut line: Vec<u8> = (0..len).map(|_| rng.random::<u8>()).collect();
        line.retain(|&b| b != b'\n');
        line.push(b'\n');
        c.writer.write_all(&line).unwrap();
        let (reply, _) = c.until(Duration::from_secs(5), |v| v["class"] != "LATITUDE");
        assert!(
            ["ERROR", "ACK"].contains(&reply["class"].as_str().unwrap()),
            "line {i}: {reply}"
        );
    }
    c.send(r#"{"cmd":"poll"}"#);
    c.until(Duration::from_secs(2), |v| v["class"] == "LATITUDE");
}

/// A thousand clients come and go: the daemon's descriptors are what they were.
#[test]
fn a_thousand_connect_disconnect_cycles_leak_no_descriptor() {
    let daemon = Daemon::start(&sim_config(""));
    let mut first = daemon.client();
    first.until(Duration::from_secs(5), |v| v["class"] == "VERSION");
    let before = daemon.fd_count();
    for i in 0..1000 {
        let s = std::os::unix::net::UnixStream::connect(&daemon.socket).unwrap();
        if i % 2 == 0 {
            // Half of them say something first, half hang up at once. Under load the daemon may
            // already have refused this one (more than max_clients not yet seen to hang up):
            // the write then meets a closed socket, which is no leak.
            match (&s).write_all(b"{\"cmd\":\"poll\"}\n") {
                Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
                other => other.unwrap(),
            }
        }
        drop(s);
    }
    // The daemon notices each hang-up at its next read or write.
    let deadline = Instant::now() + Duration::from_secs(10);
    while daemon.fd_count() > before && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(100));
    }
    assert_eq!(daemon.fd_count(), before, "descriptors leaked");
    first.send(r#"{"cmd":"poll"}"#);
    first.until(Duration::from_secs(2), |v| v["class"] == "LATITUDE");
}

/// A client that sends one byte a second for 20 s (a slow loris) holds no more than its
/// capped line buffer, and the daemon's reports to another client keep their interval.
#[test]
fn a_client_sending_a_byte_a_second_delays_nobody() {
    let daemon = Daemon::start(&sim_config(""));
    let rss_start = daemon.rss_kb();
    let mut slow = daemon.client();
    slow.until(Duration::from_secs(5), |v| v["class"] == "VERSION");
    let socket = daemon.socket.clone();
    let watcher = std::thread::spawn(move || {
        let mut c = Client::connect(&socket);
        c.until(Duration::from_secs(5), |v| v["class"] == "VERSION");
        let (mut last, mut worst) = (Instant::now(), Duration::ZERO);
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(20) {
            let v = c.next().expect("the watcher was dropped");
            if v["class"] == "LATITUDE" {
                worst = worst.max(last.elapsed());
                last = Instant::now();
            }
        }
        worst
    });
    // The slow client's reports pile up unread in its own socket meanwhile: it is dropped
    // when its queue is full, or served, but never slows the watcher.
    for _ in 0..20 {
        if slow.writer.write_all(b"x").is_err() {
            break;
        }
        std::thread::sleep(Duration::from_secs(1));
    }
    let worst = watcher.join().unwrap();
    assert!(
        worst < Duration::from_millis(1500),
        "a report was {worst:?} late"
    );
    let rss_end = daemon.rss_kb();
    assert!(
        rss_end < rss_start + 2048,
        "RSS grew from {rss_start} to {rss_end} kB"
    );
    // What it sent is one line of junk: one ERROR, once it ends the line (if still connected).
    if slow.writer.write_all(b"\n").is_ok() {
        let got = slow.until(Duration::from_secs(5), |v| v["class"] == "ERROR");
        assert!(
            got.0["message"].as_str().unwrap().contains("JSON"),
            "{:?}",
            got.0
        );
    }
}

/// Not a test of its own: the other user's side of the test below, which runs this binary again
/// as that user with `GYROLAT_TEST_RESET_SOCKET` set. It sends `reset` and prints the reply.
#[test]
fn reset_as_this_process_user() {
    let Ok(path) = std::env::var("GYROLAT_TEST_RESET_SOCKET") else {
        return;
    };
    let mut c = Client::connect(Path::new(&path));
    c.send(r#"{"cmd":"reset"}"#);
    let (v, _) = c.until(Duration::from_secs(5), |v| {
        v["class"] == "ACK" || v["class"] == "ERROR"
    });
    println!("REPLY {v}");
}

/// `reset` from another user's process, as the kernel tells the daemon (SO_PEERCRED).
fn reset_as(uid: u32, gid: u32, socket: &Path) -> serde_json::Value {
    use std::os::unix::process::CommandExt;
    // The test's name in this binary: its module's path less the crate's name.
    let module = module_path!().split_once("::").map_or("", |(_, m)| m);
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            &format!("{module}::reset_as_this_process_user"),
            "--exact",
            "--nocapture",
        ])
        .env("GYROLAT_TEST_RESET_SOCKET", socket)
        .uid(uid)
        .gid(gid)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let reply = stdout
        .lines()
        .find_map(|l| l.strip_prefix("REPLY "))
        .unwrap_or_else(|| {
            panic!(
                "no reply as uid {uid}: {stdout} {}",
                String::from_utf8_lossy(&out.stderr)
            )
        });
    serde_json::from_str(reply).unwrap()
}

/// A reader that is not root, the daemon's user or in `[publish] control_group` cannot reset
/// everyone's averaging; once its group is the control group (a reload), it can; root always can.
#[test]
fn only_root_our_user_and_the_control_group_may_reset() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { nix::libc::geteuid() } != 0 {
        eprintln!("skipped: only root can connect as another user");
        return;
    }
    let (nobody, nogroup) = (65534, 65534);
    let group = nix::unistd::Group::from_gid(nix::unistd::Gid::from_raw(nogroup))
        .unwrap()
        .expect("a group 65534")
        .name;
    let dir = tempfile::tempdir().unwrap();
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
    let publish = "[publish]\nsocket = \"{dir}/gyrolat.sock\"\nsocket_mode = \"0666\"\n";
    let mut d = Daemon::start_in(dir, &sim_config(publish), &[]);
    let mut c = d.client();
    c.until(Duration::from_secs(20), |v| status(v) == "converged");

    // Not in the default group (gyrolat-admin, absent here): refused, averaging goes on.
    let refused = reset_as(nobody, nogroup, &d.socket);
    assert_eq!(refused["class"], "ERROR", "{refused}");
    let why = refused["message"].as_str().unwrap();
    assert!(
        why.contains("reset refused") && why.contains("uid 65534"),
        "{why}"
    );
    assert!(why.contains("control_group"), "{why}");
    let after = c.poll_until(Duration::from_secs(2), |_| true);
    assert_eq!(status(&after), "converged", "{after}");
    assert!(after["window_s"].as_f64().unwrap() > 5.0, "{after}");
    assert_eq!(d.log_text().matches("reset refused").count(), 1);

    // Its group made the control group by a reload: honoured.
    let config = std::fs::read_to_string(&d.config).unwrap();
    std::fs::write(
        &d.config,
        config.replace(
            "[publish]\n",
            &format!("[publish]\ncontrol_group = \"{group}\"\n"),
        ),
    )
    .unwrap();
    d.signal(nix::sys::signal::Signal::SIGHUP);
    d.wait_for_log(Duration::from_secs(5), |log| {
        log.contains("config reloaded")
    });
    let ack = reset_as(nobody, nogroup, &d.socket);
    assert_eq!(ack, serde_json::json!({"class": "ACK", "cmd": "reset"}));
    let reset = c.poll_until(Duration::from_secs(2), |v| {
        v["window_s"].as_f64() < Some(2.0)
    });
    assert_ne!(status(&reset), "converged", "{reset}");

    // Root: always.
    c.until(Duration::from_secs(20), |v| status(v) == "converged");
    c.send(r#"{"cmd":"reset"}"#);
    let (v, _) = c.until(Duration::from_secs(2), |v| v["class"] == "ACK");
    assert_eq!(v["cmd"], "reset");
    d.stop();
}
