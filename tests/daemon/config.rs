//! Config validation through the real binary: every bad fixture under `tests/configs/bad/`
//! names its key (and line) and exits 78; every example under `config/` is valid, and so is
//! the effective config `--check-config` prints, which prints itself again.

use crate::common;

use common::{GYROLATD, run};
use std::path::Path;
use std::process::Command;

fn fixtures(dir: &str) -> Vec<std::path::PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join(dir))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

#[test]
fn bad_configs_name_their_key_and_exit_78() {
    let files = fixtures("tests/configs/bad");
    assert!(files.len() >= 15, "only {} fixtures", files.len());
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        let header = |name: &str| {
            text.lines()
                .find_map(|l| l.strip_prefix(&format!("# {name}: ")))
                .map(str::trim)
                .unwrap_or_else(|| panic!("{}: no '# {name}:' line", f.display()))
                .to_owned()
        };
        let (key, message) = (header("key"), header("message"));
        // The offending line is marked `# <-`; the error must point at it.
        let line = text.lines().position(|l| l.contains("# <-")).map(|i| i + 1);
        let (code, _, err) = run(Command::new(GYROLATD)
            .arg("--check-config")
            .arg("--config")
            .arg(f));
        let name = f.file_name().unwrap().to_string_lossy();
        assert_eq!(code, 78, "{name}: exit {code}: {err}");
        assert!(
            err.contains(&*f.to_string_lossy()),
            "{name}: the file is not named: {err}"
        );
        assert!(
            err.contains(&format!(": {key}: ")) || key.is_empty(),
            "{name}: key {key:?} not named: {err}"
        );
        assert!(err.contains(&message), "{name}: {message:?} not in: {err}");
        if let Some(line) = line {
            assert!(
                err.contains(&format!(":{line}:")),
                "{name}: line {line} not given: {err}"
            );
        }
        assert_eq!(
            err.trim().lines().count(),
            1,
            "{name}: one line expected: {err}"
        );
    }
}

/// `gyrolatd --check-config` on `f`: its effective config, which must be valid.
fn check(f: &Path) -> String {
    let (code, out, err) = run(Command::new(GYROLATD)
        .arg("--check-config")
        .arg("--config")
        .arg(f));
    assert_eq!(code, 0, "{}: {err}", f.display());
    out
}

/// The effective config of `f` is valid on its own, from another folder (paths in it are
/// absolute), and prints itself again unchanged.
fn assert_effective_revalidates(f: &Path) {
    let out = check(f);
    let dir = tempfile::tempdir().unwrap();
    let again = dir.path().join("effective.toml");
    std::fs::write(&again, &out).unwrap();
    assert_eq!(
        check(&again),
        out,
        "the effective config of {} prints otherwise",
        f.display()
    );
}

#[test]
fn the_example_configs_are_valid_and_print_a_config_that_is_itself() {
    let files = fixtures("config");
    assert!(files.len() >= 3);
    for f in files {
        assert_effective_revalidates(&f);
    }
}

#[test]
fn the_effective_config_of_each_kind_is_itself_and_holds_only_its_kind() {
    let dir = tempfile::tempdir().unwrap();
    let dbc = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/imu.dbc");
    std::fs::write(dir.path().join("capture.bin"), b"").unwrap();
    std::fs::copy(&dbc, dir.path().join("imu.dbc")).unwrap();
    // Relative paths, resolved against the config's folder; every key the kind reads, and
    // protocol sections of other protocols (allowed, not printed).
    let sections = "[source.stim300]\nrate_hz = 500.0\n[source.text]\ngyro_unit = \"rad/s\"\n";
    let signals = "[source.can_signals]\ncounter = \"IMU_RATE.COUNTER\"\n";
    for (kind, source, keys) in [
        (
            "serial",
            format!("device = \"/dev/ttyUSB0\"\nbaud = 115200\nprotocol = \"text\"\n{sections}"),
            &["baud", "device", "kind", "protocol", "text"][..],
        ),
        (
            "can",
            format!(
                "interface = \"vcan0\"\ndbc = \"imu.dbc\"\nrate_hz = 200.0\n{signals}{sections}"
            ),
            &["can_signals", "dbc", "interface", "kind", "rate_hz"],
        ),
        (
            "replay",
            format!(
                "file = \"capture.bin\"\nspeed = 0.0\nprotocol = \"candump\"\ndbc = \"imu.dbc\"\n{signals}"
            ),
            &["can_signals", "dbc", "file", "kind", "protocol", "speed"],
        ),
        (
            "simulator",
            format!(
                "latitude_deg = -12.5\nroll_deg = 1.5\npitch_deg = -0.25\nheading_deg = 270.0\n\
                 grade = \"tactical\"\nrate_hz = 400.0\nspeed = 0.0\nseed = 9\nprotocol = \"stim300\"\n{sections}"
            ),
            &[
                "accel_turn_on_bias_m_s2",
                "grade",
                "gyro_turn_on_bias_deg_h",
                "heading_deg",
                "kind",
                "latitude_deg",
                "pitch_deg",
                "protocol",
                "rate_hz",
                "roll_deg",
                "seed",
                "speed",
                "stim300",
            ],
        ),
    ] {
        let f = dir.path().join(format!("{kind}.toml"));
        std::fs::write(&f, format!("[source]\nkind = \"{kind}\"\n{source}")).unwrap();
        assert_effective_revalidates(&f);
        let printed: toml::Table = toml::from_str(&check(&f)).unwrap();
        let mut written: Vec<&str> = printed["source"]
            .as_table()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        written.sort();
        assert_eq!(written, keys, "{kind}");
    }
}

#[test]
fn a_missing_config_file_is_a_config_error() {
    let (code, _, err) =
        run(Command::new(GYROLATD).args(["--config", "/nonexistent/gyrolatd.toml"]));
    assert_eq!(code, 78);
    assert!(err.contains("/nonexistent/gyrolatd.toml"), "{err}");
}

#[test]
fn defaults_fill_every_key() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("min.toml");
    std::fs::write(&f, "[source]\nkind = \"simulator\"\n").unwrap();
    let (code, out, err) = run(Command::new(GYROLATD)
        .arg("--check-config")
        .arg("--config")
        .arg(&f));
    assert_eq!(code, 0, "{err}");
    let v: toml::Table = toml::from_str(&out).unwrap();
    assert_eq!(v["averaging"]["window_s"].as_float(), Some(300.0));
    assert_eq!(
        v["publish"]["socket"].as_str(),
        Some("/run/gyrolat/gyrolat.sock")
    );
    assert_eq!(v["publish"]["socket_mode"].as_str(), Some("0660"));
    assert_eq!(
        v["source"]["kvh1750"]["rotation"].as_str(),
        Some("delta_rad")
    );
    assert_eq!(v["convergence"]["target_sigma_deg"].as_float(), Some(0.1));
}
