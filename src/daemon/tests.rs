//! The whole daemon in one process, on a real socket and tokio's real clock, with a `[state]`
//! disk of the test's own: one whose every write takes 1.5 s.

use super::*;
use crate::config::Config;
use crate::daemon::state;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::net::UnixStream;

/// How long each of [`slow_disk`]'s writes takes.
const SLOW: Duration = Duration::from_millis(1500);
/// Writes [`slow_disk`] has begun.
static WRITES: AtomicUsize = AtomicUsize::new(0);

fn slow_disk(path: &std::path::Path, stored: &state::Stored) -> std::io::Result<()> {
    WRITES.fetch_add(1, Ordering::SeqCst);
    std::thread::sleep(SLOW);
    state::write(path, stored)
}

/// The state file's `written_unix_s` (its header line, then the JSON body).
fn written_unix_s(path: &std::path::Path) -> f64 {
    let text = std::fs::read_to_string(path).unwrap();
    let body = text.split_once('\n').unwrap().1;
    let v: serde_json::Value = serde_json::from_str(body).unwrap();
    v["written_unix_s"].as_f64().unwrap()
}

fn largest_gap(times: &[Instant]) -> Duration {
    (times.windows(2).map(|w| w[1] - w[0]).max()).unwrap_or(Duration::MAX)
}

/// With writes of 1.5 s always in flight, the reports keep their 0.2 s interval and the
/// watchdog its pings (the writes are off the loop), and the stop still saves: after the write
/// in flight, within `STOP_WAIT`, well inside the unit's `TimeoutStopSec=10s`; meanwhile
/// systemd hears `STOPPING=1` and the clients are let go at once.
#[tokio::test(flavor = "current_thread")]
async fn a_slow_state_disk_delays_neither_the_reports_nor_the_stop() {
    let dir = tempfile::tempdir().unwrap();
    let state_file = dir.path().join("state");
    let text = format!(
        "[source]\nkind = \"simulator\"\nlatitude_deg = 45.0\nrate_hz = 100.0\nspeed = 10.0\n\
         [averaging]\nwindow_s = 600.0\nmin_duration_s = 5.0\n\
         [publish]\ninterval_s = 0.2\n[state]\nfile = \"{}\"\n",
        state_file.display()
    );
    let config = Config::parse(&text, &dir.path().join("gyrolatd.toml")).unwrap();
    let socket = dir.path().join("gyrolat.sock");
    let (listener, _socket_file) = crate::publish::bind(&socket, 0o600).unwrap();
    let (notifier, heard) = Notifier::heard(Duration::from_millis(400));
    let shutdown = CancellationToken::new();
    let daemon = tokio::spawn(serve(
        config,
        listener,
        shutdown.clone(),
        Hooks::default(),
        notifier,
        slow_disk,
    ));

    let stream = UnixStream::connect(&socket).await.unwrap();
    let mut lines = BufReader::new(stream).lines();
    let mut reports = Vec::new();
    let started = Instant::now();
    // 6 s: the window grows by 10 s of data a second at speed 10, so a write is due at every
    // look and one is always in flight.
    while started.elapsed() < Duration::from_secs(6) {
        let line = lines.next_line().await.unwrap().expect("the daemon closed");
        if line.contains("\"LATITUDE\"") {
            reports.push(Instant::now());
        }
    }
    let writes = WRITES.load(Ordering::SeqCst);
    assert!(writes >= 3, "{writes} writes in 6 s");
    let gap = largest_gap(&reports[1..]);
    assert!(
        gap <= Duration::from_millis(300),
        "a report {gap:?} after the one before"
    );

    let stop = Instant::now();
    let stop_unix_s = crate::publish::protocol::unix_s(std::time::SystemTime::now());
    shutdown.cancel();
    // The clients are let go at once, while the last write waits for the disk.
    while let Ok(Some(_)) = lines.next_line().await {}
    let let_go = stop.elapsed();
    assert!(
        let_go < Duration::from_millis(500),
        "the client was let go after {let_go:?}"
    );
    tokio::time::timeout(Duration::from_secs(10), daemon)
        .await
        .expect("the stop took more than TimeoutStopSec")
        .unwrap()
        .unwrap();
    let took = stop.elapsed();
    // The write in flight (up to 1.5 s), then the stop's own (1.5 s).
    assert!(
        took >= SLOW && took <= state::STOP_WAIT,
        "the stop took {took:?}"
    );
    assert!(
        WRITES.load(Ordering::SeqCst) > writes,
        "the stop wrote nothing"
    );
    let written = written_unix_s(&state_file);
    assert!(written >= stop_unix_s, "the file is from before the stop");

    let heard = heard.lock().unwrap();
    let pings: Vec<Instant> = (heard.iter())
        .filter(|(t, l)| l == "WATCHDOG=1" && *t < stop)
        .map(|(t, _)| *t)
        .collect();
    let gap = largest_gap(&pings);
    assert!(
        pings.len() >= 25 && gap <= Duration::from_millis(300),
        "{} pings, the largest gap {gap:?}",
        pings.len()
    );
    let stopping = heard
        .iter()
        .find(|(_, l)| l == "STOPPING=1")
        .map(|(t, _)| *t - stop);
    assert!(
        stopping.is_some_and(|t| t < Duration::from_millis(100)),
        "STOPPING=1 at {stopping:?}"
    );
}
