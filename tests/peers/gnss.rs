//! `[gnss]` against Debian's gpsd (from apt; bash tests/run.sh installs it), fed NMEA fixes over its
//! `udp://` source: an honest fix agrees with the inertial latitude, a spoofed one is found out
//! within seconds without touching the inertial status, and gpsd killed and started again is
//! followed without the reports missing a beat.

use crate::common;

use common::{Daemon, free_port, status};
use serde_json::Value;
use std::net::UdpSocket;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI64, Ordering};
use std::time::{Duration, Instant};

/// gpsd in the foreground on `tcp`, reading NMEA from UDP port `udp`; returns once it listens.
fn gpsd(tcp: u16, udp: u16) -> Child {
    let bin = ["/usr/sbin/gpsd", "/usr/bin/gpsd"]
        .into_iter()
        .find(|p| std::path::Path::new(p).exists())
        .expect("gpsd is needed (bash tests/run.sh installs Debian's gpsd)");
    let child = Command::new(bin)
        .args(["-N", "-n", "-S", &tcp.to_string()])
        .arg(format!("udp://127.0.0.1:{udp}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    while std::net::TcpStream::connect(("127.0.0.1", tcp)).is_err() {
        assert!(Instant::now() < deadline, "gpsd did not listen on {tcp}");
        std::thread::sleep(Duration::from_millis(50));
    }
    child
}

fn nmea(body: &str) -> String {
    let sum = body.bytes().fold(0u8, |a, b| a ^ b);
    format!("${body}*{sum:02X}\r\n")
}

/// Sends a GNSS receiver's RMC and GGA at 5 Hz to gpsd's UDP port, at the latitude in
/// `micro_deg` (north, whole degrees and minutes as NMEA writes them), until `stop`.
fn feed(udp: u16, micro_deg: Arc<AtomicI64>, stop: Arc<AtomicBool>) {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    while !stop.load(Ordering::Relaxed) {
        let lat = micro_deg.load(Ordering::Relaxed) as f64 * 1e-6;
        let (deg, min) = (lat.trunc(), lat.fract() * 60.0);
        let now = time_of_day();
        let fields = format!("{:02}{:07.4},N,03031.0000,E", deg as u32, min);
        let rmc = nmea(&format!("GPRMC,{now},A,{fields},0.0,0.0,221226,,,A"));
        let gga = nmea(&format!("GPGGA,{now},{fields},1,09,0.9,120.0,M,0.0,M,,"));
        // gpsd may be down (the test stops it): what is lost then is lost.
        let _ = socket.send_to(format!("{rmc}{gga}").as_bytes(), ("127.0.0.1", udp));
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// UTC time of day as NMEA's hhmmss.ss.
fn time_of_day() -> String {
    let s = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
        % 86_400.0;
    let (h, m) = ((s / 3600.0) as u32, ((s % 3600.0) / 60.0) as u32);
    format!("{h:02}{m:02}{:05.2}", s % 60.0)
}

#[test]
fn gpsd_s_fixes_are_checked_against_the_inertial_latitude() {
    let (tcp, udp) = (free_port(), free_port());
    let mut gpsd_child = gpsd(tcp, udp);
    let lat = Arc::new(AtomicI64::new(50_450_000));
    let stop = Arc::new(AtomicBool::new(false));
    let feeder = std::thread::spawn({
        let (lat, stop) = (lat.clone(), stop.clone());
        move || feed(udp, lat, stop)
    });
    let extra = format!(
        "[gnss]\ngpsd = \"127.0.0.1:{tcp}\"\n[publish]\nsocket = \"{{dir}}/gyrolat.sock\"\ninterval_s = 0.5\n"
    );
    let daemon = Daemon::start(&common::sim_config(50.45, &extra));
    let mut sub = daemon.client();
    let (honest, _) = sub.until(Duration::from_secs(60), |v| {
        status(v) == "converged" && v["gnss"]["consistent"] == true
    });
    let g = &honest["gnss"];
    assert!(
        (g["lat_deg"].as_f64().unwrap() - 50.45).abs() < 1e-6,
        "{honest}"
    );
    assert!(g["age_s"].as_f64().unwrap() < 1.0, "{honest}");

    // A spoofer moves the fix 2.45° south: found out within 10 s, the inertial status as it was.
    lat.store(48_000_000, Ordering::Relaxed);
    let (spoofed, _) = sub.until(Duration::from_secs(10), |v| {
        v["gnss"]["consistent"] == false
    });
    let diff = spoofed["gnss"]["diff_deg"].as_f64().unwrap();
    assert!((diff + 2.45).abs() < 0.1, "{spoofed}");
    assert!(spoofed["gnss"]["z"].as_f64().unwrap() < -4.0, "{spoofed}");
    assert_eq!(status(&spoofed), "converged", "{spoofed}");
    assert!(
        spoofed["faults"].as_array().unwrap().is_empty(),
        "{spoofed}"
    );

    // gpsd killed: gnss goes null, the reports keep their interval; started again: back.
    gpsd_child.kill().unwrap();
    gpsd_child.wait().unwrap();
    let mut arrivals = vec![Instant::now()];
    let mut seen = |v: &Value| {
        if v["class"] == "LATITUDE" {
            arrivals.push(Instant::now());
        }
    };
    let (gone, _) = sub.until(Duration::from_secs(5), |v| {
        seen(v);
        v["class"] == "LATITUDE" && v["gnss"].is_null()
    });
    assert_eq!(status(&gone), "converged");
    let mut gpsd_child = gpsd(tcp, udp);
    let (back, _) = sub.until(Duration::from_secs(15), |v| {
        seen(v);
        v["gnss"]["consistent"] == false
    });
    assert!(
        (back["gnss"]["lat_deg"].as_f64().unwrap() - 48.0).abs() < 1e-6,
        "{back}"
    );
    let gaps: Vec<f64> = arrivals
        .windows(2)
        .map(|w| (w[1] - w[0]).as_secs_f64())
        .collect();
    let worst = gaps.iter().cloned().fold(0.0, f64::max);
    assert!(
        worst < 1.0,
        "a report came {worst:.2} s after the one before: {gaps:?}"
    );

    stop.store(true, Ordering::Relaxed);
    feeder.join().unwrap();
    gpsd_child.kill().unwrap();
    let _ = gpsd_child.wait();
    // One warning an episode: the spoof, and the spoof again once gpsd is back (an episode ends
    // when there is no fix), not one a report.
    let log = daemon.log_text();
    assert_eq!(
        log.matches("the GNSS is not to be trusted").count(),
        2,
        "{log}"
    );
    assert!(log.contains("gnss: gpsd at"), "{log}");
}

/// A reload that points `[gnss]` elsewhere (here: at nothing) drops the fix at once, and the
/// client it replaces, cancelled, cannot bring it back: it publishes into a channel no one
/// reads any more. Every report after the reload is without `gnss`.
#[test]
fn a_reload_drops_the_old_gpsd_s_fix_for_good() {
    let (tcp, udp) = (free_port(), free_port());
    let mut gpsd_child = gpsd(tcp, udp);
    let lat = Arc::new(AtomicI64::new(50_450_000));
    let stop = Arc::new(AtomicBool::new(false));
    let feeder = std::thread::spawn({
        let (lat, stop) = (lat.clone(), stop.clone());
        move || feed(udp, lat, stop)
    });
    let extra = format!(
        "[gnss]\ngpsd = \"127.0.0.1:{tcp}\"\n[publish]\nsocket = \"{{dir}}/gyrolat.sock\"\ninterval_s = 0.1\n"
    );
    let daemon = Daemon::start(&common::sim_config(50.45, &extra));
    let mut sub = daemon.client();
    sub.until(Duration::from_secs(20), |v| {
        v["gnss"]["lat_deg"].is_number()
    });

    let nowhere = free_port();
    let config = std::fs::read_to_string(&daemon.config).unwrap();
    std::fs::write(
        &daemon.config,
        config.replace(&format!(":{tcp}\""), &format!(":{nowhere}\"")),
    )
    .unwrap();
    daemon.signal(nix::sys::signal::Signal::SIGHUP);
    daemon.wait_for_log(Duration::from_secs(10), |log| {
        log.contains("config reloaded")
    });
    // Reports queued before the reload may still carry the fix; from the first without it on,
    // none may (an old fix would show for its 10 s).
    sub.until(Duration::from_secs(5), |v| {
        v["class"] == "LATITUDE" && v["gnss"].is_null()
    });
    let end = Instant::now() + Duration::from_secs(3);
    let mut reports = 0;
    while Instant::now() < end {
        let v = sub.next().expect("the daemon went away");
        if v["class"] == "LATITUDE" {
            assert!(v["gnss"].is_null(), "a fix after the reload: {v}");
            reports += 1;
        }
    }
    assert!(reports >= 10, "{reports} reports in 3 s");

    stop.store(true, Ordering::Relaxed);
    feeder.join().unwrap();
    gpsd_child.kill().unwrap();
    let _ = gpsd_child.wait();
    let log = daemon.log_text();
    assert!(
        log.contains(&format!("gnss: gpsd at 127.0.0.1:{nowhere}")),
        "{log}"
    );
}
