//! The bridge against Debian's mosquitto over TLS with a password file, read back by Debian's
//! `mosquitto_sub` (MQTT 5): the retained state a late subscriber gets, `offline` however the
//! bridge ends, the broker's restart, and refusals (a wrong CA, a wrong password, TLS to a
//! plaintext listener) that let nothing through and are retried without spinning.

mod common;

use common::*;
use nix::sys::signal::Signal;
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The daemon's own reports, as `gyrolat watch --json` prints them from its socket, for
/// `secs`: each line as JSON.
fn socket_reports(socket: &Path, secs: u64) -> std::thread::JoinHandle<Vec<Value>> {
    let gyrolat = gyrolatd().with_file_name("gyrolat");
    let socket = socket.to_path_buf();
    std::thread::spawn(move || {
        let mut child = Command::new("timeout")
            .arg(secs.to_string())
            .arg(gyrolat)
            .args(["watch", "--json", "--socket"])
            .arg(&socket)
            .stdout(Stdio::piped())
            .spawn()
            .expect("gyrolat watch");
        let out = BufReader::new(child.stdout.take().unwrap());
        let lines = out
            .lines()
            .map_while(Result::ok)
            .filter_map(|l| serde_json::from_str::<Value>(&l).ok())
            .filter(|v| v["class"] == "LATITUDE")
            .collect();
        let _ = child.wait();
        lines
    })
}

/// A subscriber that comes after the first report gets the retained `latitude` and `status
/// online`, and once converged `fix`: each JSON the socket's report of the same time, key for
/// key and value for value.
#[test]
fn a_late_subscriber_gets_the_retained_state_as_the_socket_has_it() {
    let dir = tempfile::tempdir().unwrap();
    let broker = Broker::new(dir.path());
    let mut gyrolatd = daemon(dir.path());
    let socket = dir.path().join("gyrolat.sock");
    let direct = socket_reports(&socket, 25);
    let bridge = Bridge::start(
        dir.path(),
        "bridge",
        &broker.bridge_config(&socket, "truck7", ""),
    );
    // Converged (the simulator at 20× real time) and published: then a subscriber arrives.
    let early = Sub::new(&broker, true, "gyrolat/truck7/fix");
    let fixed = early.wait(0, 20.0, |_| true);
    assert!(
        fixed.is_some(),
        "no fix within 20 s; the bridge said:\n{}",
        bridge.log()
    );
    let late = Sub::new(&broker, true, "gyrolat/truck7/#");
    assert!(late.wait(0, 5.0, |g| g.topic.ends_with("/fix")).is_some());
    std::thread::sleep(Duration::from_millis(300));
    let got = late.all();
    let first = |leaf: &str| {
        got.iter()
            .find(|g| g.topic == format!("gyrolat/truck7/{leaf}"))
            .unwrap_or_else(|| panic!("no {leaf} in {got:?}"))
            .clone()
    };
    let (latitude, fix, status) = (first("latitude"), first("fix"), first("status"));
    assert!(
        latitude.retained && fix.retained && status.retained,
        "{got:?}"
    );
    assert_eq!(status.payload, "online");
    drop(bridge);
    let _ = gyrolatd.kill();
    let _ = gyrolatd.wait();
    let direct = direct.join().unwrap();
    for g in [&latitude, &fix] {
        let v: Value = serde_json::from_str(&g.payload).unwrap();
        // Two reports may share a time to the millisecond (one at a change of status, one at
        // the interval): the payload is one of them, whole.
        let same: Vec<&Value> = direct.iter().filter(|d| d["time"] == v["time"]).collect();
        assert!(
            same.contains(&&v),
            "{} of {}: not on the socket as it is: {v}\nthe socket's of that time: {same:?}",
            g.topic,
            v["time"]
        );
    }
    let f: Value = serde_json::from_str(&fix.payload).unwrap();
    assert_eq!(f["status"], "converged");
}

