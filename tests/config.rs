//! Config validation through the real binary: every bad fixture under `tests/configs/bad/`
//! names its key (and line) and exits 78; every example under `config/` is valid.

mod common;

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

#[test]
fn the_example_configs_are_valid() {
    let files = fixtures("config");
    assert!(files.len() >= 2);
    for f in files {
        let (code, out, err) = run(Command::new(GYROLATD)
            .arg("--check-config")
            .arg("--config")
            .arg(&f));
        assert_eq!(code, 0, "{}: {err}", f.display());
        // The effective config is printed and is itself a valid config.
        let dir = tempfile::tempdir().unwrap();
        let again = f.parent().unwrap().join(format!(
            ".effective-{}",
            f.file_name().unwrap().to_string_lossy()
        ));
        std::fs::write(&again, &out).unwrap();
        let (code2, _, err2) = run(Command::new(GYROLATD)
            .arg("--check-config")
            .arg("--config")
            .arg(&again));
        std::fs::remove_file(&again).unwrap();
        drop(dir);
        assert_eq!(
            code2,
            0,
            "effective config of {} does not validate: {err2}\n{out}",
            f.display()
        );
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
