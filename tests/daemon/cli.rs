//! The `gyrolat` tool: solve, budget, watch.

use crate::common;
use crate::common::cli as tool;

use common::{Daemon, GYROLAT, run};
use serde_json::Value;
use std::process::Command;
use std::time::{Duration, Instant};
use tool::{gyrolat, json};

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

/// `watch` into a pipe whose reader has gone (`gyrolat watch | head -1` after its line) exits 0
/// at its first write, quietly: the daemon's socket it reads is another matter, and SIGPIPE
/// stays ignored for it.
#[test]
fn watch_into_a_closed_pipe_exits_0_at_once() {
    let daemon = Daemon::start(&common::sim_config(12.0, ""));
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let t = Instant::now();
    let out = Command::new(GYROLAT)
        .args(["watch", "--socket", daemon.socket.to_str().unwrap()])
        .args(["--json", "--timeout", "20"])
        .stdout(writer)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(err.is_empty(), "{err}");
    assert!(t.elapsed() < Duration::from_secs(10), "{:?}", t.elapsed());
}