/// Frozen (SIGSTOP): the broker says `offline` (the will) after 1.5 keep-alives (as the broker
/// checks them), and the
/// bridge is back online after SIGCONT; killed (SIGKILL): `offline` at once; stopped (SIGTERM):
/// `offline` said by the bridge itself, then a clean disconnect (which suppresses the will).
#[test]
fn offline_however_the_bridge_ends() {
    let dir = tempfile::tempdir().unwrap();
    let broker = Broker::new(dir.path());
    let mut gyrolatd = daemon(dir.path());
    let socket = dir.path().join("gyrolat.sock");
    let config = broker.bridge_config(&socket, "van2", "keep_alive_s = 5");
    let sub = Sub::new(&broker, true, "gyrolat/van2/status");
    let status = |from: usize, text: &'static str, secs: f64| {
        sub.wait(from, secs, move |g| g.payload == text)
    };
    let bridge = Bridge::start(dir.path(), "bridge", &config);
    assert!(status(0, "online", 10.0).is_some(), "{}", bridge.log());

    let n = sub.count();
    let frozen = Instant::now();
    signal(&bridge.child, Signal::SIGSTOP);
    let offline = status(n, "offline", 18.0).map(|g| g.at - frozen);
    signal(&bridge.child, Signal::SIGCONT);
    let offline = offline.expect("no offline after SIGSTOP");
    eprintln!("offline {offline:?} after SIGSTOP (keep-alive 5 s)");
    // 1.5 keep-alives as mosquitto 2.0.11 counts them: whole seconds (over 7 s of silence for
    // 5 s), checked in a sweep every 6 s (its keepalive.c: `last_keepalive_check + 5 < now`),
    // so 8 to 14 s, and a second for its clock's whole seconds; never before the 1.5.
    assert!(
        (Duration::from_millis(7000)..=Duration::from_millis(15_000)).contains(&offline),
        "offline {offline:?} after SIGSTOP, keep-alive 5 s"
    );
    assert!(
        status(n, "online", 10.0).is_some(),
        "not online again after SIGCONT:\n{}",
        bridge.log()
    );

    let n = sub.count();
    let mut bridge = bridge;
    let killed = Instant::now();
    signal(&bridge.child, Signal::SIGKILL);
    let _ = bridge.child.wait();
    let offline = status(n, "offline", 5.0)
        .map(|g| g.at - killed)
        .expect("no offline after SIGKILL");
    eprintln!("offline {offline:?} after SIGKILL");
    assert!(
        offline <= Duration::from_millis(1000),
        "offline {offline:?} after SIGKILL"
    );

    let mut bridge = Bridge::start(dir.path(), "bridge2", &config);
    let n = sub.count();
    assert!(status(n, "online", 10.0).is_some(), "{}", bridge.log());
    let n = sub.count();
    signal(&bridge.child, Signal::SIGTERM);
    let exit = bridge.child.wait().unwrap();
    let said = status(n, "offline", 5.0);
    let _ = gyrolatd.kill();
    let _ = gyrolatd.wait();
    assert!(exit.success(), "exit {exit:?}:\n{}", bridge.log());
    assert!(
        said.is_some(),
        "no offline after SIGTERM:\n{}",
        bridge.log()
    );
    // mosquitto logs "disconnected." for a DISCONNECT, and "closed its connection" or "exceeded
    // timeout" (with the will) otherwise: the last of the bridge's sessions ended cleanly.
    let log = broker.log();
    let last = log
        .lines()
        .rfind(|l| l.contains("gyrolat-van2") && l.contains("isconnect"));
    assert!(
        last.is_some_and(|l| l.contains("Client gyrolat-van2 disconnected")),
        "mosquitto's last word on the bridge: {last:?}"
    );
}

/// The broker stopped for 8 s and started again (it keeps nothing: `persistence false`): the
/// bridge, at ≤ 1 % of a core meanwhile, publishes within 5 s of its return.
#[test]
fn the_broker_away_and_back() {
    let dir = tempfile::tempdir().unwrap();
    let mut broker = Broker::new(dir.path());
    let mut gyrolatd = daemon(dir.path());
    let socket = dir.path().join("gyrolat.sock");
    let bridge = Bridge::start(
        dir.path(),
        "bridge",
        &broker.bridge_config(&socket, "bus3", ""),
    );
    let sub = Sub::new(&broker, true, "gyrolat/bus3/latitude");
    assert!(sub.wait(0, 10.0, |_| true).is_some(), "{}", bridge.log());
    drop(sub);
    broker.stop();
    std::thread::sleep(Duration::from_secs(1));
    let (cpu0, t0) = (bridge.cpu_s(), Instant::now());
    std::thread::sleep(Duration::from_secs(8));
    let share = (bridge.cpu_s() - cpu0) / t0.elapsed().as_secs_f64();
    broker.start();
    let back = Instant::now();
    let sub = Sub::new(&broker, true, "gyrolat/bus3/#");
    let first = sub.wait(0, 10.0, |g| g.topic.ends_with("/latitude"));
    let _ = gyrolatd.kill();
    let _ = gyrolatd.wait();
    let log = bridge.log();
    let after = first
        .map(|g| g.at - back)
        .unwrap_or_else(|| panic!("nothing after the broker's return:\n{log}"));
    assert!(
        after <= Duration::from_secs(5),
        "published {after:?} after the broker's return:\n{log}"
    );
    eprintln!(
        "the broker away 8 s: {:.2} % of a core; published {after:?} after its return",
        share * 100.0
    );
    assert!(
        share <= 0.01,
        "{:.2} % of a core while the broker was away",
        share * 100.0
    );
    let episodes = log.matches("retrying every").count();
    assert_eq!(episodes, 1, "one line for the outage:\n{log}");
}

