//! No value crashes the daemon: every numeric key of the shipped `config/gyrolatd.toml`, set to
//! each extreme value (zero, negative zero, tiny, huge, not a number, infinities, the i64
//! limits), gives exit 0 or 78 from `gyrolatd --check-config`, never a panic; and every such
//! value it accepts outside `[source]` runs the daemon on the simulator without a panic.

use crate::common;

use common::GYROLATD;
use common::table::{dotted_keys, set};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use toml::{Table, Value};

/// The sweep's values, as TOML writes them.
fn extremes() -> Vec<Value> {
    let mut v: Vec<Value> = [0.0, -0.0, -1.0, 1e-300, 1e300, f64::NAN, f64::INFINITY]
        .into_iter()
        .chain([f64::NEG_INFINITY, 1e-6])
        .map(Value::Float)
        .collect();
    v.extend([Value::Integer(i64::MIN), Value::Integer(i64::MAX)]);
    v
}

/// The shipped config as a table.
fn shipped() -> Table {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/gyrolatd.toml"))
            .unwrap();
    text.parse().unwrap()
}

/// `gyrolatd --check-config` on `t`: its exit code and stderr.
fn check(t: &Table, dir: &Path) -> (i32, String) {
    let f = dir.join("gyrolatd.toml");
    std::fs::write(&f, toml::to_string(t).unwrap()).unwrap();
    let out = Command::new(GYROLATD)
        .arg("--check-config")
        .arg("--config")
        .arg(&f)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn every_numeric_key_at_every_extreme_exits_0_or_78_and_accepted_ones_run() {
    let dir = tempfile::tempdir().unwrap();
    let base = shipped();
    let keys = dotted_keys(&base, &|v| v.is_integer() || v.is_float());
    assert!(
        keys.len() >= 20,
        "only {} numeric keys: {keys:?}",
        keys.len()
    );
    let mut accepted = Vec::new();
    for key in &keys {
        for value in extremes() {
            let mut t = base.clone();
            set(&mut t, key, value.clone());
            let (code, err) = check(&t, dir.path());
            assert!(
                code == 0 || code == 78,
                "{key} = {value}: exit {code}: {err}"
            );
            assert!(!err.contains("panicked"), "{key} = {value}: {err}");
            if code == 78 {
                assert!(
                    err.contains(key.as_str()),
                    "{key} = {value}: the key is not named: {err}"
                );
            } else if !key.starts_with("source.") {
                accepted.push((key.clone(), value));
            }
        }
    }
    // What it accepts runs: on the simulator at ten times real time, for two seconds each,
    // eight at a time.
    assert!(!accepted.is_empty());
    for batch in accepted.chunks(8) {
        let runs: Vec<_> = batch
            .iter()
            .enumerate()
            .map(|(i, (key, value))| {
                let run = dir.path().join(format!("run{i}"));
                std::fs::create_dir_all(&run).unwrap();
                let mut t = base.clone();
                set(&mut t, key, value.clone());
                let source: Table = "kind = \"simulator\"\nrate_hz = 100.0\nspeed = 10.0\n"
                    .parse()
                    .unwrap();
                t.insert("source".into(), Value::Table(source));
                set(
                    &mut t,
                    "publish.socket",
                    Value::String(run.join("s.sock").display().to_string()),
                );
                let f = run.join("gyrolatd.toml");
                std::fs::write(&f, toml::to_string(&t).unwrap()).unwrap();
                let log = std::fs::File::create(run.join("log")).unwrap();
                let child = Command::new(GYROLATD)
                    .arg("--config")
                    .arg(&f)
                    .env_remove("NOTIFY_SOCKET")
                    .env_remove("LISTEN_FDS")
                    .stdin(Stdio::null())
                    .stdout(Stdio::null())
                    .stderr(log)
                    .spawn()
                    .unwrap();
                (key, value, run, child)
            })
            .collect();
        let until = Instant::now() + Duration::from_secs(2);
        while Instant::now() < until {
            std::thread::sleep(Duration::from_millis(100));
        }
        for (key, value, run, mut child) in runs {
            let exited = child.try_wait().unwrap();
            let _ = child.kill();
            let _ = child.wait();
            let log = std::fs::read_to_string(run.join("log")).unwrap_or_default();
            assert!(
                exited.is_none(),
                "{key} = {value}: the daemon exited ({exited:?}): {log}"
            );
            assert!(!log.contains("panicked"), "{key} = {value}: {log}");
        }
    }
}

use proptest::prelude::Strategy as _;

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(1024))]

    /// The same over the whole f64 and i64 range, in process: validation never panics, and a
    /// refusal names the key.
    #[test]
    fn any_number_in_any_numeric_key_is_accepted_or_refused_by_name(
        pick in proptest::prelude::any::<proptest::sample::Index>(),
        value in proptest::prop_oneof![
            proptest::num::f64::ANY.prop_map(Value::Float),
            proptest::prelude::any::<i64>().prop_map(Value::Integer),
        ],
    ) {
        let base = shipped();
        let keys = dotted_keys(&base, &|v| v.is_integer() || v.is_float());
        let key = &keys[pick.index(keys.len())];
        let mut t = base.clone();
        set(&mut t, key, value.clone());
        let text = toml::to_string(&t).unwrap();
        let path = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/gyrolatd.toml"));
        let result = std::panic::catch_unwind(|| gyrolat::config::Config::parse(&text, path));
        proptest::prop_assert!(result.is_ok(), "{key} = {value}: validation panicked");
        if let Ok(Err(e)) = result {
            proptest::prop_assert!(e.to_string().contains(key.as_str()), "{key} = {value}: {e}");
        }
    }
}
