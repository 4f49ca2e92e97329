//! `[state]`: the real daemon killed and started again over its own state file (INTERFACE.md
//! `[state]`): the window goes on, a moved base or an old file does not, and nothing that could
//! be at the path stops it.

use crate::common;

use common::{Daemon, status};
use nix::sys::signal::Signal;
use serde_json::Value;
use std::time::{Duration, Instant};

/// The simulator at 20× real time, a 600 s window, the state in `{dir}/state/` (the folder a
/// unit's `StateDirectory` would be); `roll` the IMU's and `extra` more keys of `[state]`.
fn config(roll: f64, extra: &str) -> String {
    common::sim_config(
        41.0,
        &format!("[state]\nfile = \"{{dir}}/state/gyrolat.state\"\n{extra}"),
    )
    .replace("speed = 10.0", &format!("speed = 20.0\nroll_deg = {roll}"))
    .replace("window_s = 60.0", "window_s = 600.0")
}

/// A fresh folder with the state folder in it.
fn folder() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("state")).unwrap();
    dir
}

/// The first `LATITUDE` report a new subscriber gets, and how long after `since` it came.
fn first_report(d: &Daemon, since: Instant) -> (Value, Duration) {
    let mut c = d.client();
    let (v, _) = c.until(Duration::from_secs(10), |v| v["class"] == "LATITUDE");
    (v, since.elapsed())
}

fn num(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key}: {v}"))
}

/// Killed (SIGKILL, no warning) 240 s into a 600 s window: the first report after the start
/// has the window, σ and status it had, and says what it carried over.
#[test]
fn a_restart_after_a_sigkill_goes_on_with_its_window() {
    a_restart_goes_on_with_its_window(Signal::SIGKILL);
}

/// The same, stopped (SIGTERM).
#[test]
fn a_restart_after_a_sigterm_goes_on_with_its_window() {
    a_restart_goes_on_with_its_window(Signal::SIGTERM);
}

fn a_restart_goes_on_with_its_window(sig: Signal) {
    let d = Daemon::start_in(folder(), &config(2.0, ""), &[]);
    let before = d
        .client()
        .poll_until(Duration::from_secs(60), |v| num(v, "window_s") >= 240.0);
    let dir = d.end_with(sig);
    let t = Instant::now();
    let d = Daemon::start_in(dir, &config(2.0, ""), &[]);
    let (after, took) = first_report(&d, t);
    assert!(took < Duration::from_secs(3), "{sig}: {took:?}");
    assert!(
        num(&after, "window_s") >= 0.9 * num(&before, "window_s"),
        "{sig}: {before}\n{after}"
    );
    let ratio = num(&after, "sigma_deg") / num(&before, "sigma_deg");
    assert!((ratio - 1.0).abs() <= 0.1, "{sig}: σ {ratio}");
    assert_eq!(status(&after), status(&before), "{sig}");
    assert!(num(&after, "resumed_s") > 0.0, "{sig}: {after}");
    assert!(after["restored"].is_null(), "{sig}: {after}");
    // And off probation, the base unmoved, after 30 s of new data.
    let mut c = d.client();
    c.poll_until(Duration::from_secs(10), |v| {
        num(v, "window_s") >= num(&after, "window_s") + 35.0
    });
    assert!(
        d.log_text().contains("the base has not moved"),
        "{}",
        d.log_text()
    );
}

