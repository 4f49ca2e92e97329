//! The daemon wired in one process, as `gyrolatd` wires it: a socket bound by the library,
//! `daemon::run` serving it, a client on it, and shutdown by the token. On tokio's paused
//! clock: the simulator's minutes pass as fast as the machine computes them.
//!
//! A test binary of its own, outside the three tiers (`tests/library`, `tests/daemon`,
//! `tests/peers`): `daemon::run` installs the daemon's SIGHUP handler in the process that runs it.

mod common;

use gyrolat::config::Config;
use gyrolat::daemon::{self, Hooks};
use gyrolat::publish;
use serde_json::Value;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::UnixStream;
use tokio_util::sync::CancellationToken;

async fn next(lines: &mut tokio::io::Lines<BufReader<tokio::net::unix::OwnedReadHalf>>) -> Value {
    let line = lines.next_line().await.unwrap().expect("the daemon closed");
    serde_json::from_str(&line).unwrap()
}

#[tokio::test(flavor = "current_thread", start_paused = true)]
async fn the_daemon_runs_in_process_on_a_paused_clock() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("gyrolatd.toml");
    let text = common::sim_config(-33.9, "").replace("speed = 10.0", "speed = 1.0");
    let config = Config::parse(&text, &path).unwrap();
    let socket = dir.path().join("gyrolat.sock");
    let (listener, socket_file) = publish::bind(&socket, 0o600).unwrap();
    let shutdown = CancellationToken::new();
    let daemon = tokio::spawn(daemon::run(
        config,
        listener,
        shutdown.clone(),
        Hooks::default(),
    ));

    let (rd, mut wr) = UnixStream::connect(&socket).await.unwrap().into_split();
    let mut lines = BufReader::new(rd).lines();
    assert_eq!(next(&mut lines).await["class"], "VERSION");
    // Simulated time: converged after min_duration_s (5 s) of still data, reported at once.
    let converged = loop {
        let v = next(&mut lines).await;
        if v["status"] == "converged" {
            break v;
        }
    };
    let lat = converged["lat_deg"].as_f64().unwrap();
    let sigma = converged["sigma_deg"].as_f64().unwrap();
    assert!((lat + 33.9).abs() < 4.0 * sigma, "{converged}");
    assert!(converged["frames"]["good"].as_u64().unwrap() >= 500);

    // A reset is acknowledged, and averaging starts again.
    wr.write_all(b"{\"cmd\":\"reset\"}\n").await.unwrap();
    let mut seen = Vec::new();
    let ack = loop {
        let v = next(&mut lines).await;
        if v["class"] == "ACK" {
            break v;
        }
        seen.push(v);
    };
    assert_eq!(ack["cmd"], "reset");
    let after = loop {
        let v = next(&mut lines).await;
        if v["class"] == "LATITUDE" {
            break v;
        }
    };
    assert_ne!(after["status"], "converged", "{after}");

    // Shutdown by the token: run returns, the client's stream ends.
    shutdown.cancel();
    tokio::time::timeout(Duration::from_secs(10), daemon)
        .await
        .expect("the daemon stops")
        .unwrap()
        .unwrap();
    while lines.next_line().await.unwrap_or(None).is_some() {}
    drop(socket_file);
    assert!(!socket.exists());
}
