//! The `gyrolat` tool: simulate, replay, and what they write down a pipe.

use crate::common;
use crate::common::cli as tool;

use common::{Daemon, GYROLAT};
use serde_json::Value;
use std::process::Command;
use std::time::{Duration, Instant};
use tool::{gyrolat, json};

#[test]
fn simulate_then_replay_every_serial_protocol() {
    let dir = tempfile::tempdir().unwrap();
    for (protocol, extra) in [
        ("kvh1750", vec!["--kvh-format", "b"]),
        ("stim300", vec!["--stim-id", "0xA7", "--crlf"]),
        ("text", vec!["--checksum"]),
    ] {
        let capture = dir.path().join(format!("{protocol}.cap"));
        let mut args = vec![
            "simulate",
            "--latitude",
            "-41.3",
            "--roll",
            "3",
            "--pitch",
            "-4",
            "--heading",
            "200",
            "--grade",
            "navigation",
            "--rate",
            "100",
            "--seed",
            "5",
            "--protocol",
            protocol,
            "--duration",
            "60",
            "--out",
            capture.to_str().unwrap(),
        ];
        args.extend(extra);
        let (code, _, err) = gyrolat(&args);
        assert_eq!(code, 0, "{protocol}: {err}");
        let cfg = dir.path().join(format!("{protocol}.toml"));
        std::fs::write(
            &cfg,
            format!(
                "[source]\nkind = \"replay\"\nprotocol = \"{protocol}\"\nfile = \"{protocol}.cap\"\n\
                 [source.kvh1750]\nrate_hz = 100.0\n[source.stim300]\nrate_hz = 100.0\n\
                 [sensor]\ngyro_arw_deg_rt_h = 0.002\ngyro_bias_instability_deg_h = 0.003\ngyro_turn_on_bias_deg_h = 0.0\naccel_turn_on_bias_m_s2 = 0.0\n"
            ),
        )
        .unwrap();
        let v = json(&["replay", "--config", cfg.to_str().unwrap(), "--json"]);
        assert_eq!(v["frames"]["good"], 6000, "{protocol}: {v}");
        assert_eq!(v["frames"]["bad"], 0, "{protocol}: {v}");
        assert_eq!(v["frames"]["dropped"], 0, "{protocol}: {v}");
        let lat = v["lat_deg"].as_f64().unwrap();
        let sigma = v["sigma_deg"].as_f64().unwrap();
        assert!(
            (lat + 41.3).abs() < 3.0 * sigma,
            "{protocol}: {lat} ± {sigma}"
        );
        assert_eq!(v["status"], "converged", "{protocol}: {v}");
    }
}

/// A KVH-class FOG with a power-up's turn-on biases, still at 0° and then at 180°, as KVH 1750
/// bytes through `gyrolat replay` with the default `[sensor]` (1 °/h turn-on bias): the turn
/// cancels the bias that one position cannot see.
#[test]
fn replay_of_two_positions_cancels_the_turn_on_bias() {
    let dir = tempfile::tempdir().unwrap();
    let report = |positions: &str, seconds: &str| {
        let capture = dir.path().join(format!("p{positions}.cap"));
        let args = [
            "simulate",
            "--latitude",
            "50",
            "--roll",
            "4",
            "--pitch",
            "-3",
            "--heading",
            "75",
            "--grade",
            "tactical",
            "--turn-on-bias-deg-h",
            "1",
            "--turn-on-bias-mg",
            "1",
            "--rate",
            "50",
            "--seed",
            "11",
            "--protocol",
            "kvh1750",
            "--positions",
            positions,
            "--dwell",
            "300",
            "--turn-s",
            "10",
            "--duration",
            seconds,
            "--out",
            capture.to_str().unwrap(),
        ];
        let (code, _, err) = gyrolat(&args);
        assert_eq!(code, 0, "{err}");
        let cfg = dir.path().join(format!("p{positions}.toml"));
        std::fs::write(
            &cfg,
            format!(
                "[source]\nkind = \"replay\"\nprotocol = \"kvh1750\"\nfile = \"p{positions}.cap\"\n\
                 [source.kvh1750]\nrate_hz = 50.0\n[averaging]\nwindow_s = 0.0\n"
            ),
        )
        .unwrap();
        json(&["replay", "--config", cfg.to_str().unwrap(), "--json"])
    };
    let one = report("0", "300");
    let two = report("0,180", "610");
    let sigma = |v: &Value| v["sigma_deg"].as_f64().unwrap();
    let error = |v: &Value| v["lat_deg"].as_f64().unwrap() - 50.0;
    assert_eq!(one["positions"], 1, "{one}");
    assert!(sigma(&one) > 3.5, "one position hides 1 °/h: {one}");
    assert_eq!(one["advice"], "turn about 180°", "{one}");
    assert_eq!(two["positions"], 2, "{two}");
    assert!(sigma(&two) < 0.3, "{two}");
    assert!(error(&two).abs() < 3.0 * sigma(&two), "{two}");
    assert!(
        (two["heading_spread_deg"].as_f64().unwrap() - 180.0).abs() < 1.0,
        "{two}"
    );
    let observed = two["gyro_bias_deg_h"].as_array().unwrap();
    assert_eq!(
        observed.iter().filter(|b| b.is_number()).count(),
        2,
        "{two}"
    );
    assert_eq!(two["advice"], Value::Null, "{two}");
}