/// The base tilted by 5° while the daemon was down: its window does not go on, and the last
/// converged result is shown beside the fresh estimate. A state older than `resume_s`: the
/// same, with its age.
#[test]
fn a_moved_base_or_an_old_state_shows_the_last_result_and_averages_afresh() {
    let d = Daemon::start_in(folder(), &config(2.0, ""), &[]);
    let kept = d
        .client()
        .poll_until(Duration::from_secs(60), |v| status(v) == "converged");
    let dir = d.end_with(Signal::SIGTERM);

    let d = Daemon::start_in(dir, &config(7.0, ""), &[]);
    let mut c = d.client();
    let after = c.poll_until(Duration::from_secs(20), |v| !v["restored"].is_null());
    assert_eq!(num(&after, "resumed_s"), 0.0, "{after}");
    assert!(num(&after, "window_s") < 60.0, "{after}");
    let r = &after["restored"];
    // The last converged result before the stop: this one, or a later one like it.
    assert!(
        (num(r, "lat_deg") - num(&kept, "lat_deg")).abs() < 3.0 * num(&kept, "sigma_deg"),
        "{r}\n{kept}"
    );
    assert!(d.log_text().contains("tilted by 5.0"), "{}", d.log_text());
    // The fresh estimate converges, and then tells whether the two agree.
    let last = c.poll_until(Duration::from_secs(60), |v| status(v) == "converged");
    assert_eq!(last["restored"]["agrees"], true, "{last}");
    let dir = d.end_with(Signal::SIGTERM);

    std::thread::sleep(Duration::from_millis(2500));
    let d = Daemon::start_in(dir, &config(7.0, "resume_s = 2.0"), &[]);
    let (after, _) = first_report(&d, Instant::now());
    assert_eq!(num(&after, "resumed_s"), 0.0, "{after}");
    assert!(num(&after["restored"], "age_s") >= 2.0, "{after}");
    assert!(
        d.log_text().contains("more than resume_s"),
        "{}",
        d.log_text()
    );
}

/// Whatever is at the path (nothing, an empty file, garbage, a file of ours cut short or with
/// a flipped bit, a folder), the daemon starts, reports and converges; what is not its own is
/// left as it was, its own damaged file is replaced.
#[test]
fn no_state_file_stops_the_daemon_and_others_files_are_left_alone() {
    // A good file of ours first, to damage.
    let d = Daemon::start_in(folder(), &config(2.0, ""), &[]);
    d.client()
        .poll_until(Duration::from_secs(60), |v| num(v, "window_s") >= 60.0);
    let dir = d.end_with(Signal::SIGTERM);
    let good = std::fs::read(dir.path().join("state/gyrolat.state")).unwrap();
    let mut flipped = good.clone();
    let i = good.len() / 2;
    flipped[i] ^= 0x10;
    let cases: [(&str, Vec<u8>, bool); 5] = [
        ("empty", vec![], false),
        (
            "random",
            (0..5000u32).map(|i| (i * 7919 % 251) as u8).collect(),
            false,
        ),
        ("truncated", good[..good.len() / 3].to_vec(), true),
        ("bit flip", flipped, true),
        (
            "a newer daemon's",
            b"gyrolat-state 9 0 2\n{}".to_vec(),
            false,
        ),
    ];
    let path = dir.path().join("state/gyrolat.state");
    let mut dir = dir;
    for (name, bytes, ours) in cases {
        std::fs::write(&path, &bytes).unwrap();
        let d = Daemon::start_in(dir, &config(2.0, ""), &[]);
        d.client()
            .poll_until(Duration::from_secs(30), |v| status(v) == "converged");
        let log = d.log_text();
        dir = d.end_with(Signal::SIGTERM);
        let now = std::fs::read(&path).unwrap();
        if ours {
            assert!(log.contains("averaging starts afresh"), "{name}: {log}");
            assert!(
                now.starts_with(b"gyrolat-state 1 ") && now != bytes,
                "{name}"
            );
        } else {
            assert!(log.contains("left as it is"), "{name}: {log}");
            assert_eq!(now, bytes, "{name}: touched");
        }
        assert!(!log.contains("panicked"), "{name}");
    }
    // Our own format, but another user's file (only root can make one here).
    // SAFETY: geteuid has no preconditions.
    if unsafe { nix::libc::geteuid() } == 0 {
        std::fs::write(&path, &good).unwrap();
        std::os::unix::fs::chown(&path, Some(65534), Some(65534)).unwrap();
        let d = Daemon::start_in(dir, &config(2.0, ""), &[]);
        d.client()
            .poll_until(Duration::from_secs(30), |v| status(v) == "converged");
        let log = d.log_text();
        dir = d.end_with(Signal::SIGTERM);
        assert!(
            log.contains("belongs to uid 65534") && log.contains("left as it is"),
            "{log}"
        );
        assert_eq!(
            std::fs::read(&path).unwrap(),
            good,
            "another user's file touched"
        );
    }
    std::fs::remove_file(&path).unwrap();
    std::fs::create_dir(&path).unwrap();
    let d = Daemon::start_in(dir, &config(2.0, ""), &[]);
    d.client()
        .poll_until(Duration::from_secs(30), |v| status(v) == "converged");
    assert!(
        d.log_text().contains("is not a regular file"),
        "{}",
        d.log_text()
    );
    let _dir = d.end_with(Signal::SIGTERM);
    assert!(path.is_dir() && std::fs::read_dir(&path).unwrap().count() == 0);
}