/// A wrong CA, a wrong password, and an mqtts:// url on the plaintext listener: nothing gets
/// through (a subscriber on each listener hears nothing of any of them), each says why in one
/// line, and each tries again at the backoff's pace, not in a loop.
#[test]
fn refused_connections_let_nothing_through_and_are_retried_calmly() {
    let dir = tempfile::tempdir().unwrap();
    let broker = Broker::new(dir.path());
    make_ca(dir.path(), "other");
    let mut gyrolatd = daemon(dir.path());
    let socket = dir.path().join("gyrolat.sock");
    let on_tls = Sub::new(&broker, true, "gyrolat/#");
    let on_plain = Sub::new(&broker, false, "gyrolat/#");
    let base = broker.bridge_config(&socket, "ID", "");
    let wrong_ca = base.replace("ID", "wrong-ca").replace(
        &format!("{:?}", dir.path().join("ca.pem")),
        &format!("{:?}", dir.path().join("other.pem")),
    );
    let wrong_pw = base.replace("ID", "wrong-pw").replace(
        &format!("{:?}", broker.password_file(PASSWORD)),
        &format!("{:?}", broker.password_file("not-it")),
    );
    let plain = base.replace("ID", "plain").replace(
        &format!("127.0.0.1:{}", broker.tls),
        &format!("127.0.0.1:{}", broker.plain),
    );
    let bridges: Vec<(&str, Bridge)> = [
        ("wrong-ca", wrong_ca),
        ("wrong-pw", wrong_pw),
        ("plain", plain),
    ]
    .iter()
    .map(|(n, c)| (*n, Bridge::start(dir.path(), n, c)))
    .collect();
    let t0 = Instant::now();
    std::thread::sleep(Duration::from_secs(12));
    let cpu: Vec<f64> = bridges
        .iter()
        .map(|(_, b)| b.cpu_s() / t0.elapsed().as_secs_f64())
        .collect();
    let _ = gyrolatd.kill();
    let _ = gyrolatd.wait();
    assert_eq!(
        on_tls.all().len() + on_plain.all().len(),
        0,
        "{:?} {:?}",
        on_tls.all(),
        on_plain.all()
    );
    let mlog = broker.log();
    for ((name, bridge), cpu) in bridges.iter().zip(cpu) {
        let log = bridge.log();
        let lines: Vec<&str> = log
            .lines()
            .filter(|l| l.contains("retrying every"))
            .collect();
        assert_eq!(lines.len(), 1, "{name}: one line for the episode:\n{log}");
        let why = match *name {
            "wrong-ca" => "UnknownIssuer",
            "wrong-pw" => "the broker refused",
            _ => "TLS",
        };
        assert!(lines[0].contains(why), "{name}: {}", lines[0]);
        assert!(cpu < 0.02, "{name}: {:.1} % of a core", cpu * 100.0);
        // Attempts: the backoff (0.25 s doubling to 3 s) allows 7 or so in 12 s; a loop, hundreds.
        if *name == "wrong-pw" {
            let tries = mlog.matches("disconnected, not authorised").count();
            assert!(
                (2..=20).contains(&tries),
                "{name}: {tries} lines of mosquitto's"
            );
        }
    }
    let news = mlog.matches("New connection from 127.0.0.1").count();
    assert!(
        (8..=60).contains(&news),
        "{news} connections in 12 s from three bridges and two subscribers"
    );
}

/// A broker that asks for a client certificate: the bridge with `cert_file` and `key_file`
/// gets through; without them, it is refused, and says so.
#[test]
fn a_client_certificate_goes_to_a_broker_that_asks_for_one() {
    let dir = tempfile::tempdir().unwrap();
    let broker = Broker::new(dir.path());
    let mut gyrolatd = daemon(dir.path());
    let socket = dir.path().join("gyrolat.sock");
    let mtls = |id: &str, more: &str| {
        broker.bridge_config(&socket, id, more).replace(
            &format!("127.0.0.1:{}", broker.tls),
            &format!("127.0.0.1:{}", broker.mtls),
        )
    };
    let cert = format!(
        "cert_file = {:?}\nkey_file = {:?}",
        dir.path().join("ca-client.pem"),
        dir.path().join("ca-client.key")
    );
    let with = Bridge::start(dir.path(), "with", &mtls("with-cert", &cert));
    let without = Bridge::start(dir.path(), "without", &mtls("no-cert", ""));
    let sub = Sub::new(&broker, true, "gyrolat/#");
    let got = sub.wait(0, 10.0, |g| g.topic == "gyrolat/with-cert/latitude");
    std::thread::sleep(Duration::from_secs(2));
    let _ = gyrolatd.kill();
    let _ = gyrolatd.wait();
    assert!(
        got.is_some(),
        "nothing from the bridge with a certificate:\n{}",
        with.log()
    );
    let others: Vec<Got> = sub
        .all()
        .into_iter()
        .filter(|g| g.topic.contains("no-cert"))
        .collect();
    assert!(others.is_empty(), "{others:?}");
    let log = without.log();
    assert_eq!(log.matches("retrying every").count(), 1, "{log}");
}
