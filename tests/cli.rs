//! The `gyrolat` tool: solve, budget, watch, simulate → replay.

mod common;

use common::{Daemon, GYROLAT, run};
use serde_json::Value;
use std::process::Command;
use std::time::{Duration, Instant};

fn gyrolat(args: &[&str]) -> (i32, String, String) {
    run(Command::new(GYROLAT).args(args))
}

fn json(args: &[&str]) -> Value {
    let (code, out, err) = gyrolat(args);
    assert_eq!(code, 0, "{args:?}: {err}");
    serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("{args:?}: {e}: {out}"))
}

#[test]
fn solve_reproduces_the_papers_inputs_computed_not_printed() {
    let v = json(&[
        "solve",
        "--gyro",
        "9.426,11.663,1.055",
        "--accel",
        "0.0437,9.8117,0.0070",
        "--json",
    ]);
    assert!(
        (v["lat_deg"].as_f64().unwrap() - 51.138646).abs() < 1e-6,
        "{v}"
    );
    assert_eq!(v["lat_dms"], "51°08'19.1\"N");
    assert!((v["earth_rate_deg_h"].as_f64().unwrap() - 15.0329).abs() < 1e-4);
    assert!((v["gravity_m_s2"].as_f64().unwrap() - 9.81180).abs() < 1e-5);
    let v = json(&[
        "solve",
        "--gyro",
        "9.556,11.460,0.057",
        "--accel",
        "0.0236,9.8092,0.0626",
        "--form",
        "paper",
        "--json",
    ]);
    assert!(
        (v["lat_deg"].as_f64().unwrap() - 49.770061).abs() < 1e-6,
        "{v}"
    );
    // Units: the same vector in rad/s and g.
    let w = [9.426f64, 11.663, 1.055].map(|x| (x / 3600.0).to_radians());
    let f = [0.0437f64, 9.8117, 0.0070].map(|x| x / 9.80665);
    let g = format!("{},{},{}", w[0], w[1], w[2]);
    let a = format!("{},{},{}", f[0], f[1], f[2]);
    let v = json(&[
        "solve",
        "--gyro",
        &g,
        "--gyro-unit",
        "rad/s",
        "--accel",
        &a,
        "--accel-unit",
        "g",
        "--json",
    ]);
    assert!(
        (v["lat_deg"].as_f64().unwrap() - 51.138646).abs() < 1e-6,
        "{v}"
    );
    // Southern hemisphere, negative numbers.
    let v = json(&["solve", "--gyro", "10,0,8", "--accel", "0,0,-9.8", "--json"]);
    assert!(v["lat_deg"].as_f64().unwrap() < 0.0 && v["lat_dms"].as_str().unwrap().ends_with('S'));
}

#[test]
fn solve_reports_the_papers_form_out_of_its_domain_as_an_error() {
    let (code, out, err) = gyrolat(&[
        "solve", "--gyro", "0,0,17", "--accel", "0,0,9.9", "--form", "paper",
    ]);
    assert_eq!(code, 1, "{out}");
    assert!(err.contains("outside [-1, 1]"), "{err}");
    assert!(!out.contains("NaN"));
}

#[test]
fn budget_check_values_and_the_papers_table() {
    let v = json(&[
        "budget",
        "--latitude",
        "60",
        "--error-deg",
        "1",
        "--form",
        "paper",
        "--json",
    ]);
    assert_eq!(
        format!("{:.2}", v["gyro_drift_deg_h"].as_f64().unwrap()),
        "0.13"
    );
    let v = json(&[
        "budget",
        "--latitude",
        "60",
        "--error-deg",
        "0.1",
        "--form",
        "paper",
        "--json",
    ]);
    assert_eq!(
        format!("{:.4}", v["accel_error_m_s2"].as_f64().unwrap()),
        "0.0086"
    );
    // Metres and arc minutes are the same error as degrees.
    let m = json(&["budget", "--latitude", "60", "--error-m", "1000", "--json"]);
    let d = json(&[
        "budget",
        "--latitude",
        "60",
        "--error-deg",
        &(1000.0f64 / 6_371_000.0).to_degrees().to_string(),
        "--json",
    ]);
    assert!(
        (m["gyro_drift_deg_h"].as_f64().unwrap() / d["gyro_drift_deg_h"].as_f64().unwrap() - 1.0)
            .abs()
            < 1e-12
    );
    let table = json(&["budget", "--paper-table", "--json"]);
    let rows = table.as_array().unwrap();
    let printed = [
        (50.0, 0.000449868, 0.026992053, 5.88577e-05, 3.92384e-06),
        (100.0, 0.000899735, 0.053984106, 0.000117715, 7.84769e-06),
        (200.0, 0.00179947, 0.107968213, 0.000235431, 1.56954e-05),
        (300.0, 0.002699205, 0.161952319, 0.000353146, 2.35431e-05),
        (500.0, 0.004498676, 0.269920532, 0.000588577, 3.92384e-05),
        (1000.0, 0.008997351, 0.539841063, 0.001177153, 7.84769e-05),
        (2000.0, 0.017994702, 1.079682126, 0.002354307, 0.000156954),
    ];
    assert_eq!(rows.len(), printed.len());
    for (r, p) in rows.iter().zip(printed) {
        assert_eq!(r["error_m"].as_f64().unwrap(), p.0);
        for (field, want) in [
            ("error_deg", p.1),
            ("error_arcmin", p.2),
            ("gyro_drift_deg_h", p.3),
            ("accel_error_g", p.4),
        ] {
            let got = r[field].as_f64().unwrap();
            assert!((got / want - 1.0).abs() < 0.005, "{field}: {got} vs {want}");
        }
        assert!(r["accel_error_m_s2"].as_f64().unwrap() > 0.0);
    }
    let (code, out, _) = gyrolat(&["budget", "--paper-table"]);
    assert_eq!(code, 0);
    assert!(out.contains("2000") && out.contains("1.079"), "{out}");
}

