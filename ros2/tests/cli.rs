//! gyrolat-ros2's command line: `--check-config` prints the effective config, a bad one is
//! refused with its key's name and exit 78 (EX_CONFIG), as gyrolatd does.

use std::process::Command;

const BRIDGE: &str = env!("CARGO_BIN_EXE_gyrolat-ros2");

fn run(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(BRIDGE)
        .args(args)
        .output()
        .expect("gyrolat-ros2");
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    (
        out.status.code().unwrap_or(-1),
        text(&out.stdout),
        text(&out.stderr),
    )
}

#[test]
fn check_config_prints_every_default_and_the_overrides() {
    let (code, out, err) = run(&[
        "--check-config",
        "--socket",
        "/tmp/x.sock",
        "--namespace",
        "r1",
    ]);
    assert_eq!(code, 0, "{err}");
    for line in [
        "socket = \"/tmp/x.sock\"",
        "namespace = \"r1\"",
        "frame_id = \"imu_link\"",
        "decimate = 1",
        "mode = \"pick\"",
        "raw_depth = 1000",
    ] {
        assert!(out.contains(line), "{line} not in:\n{out}");
    }
}

#[test]
fn a_bad_config_is_refused_with_its_key_and_exit_78() {
    let dir = tempfile::tempdir().unwrap();
    for (text, key) in [
        ("[ros2]\ndecimate = 0\n", "ros2.decimate"),
        ("[ros2]\nframe = \"x\"\n", "frame"),
        ("[ros2\n", "TOML"),
    ] {
        let path = dir.path().join("bad.toml");
        std::fs::write(&path, text).unwrap();
        let (code, _, err) = run(&["--check-config", "--config", path.to_str().unwrap()]);
        assert_eq!(code, 78, "{text:?}: {err}");
        assert!(
            err.contains(key) && err.contains("bad.toml"),
            "{text:?}: {err}"
        );
    }
    let (code, _, err) = run(&["--namespace", "a b", "--check-config"]);
    assert_eq!(code, 78, "{err}");
    assert!(err.contains("ros2.namespace"), "{err}");
    let out = Command::new(BRIDGE)
        .arg("--check-config")
        .env("ROS_DOMAIN_ID", "233")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(78), "{err}");
    assert!(err.contains("ROS_DOMAIN_ID"), "{err}");
}

/// The packaged config (`/etc/gyrolat/gyrolat-ros2.toml`) writes every key with its default:
/// read, it is the config of no file at all.
#[test]
fn the_packaged_config_is_every_default() {
    let packaged = concat!(env!("CARGO_MANIFEST_DIR"), "/gyrolat-ros2.toml");
    let (code, from_file, err) = run(&["--check-config", "--config", packaged]);
    assert_eq!(code, 0, "{err}");
    let (_, defaults, _) = run(&["--check-config"]);
    assert_eq!(from_file, defaults);
    let text = std::fs::read_to_string(packaged).unwrap();
    for line in defaults.lines().filter(|l| l.contains(" = ")) {
        assert!(text.contains(line), "{line} is not in {packaged}");
    }
}
