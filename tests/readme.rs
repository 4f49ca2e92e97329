//! The README's examples work: its Python subscriber against the real daemon.

mod common;

use common::Daemon;
use std::time::Duration;

#[test]
fn the_python_subscriber_in_the_readme_runs() {
    let readme = include_str!("../README.md");
    let code = readme
        .split("```python\n")
        .nth(1)
        .and_then(|rest| rest.split("```").next())
        .expect("the README has a python block");
    assert!(code.lines().count() <= 15, "the example should stay short");
    let daemon = Daemon::start(
        "[source]\nkind = \"simulator\"\nrate_hz = 100.0\nspeed = 10.0\n[averaging]\nmin_duration_s = 5.0\n\
         [sensor]\ngyro_arw_deg_rt_h = 0.002\ngyro_bias_instability_deg_h = 0.003\ngyro_turn_on_bias_deg_h = 0.0\naccel_turn_on_bias_m_s2 = 0.0\n",
    );
    let code = code.replace("/run/gyrolat/gyrolat.sock", daemon.socket.to_str().unwrap());
    let mut child = std::process::Command::new("python3")
        .arg("-c")
        .arg(&code)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("python3 is needed (.ci/run installs it)");
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while child.try_wait().unwrap().is_none() {
        assert!(
            std::time::Instant::now() < deadline,
            "the example did not finish"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    let last = text.lines().last().unwrap_or_default();
    assert!(last.starts_with("converged 50°"), "{text}");
}