#[test]
fn watch_until_converged_and_timeout_and_reconnect() {
    let cfg = &common::sim_config(12.0, "");
    let mut daemon = Daemon::start(cfg);
    let socket = daemon.socket.to_str().unwrap().to_owned();
    let (code, out, err) = gyrolat(&[
        "watch",
        "--socket",
        &socket,
        "--until-converged",
        "--timeout",
        "60",
    ]);
    assert_eq!(code, 0, "{err}");
    let last = out.lines().last().unwrap();
    assert!(last.contains("converged"), "{out}");
    // The latitude and σ it converged with: the site within 3σ.
    let number = |after: &str| -> f64 {
        let rest = &last[last.find(after).unwrap() + after.len()..];
        rest.trim_start()
            .split('°')
            .next()
            .unwrap()
            .trim()
            .parse()
            .unwrap()
    };
    let (lat, sigma) = (number("converged"), number("±"));
    assert!((lat - 12.0).abs() <= 3.0 * sigma, "{out}");
    // --json: raw lines, the VERSION first.
    let (code, out, _) = gyrolat(&["watch", "--socket", &socket, "--json", "--timeout", "1.5"]);
    assert_eq!(code, 0);
    let first: Value = serde_json::from_str(out.lines().next().unwrap()).unwrap();
    assert_eq!(first["class"], "VERSION");
    // A timeout before converged exits 3: restart with a target that cannot be met.
    daemon.stop();
    let unreachable = cfg.replace(
        "[averaging]",
        "[convergence]\ntarget_sigma_deg = 0.0001\n[averaging]",
    );
    let daemon = Daemon::start(&unreachable);
    let socket = daemon.socket.to_str().unwrap().to_owned();
    let t = Instant::now();
    let (code, _, _) = gyrolat(&[
        "watch",
        "--socket",
        &socket,
        "--until-converged",
        "--timeout",
        "2",
    ]);
    assert_eq!(code, 3);
    assert!(t.elapsed() < Duration::from_secs(5));
    // Reconnects: started before the daemon, it waits and then sees it converge.
    let dir = tempfile::tempdir().unwrap();
    let later = dir.path().join("gyrolat.sock");
    let watcher = std::process::Command::new(GYROLAT)
        .args([
            "watch",
            "--socket",
            later.to_str().unwrap(),
            "--until-converged",
            "--timeout",
            "60",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(1));
    let _d = Daemon::start_in(dir, cfg, &[]);
    let out = watcher.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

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
    use gyrolat::frame::{SerialCodec, SerialProtocol, kvh::KvhSettings};
    use gyrolat::sample::Record;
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

#[test]
fn with_the_default_sensor_a_still_base_converges_by_the_floor_and_says_so() {
    // Only `[source]` set: the default `[sensor]` is a KVH-class FOG with a 1 °/h turn-on bias
    // that one position cannot see (3.8°), and the simulated IMU has such a bias. Waiting
    // cannot help, so the daemon says `converged`, by the floor, and what a turn would buy.
    let cfg = "[source]\nkind = \"simulator\"\nlatitude_deg = 40.0\nroll_deg = 2.0\n\
               heading_deg = 75.0\nrate_hz = 100.0\nspeed = 20.0\nseed = 4\n\
               gyro_turn_on_bias_deg_h = 1.0\n";
    let daemon = Daemon::start(cfg);
    let socket = daemon.socket.to_str().unwrap().to_owned();
    let (code, out, err) = gyrolat(&[
        "watch",
        "--socket",
        &socket,
        "--json",
        "--until-converged",
        "--timeout",
        "30",
    ]);
    assert_eq!(code, 0, "{err}");
    let last: Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    assert_eq!(last["status"], "converged", "{last}");
    assert_eq!(last["converged_by"], "floor", "{last}");
    let (sigma, floor) = (
        last["sigma_deg"].as_f64().unwrap(),
        last["sigma_floor_deg"].as_f64().unwrap(),
    );
    assert!(floor > 3.0 && sigma <= 1.05 * floor, "{last}");
    assert!((last["lat_deg"].as_f64().unwrap() - 40.0).abs() <= 3.0 * sigma);
    assert_eq!(last["advice"], "turn about 180°", "{last}");
    assert!(
        last["advice_sigma_deg"].as_f64().unwrap() < 0.5 * sigma,
        "{last}"
    );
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

/// A user the socket refuses is told so at once (exit 1, with the group to join), not left
/// waiting for a daemon that is there: no group joined now would count before the next login.
#[test]
fn watch_refused_by_the_socket_says_so_at_once() {
    use std::os::unix::fs::PermissionsExt;
    use std::os::unix::process::CommandExt;
    let daemon = Daemon::start(&common::sim_config(12.0, ""));
    let mut cmd = Command::new(GYROLAT);
    cmd.args(["watch", "--socket", daemon.socket.to_str().unwrap()]);
    cmd.args(["--timeout", "20"]);
    // SAFETY: geteuid has no preconditions.
    if unsafe { nix::libc::geteuid() } == 0 {
        // Root passes every permission check: ask as nobody (std drops root's supplementary
        // groups too), whom the daemon's private folder (0700) keeps out.
        cmd.uid(65534).gid(65534);
    } else {
        std::fs::set_permissions(&daemon.socket, std::fs::Permissions::from_mode(0o000)).unwrap();
    }
    let t = Instant::now();
    let (code, out, err) = run(&mut cmd);
    assert_eq!(code, 1, "{out}{err}");
    assert!(t.elapsed() < Duration::from_secs(5), "it waited");
    assert!(
        err.contains("Permission denied") && err.contains("usermod -aG gyrolat"),
        "{err}"
    );
}

/// A simulated KVH 1750 capture (`gyrolat simulate` with `args`) in `dir`, and a replay config
/// that reads it.
fn allan_capture(dir: &std::path::Path, args: &[&str]) -> std::path::PathBuf {
    let capture = dir.join("capture.bin");
    let mut all = vec!["simulate", "--protocol", "kvh1750"];
    all.extend_from_slice(args);
    all.extend_from_slice(&["--out", capture.to_str().unwrap()]);
    let (code, _, err) = gyrolat(&all);
    assert_eq!(code, 0, "{err}");
    let config = dir.join("replay.toml");
    std::fs::write(
        &config,
        "[source]\nkind = \"replay\"\nprotocol = \"kvh1750\"\nfile = \"capture.bin\"\n",
    )
    .unwrap();
    config
}

/// `gyrolat allan` on a simulated navigation-grade capture: octave τ from the KVH's 1 kHz, the
/// white part read back as the grade's figures, and a `[sensor]` section gyrolatd accepts.
#[test]
fn allan_reads_the_simulated_noise_back_and_writes_a_sensor_section() {
    let dir = tempfile::tempdir().unwrap();
    let config = allan_capture(dir.path(), &["--duration", "200", "--seed", "5"]);
    let (code, out, err) = gyrolat(&["allan", "--config", config.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let r: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(r["samples"], 200_000);
    let taus: Vec<f64> = r["tau_s"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_f64().unwrap())
        .collect();
    assert!(
        (taus[0] - 0.001).abs() < 1e-12 && (taus[10] - 1.024).abs() < 1e-9,
        "{taus:?}"
    );
    // The navigation grade: 0.002 °/√h and 0.01 m/s/√h, white (the model's), read off the fit.
    for axis in 0..3 {
        let arw = r["gyro_fit"][axis]["arw_deg_rt_h"]["value"]
            .as_f64()
            .unwrap();
        let vrw = r["accel_fit"][axis]["vrw_m_s_rt_h"]["value"]
            .as_f64()
            .unwrap();
        assert!((arw / 0.002 - 1.0).abs() < 0.05, "gyro {axis}: ARW {arw}");
        assert!((vrw / 0.01 - 1.0).abs() < 0.05, "accel {axis}: VRW {vrw}");
        // At 1.024 s, white noise: N/√τ, within its clusters' uncertainty.
        let adev = r["gyro_adev_deg_h"][10][axis].as_f64().unwrap();
        let rel = r["relative_error"][10].as_f64().unwrap();
        assert!(
            (adev / (0.002 * 60.0 / 1.024f64.sqrt()) - 1.0).abs() < 3.0 * rel,
            "{adev}"
        );
    }
    // --toml: a [sensor] section that gyrolatd takes, after a [source].
    let (code, toml, err) = gyrolat(&["allan", "--config", config.to_str().unwrap(), "--toml"]);
    assert_eq!(code, 0, "{err}");
    let checked = dir.path().join("checked.toml");
    let source = std::fs::read_to_string(&config).unwrap();
    std::fs::write(&checked, format!("{source}\n{toml}")).unwrap();
    let (code, out, err) = run(Command::new(common::GYROLATD).args([
        "--check-config",
        "--config",
        checked.to_str().unwrap(),
    ]));
    assert_eq!(code, 0, "{toml}\n{out}{err}");
    assert!(toml.contains("gyro_arw_deg_rt_h = 0.00"), "{toml}");
    // --plot: a PNG of 1400 × 560 beside the table; a place it cannot write fails with its name.
    let png = dir.path().join("allan.png");
    let (code, out, err) = gyrolat(&[
        "allan",
        "--config",
        config.to_str().unwrap(),
        "--plot",
        png.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("gyro ARW °/√h"), "{out}");
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let size = |at: usize| u32::from_be_bytes(bytes[at..at + 4].try_into().unwrap());
    assert_eq!((size(16), size(20)), (1400, 560));
    let nowhere = dir.path().join("no/such/dir/allan.png");
    let (code, _, err) = gyrolat(&[
        "allan",
        "--config",
        config.to_str().unwrap(),
        "--plot",
        nowhere.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("no/such/dir/allan.png"), "{err}");
}

/// The capture: 2 h at 1 kHz of the tactical model (seed 7000, the evaluation's first;
/// section (i) of docs/accuracy/results.md has ten per grade). The random walks within 10 %,
/// the Gauss–Markov bias instability read off its bump within 30 % where shown (2 h holds 24
/// of its correlation times: the realisation alone spreads ±20 %), its correlation time within
/// an octave, and the [sensor] section carries them.
#[test]
fn allan_reads_a_two_hour_tactical_capture_bias_instability_included() {
    let dir = tempfile::tempdir().unwrap();
    let config = allan_capture(
        dir.path(),
        &[
            "--grade",
            "tactical",
            "--duration",
            "7200",
            "--seed",
            "7000",
        ],
    );
    let (code, out, err) = gyrolat(&["allan", "--config", config.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let r: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(r["samples"], 7_200_000);
    let value = |fit: &Value, key: &str| fit[key]["value"].as_f64();
    let (mut gyro_shown, mut accel_shown) = (0, 0);
    for axis in 0..3 {
        let (g, a) = (&r["gyro_fit"][axis], &r["accel_fit"][axis]);
        assert!(
            (value(g, "arw_deg_rt_h").unwrap() / 0.012 - 1.0).abs() < 0.1,
            "{g}"
        );
        assert!(
            (value(a, "vrw_m_s_rt_h").unwrap() / 0.03 - 1.0).abs() < 0.1,
            "{a}"
        );
        if let Some(b) = value(g, "bias_instability_deg_h") {
            assert!((b / 0.05 - 1.0).abs() < 0.3, "gyro {axis}: {g}");
            gyro_shown += 1;
        }
        if let Some(b) = value(a, "bias_instability_m_s2") {
            assert!((b / 0.0005 - 1.0).abs() < 0.3, "accel {axis}: {a}");
            let t = a["bias_correlation_s"].as_f64().expect("a Markov bump");
            assert!((t / 300.0).log2().abs() <= 1.0, "accel {axis}: {t} s");
            accel_shown += 1;
        }
        // No rate random walk in the model, and none read into it.
        assert!(g["rrw_deg_h_rt_h"].is_null() && a["arw_m_s2_rt_h"].is_null());
    }
    assert!(
        gyro_shown >= 1 && accel_shown >= 2,
        "{gyro_shown} {accel_shown}"
    );
    let (code, toml, err) = gyrolat(&["allan", "--config", config.to_str().unwrap(), "--toml"]);
    assert_eq!(code, 0, "{err}");
    let sensor: toml::Table = toml.parse().unwrap();
    let key = |k: &str| sensor["sensor"][k].as_float().unwrap();
    assert!(
        (key("gyro_bias_instability_deg_h") / 0.05 - 1.0).abs() < 0.3,
        "{toml}"
    );
    assert!(
        (key("accel_bias_instability_m_s2") / 0.0005 - 1.0).abs() < 0.3,
        "{toml}"
    );
}