/// Twenty SIGKILLs at moments of no plan: each start goes on from the last state, and the state
/// folder never holds more than the file and one temporary.
#[test]
fn twenty_kills_leave_a_state_to_go_on_from_and_nothing_piled_up() {
    let mut dir = folder();
    // Moments spread over 0.3–1.6 s, from a fixed sequence.
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    for _ in 0..20 {
        let d = Daemon::start_in(dir, &config(2.0, ""), &[]);
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        std::thread::sleep(Duration::from_millis(300 + x % 1300));
        dir = d.end_with(Signal::SIGKILL);
        let names: Vec<String> = std::fs::read_dir(dir.path().join("state"))
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        assert!(
            names
                .iter()
                .all(|n| n == "gyrolat.state" || n == "gyrolat.state.tmp"),
            "{names:?}"
        );
    }
    let d = Daemon::start_in(dir, &config(2.0, ""), &[]);
    let (after, _) = first_report(&d, Instant::now());
    assert!(num(&after, "resumed_s") > 0.0, "{after}\n{}", d.log_text());
    assert!(
        num(&after, "window_s") > 100.0,
        "twenty runs of 0.3–1.6 s at 20×, each going on from the last: {after}"
    );
}

/// The real record (a laser gyro on a parked vehicle, engine idling, rocking): stopped at 600 s
/// and started again on the next 600 s, its window goes on, and the base, which never moved,
/// passes the test.
#[test]
fn the_real_record_stopped_halfway_goes_on() {
    use crate::common::record;
    let lines = record::lines();
    let halves = tempfile::tempdir().unwrap();
    for (name, start) in [("first.txt", 0.0), ("second.txt", 600.0)] {
        let (dir, _, file) = record::capture(&lines, start, 600.0, "");
        std::fs::copy(&file, halves.path().join(name)).unwrap();
        drop(dir);
    }
    let config = |file: &str| {
        format!(
            "[source]\nkind = \"replay\"\nprotocol = \"text\"\nfile = \"{}\"\nspeed = 0\n\
             [source.text]\ngyro_unit = \"deg/h\"\naccel_unit = \"m/s2\"\n\
             [averaging]\nwindow_s = 0\n{}\n[state]\nfile = \"{{dir}}/state/gyrolat.state\"\n",
            halves.path().join(file).display(),
            record::SENSOR
        )
    };
    let d = Daemon::start_in(folder(), &config("first.txt"), &[]);
    let first = d
        .client()
        .poll_until(Duration::from_secs(60), |v| num(v, "window_s") >= 595.0);
    let dir = d.end_with(Signal::SIGTERM);
    let d = Daemon::start_in(dir, &config("second.txt"), &[]);
    let last = d
        .client()
        .poll_until(Duration::from_secs(60), |v| num(v, "window_s") >= 1195.0);
    let log = d.log_text();
    assert!(log.contains("the base has not moved"), "{log}");
    assert!(
        (num(&last, "resumed_s") - num(&first, "window_s")).abs() < 1.0,
        "{last}"
    );
    let error = num(&last, "lat_deg") - record::LATITUDE_DEG;
    assert!(error.abs() <= 3.0 * num(&last, "sigma_deg"), "{last}");
}
