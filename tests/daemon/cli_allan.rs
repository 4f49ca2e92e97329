//! The `gyrolat` tool: allan.

use crate::common;
use crate::common::cli as tool;

use common::run;
use serde_json::Value;
use std::process::Command;
use tool::gyrolat;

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