#[test]
fn simulate_is_reproducible_and_writes_candump() {
    let dir = tempfile::tempdir().unwrap();
    let dbc = concat!(env!("CARGO_MANIFEST_DIR"), "/config/imu.dbc");
    let out = |name: &str, seed: &str| {
        let p = dir.path().join(name);
        let (code, _, err) = gyrolat(&[
            "simulate",
            "--protocol",
            "candump",
            "--dbc",
            dbc,
            "--duration",
            "5",
            "--seed",
            seed,
            "--out",
            p.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{err}");
        std::fs::read_to_string(p).unwrap()
    };
    let (a, b, c) = (out("a.log", "1"), out("b.log", "1"), out("c.log", "2"));
    assert_eq!(a, b);
    assert_ne!(a, c);
    let first = a.lines().next().unwrap();
    assert!(
        first.starts_with('(') && first.contains(" can0 ") && first.contains("##"),
        "{first}"
    );
    assert_eq!(
        a.lines().count(),
        2 * 5 * 200,
        "two FD frames a sample at the DBC's 200 Hz"
    );
    // A --rate that contradicts the DBC's cycle time is refused, naming both; the DBC's own
    // rate is accepted.
    let p = dir.path().join("d.log");
    let args = |rate| {
        [
            "simulate",
            "--protocol",
            "candump",
            "--dbc",
            dbc,
            "--duration",
            "1",
            "--rate",
            rate,
            "--out",
            p.to_str().unwrap(),
        ]
    };
    let (code, _, err) = gyrolat(&args("100"));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("100 Hz") && err.contains("5 ms"), "{err}");
    assert!(!p.exists(), "nothing written");
    let (code, _, err) = gyrolat(&args("200"));
    assert_eq!(code, 0, "{err}");
}

#[test]
fn simulate_writes_to_a_pty_and_to_stdout() {
    use bytes::BytesMut;
    use gyrolat::Record;
    use gyrolat::frame::{SerialCodec, SerialProtocol, kvh::KvhSettings};
    use std::io::Read;
    let decode = |bytes: &[u8]| {
        let settings = KvhSettings {
            rate_hz: 100.0,
            ..KvhSettings::default()
        };
        let mut codec = SerialCodec::new(&SerialProtocol::Kvh1750(settings));
        let mut buf = BytesMut::from(bytes);
        let mut n = 0;
        while let Some(r) = codec.decode_eof(&mut buf) {
            assert!(matches!(r, Record::Sample(_)));
            n += 1;
        }
        (n, codec.counts())
    };
    // To a pty, at real pace: the tool opens the tty (raw, at the baud) and writes to it.
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("tty");
    let mut pty = common::Pty::open(&link);
    let t = Instant::now();
    let child = Command::new(GYROLAT)
        .args([
            "simulate",
            "--protocol",
            "kvh1750",
            "--rate",
            "100",
            "--duration",
            "2",
            "--speed",
            "2",
            "--out",
        ])
        .arg(&link)
        .spawn()
        .unwrap();
    let mut bytes = Vec::new();
    let mut chunk = [0u8; 4096];
    while bytes.len() < 200 * 36 {
        let n = pty.master.read(&mut chunk).unwrap();
        bytes.extend_from_slice(&chunk[..n]);
    }
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    assert!(
        t.elapsed() >= Duration::from_millis(900),
        "not paced: {:?}",
        t.elapsed()
    );
    let (n, counts) = decode(&bytes);
    assert_eq!((n, counts.bad(), counts.dropped), (200, 0, 0));
    // To stdout, as fast as possible.
    let out = Command::new(GYROLAT)
        .args([
            "simulate",
            "--protocol",
            "kvh1750",
            "--rate",
            "100",
            "--duration",
            "3",
            "--out",
            "-",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    let (n, counts) = decode(&out.stdout);
    assert_eq!((n, counts.bad()), (300, 0));
}

/// Absurd timestamps in a capture (1e300, negative, not a number in a text capture; 1.8e19 s in
/// a candump log) are frames counted bad: the replay ends, exit 0, with every good frame used;
/// and the daemon's replay source, paced at the recorded speed, neither panics nor waits on them.
#[test]
fn absurd_capture_timestamps_are_bad_frames_not_a_panic_or_a_stall() {
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    // The lines `gyrolat simulate` writes with these arguments.
    let simulated = |args: &[&str], name: &str| -> Vec<String> {
        let out = path(name);
        let (code, _, err) = gyrolat(&[&["simulate"], args, &["--out", &out]].concat());
        assert_eq!(code, 0, "{err}");
        let text = std::fs::read_to_string(out).unwrap();
        text.lines().map(str::to_string).collect()
    };
    // `gyrolat replay --json` of `file` with the config `config` (written first).
    let replayed = |config: String, file: &str| -> Value {
        std::fs::write(path("replay.toml"), config).unwrap();
        json(&[
            "replay",
            "--config",
            &path("replay.toml"),
            "--file",
            &path(file),
            "--json",
        ])
    };
    let mut lines = simulated(
        &["--protocol", "text", "--rate", "100", "--duration", "3"],
        "good.txt",
    );
    let n = lines.len();
    let tail = |t: &str| format!("{t} 0.0 0.0 0.0 0.0 0.0 9.8");
    lines.insert(150, tail("1e300"));
    lines.insert(100, tail("-5"));
    lines.insert(50, tail("nan"));
    std::fs::write(path("bad.txt"), lines.join("\n") + "\n").unwrap();
    // The daemon's helper puts its socket in its own folder (`{dir}`).
    let replay_config = |file: &str, speed: &str, extra: &str| {
        format!(
            "[source]\nkind = \"replay\"\nfile = \"{file}\"\nspeed = {speed}\n{extra}\n\
             [publish]\nsocket = \"{{dir}}/gyrolat.sock\"\n"
        )
    };
    let v = replayed(
        replay_config(&path("bad.txt"), "0.0", "protocol = \"text\""),
        "bad.txt",
    );
    assert_eq!(v["frames"]["good"], n, "{v}");
    assert_eq!(v["frames"]["bad"], 3, "{v}");

    // The same capture in the daemon, paced at the recorded speed: over in about 3 s.
    let mut d = Daemon::start(&replay_config(
        &path("bad.txt"),
        "1.0",
        "protocol = \"text\"",
    ));
    let mut c = d.client();
    let last = c.poll_until(Duration::from_secs(20), |v| v["frames"]["good"] == n);
    assert_eq!(last["frames"]["bad"], 3, "{last}");
    assert!(!d.log_text().contains("panicked"));
    d.stop();

    // A candump log with a timestamp of 1.8e19 s.
    let dbc = concat!(env!("CARGO_MANIFEST_DIR"), "/config/imu.dbc");
    let mut lines = simulated(
        &["--protocol", "candump", "--dbc", dbc, "--duration", "2"],
        "good.log",
    );
    let frames = lines.len();
    let late = lines[10].replacen(
        &lines[10][1..lines[10].find(')').unwrap()],
        "18000000000000000000.000000",
        1,
    );
    lines.insert(11, late);
    std::fs::write(path("bad.log"), lines.join("\n") + "\n").unwrap();
    let can =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/can.toml")).unwrap();
    let signals =
        &can[can.find("[source.can_signals]").unwrap()..can.find("[calibration]").unwrap()];
    let v = replayed(
        replay_config(
            &path("bad.log"),
            "0.0",
            &format!("protocol = \"candump\"\ndbc = \"{dbc}\"\n{signals}"),
        ),
        "bad.log",
    );
    assert_eq!(v["frames"]["good"], frames, "{v}");
    assert_eq!(v["frames"]["bad"], 1, "{v}");
    assert_eq!(v["samples"], frames / 2, "two frames a sample: {v}");
}

/// A replay that has ended leaves the daemon serving its last estimate idle, not polling the
/// finished source (it spun a core at 99 %).
#[test]
fn a_finished_replay_idles() {
    let dir = tempfile::tempdir().unwrap();
    let capture = dir.path().join("short.txt");
    let (code, _, err) = gyrolat(&[
        "simulate",
        "--protocol",
        "text",
        "--rate",
        "100",
        "--duration",
        "3",
        "--out",
        capture.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let mut d = Daemon::start(&format!(
        "[source]\nkind = \"replay\"\nprotocol = \"text\"\nfile = \"{}\"\nspeed = 0.0\n\
         [publish]\nsocket = \"{{dir}}/gyrolat.sock\"\n",
        capture.display()
    ));
    let mut c = d.client();
    c.poll_until(Duration::from_secs(20), |v| v["frames"]["good"] == 300);
    let (before, t) = (d.cpu_time(), Instant::now());
    std::thread::sleep(Duration::from_secs(3));
    let used = d.cpu_time() - before;
    assert!(
        used.as_secs_f64() < 0.02 * t.elapsed().as_secs_f64(),
        "{used:?} of CPU in {:?} after the replay ended",
        t.elapsed()
    );
    // And it still answers.
    c.send("{\"cmd\":\"poll\"}");
    assert!(c.next().is_some());
    d.stop();
}

/// Output down a pipe whose reader has gone, as `gyrolat replay --json … | head -c 300` can
/// leave it: the tool exits 0 and says nothing (it panicked in `println!` with "failed printing
/// to stdout: Broken pipe", exit 101). SIGPIPE stays ignored, so the closed pipe reaches the
/// tool as EPIPE from its write. `replay` writes into a pipe closed before it starts, so that
/// its one write fails; `simulate` streams into one its reader closes after 300 bytes.
#[test]
fn output_into_a_pipe_closed_early_exits_0_quietly() {
    use std::io::Read;
    use std::process::Stdio;
    let dir = tempfile::tempdir().unwrap();
    let capture = dir.path().join("short.txt");
    let (code, _, err) = gyrolat(&[
        "simulate",
        "--protocol",
        "text",
        "--rate",
        "100",
        "--duration",
        "3",
        "--out",
        capture.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let config = dir.path().join("replay.toml");
    std::fs::write(
        &config,
        "[source]\nkind = \"replay\"\nprotocol = \"text\"\nfile = \"short.txt\"\n",
    )
    .unwrap();
    let quiet = |what: &str, out: std::process::Output| {
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{what}: {err}");
        assert!(err.is_empty(), "{what}: {err}");
    };

    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = Command::new(GYROLAT)
        .args(["replay", "--config", config.to_str().unwrap(), "--json"])
        .stdout(writer)
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    quiet("replay", out);

    // An hour at 1 kHz is far more than the pipe holds: the stream is cut short.
    let (mut reader, writer) = std::io::pipe().unwrap();
    let child = Command::new(GYROLAT)
        .args(["simulate", "--protocol", "text", "--duration", "3600"])
        .args(["--out", "-"])
        .stdout(writer)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut head = [0u8; 300];
    reader.read_exact(&mut head).unwrap();
    drop(reader);
    let t = Instant::now();
    quiet("simulate", child.wait_with_output().unwrap());
    assert!(t.elapsed() < Duration::from_secs(30), "{:?}", t.elapsed());
}
