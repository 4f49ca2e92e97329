//! The README's examples work: its Python subscriber, with the Python client, against the real
//! daemon.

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
    // The client from the source tree (tests/clients.rs installs it with pip).
    let client = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("clients/python");
    let mut child = std::process::Command::new("python3")
        .arg("-c")
        .arg(&code)
        .env("PYTHONPATH", client)
        .env("PYTHONDONTWRITEBYTECODE", "1")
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

/// The repository's text files under `dir` (recursively), with their contents.
fn texts(dir: &std::path::Path, out: &mut Vec<(std::path::PathBuf, String)>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            texts(&path, out);
        } else if let Ok(text) = std::fs::read_to_string(&path) {
            out.push((path, text));
        }
    }
}

#[test]
fn every_section_the_code_cites_is_a_heading_of_the_repository_s_documents() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    for dir in [
        "src", "core", "proto", "client", "clients", "tests", "examples", "benches", "fuzz",
        "config", "systemd", "docs",
    ] {
        if root.join(dir).is_dir() {
            texts(&root.join(dir), &mut files);
        }
    }
    let readme = root.join("README.md");
    files.push((readme.clone(), std::fs::read_to_string(&readme).unwrap()));
    let heading = |doc: &str, n: &str| {
        std::fs::read_to_string(root.join("docs").join(doc))
            .unwrap()
            .lines()
            .any(|l| l.starts_with(&format!("## {n}. ")))
    };
    let mut cited = 0;
    for (path, text) in &files {
        // Spelled in two parts so that this file does not match itself.
        let (up, design) = (concat!("../", "shared"), concat!("shared", "/design"));
        assert!(
            !text.contains(up) && !text.contains(design),
            "{} points outside the repository",
            path.display()
        );
        for doc in ["METHOD.md", "INTERFACE.md"] {
            for (at, _) in text.match_indices(&format!("{doc} §")) {
                let rest = &text[at + doc.len() + " §".len()..];
                let n: String = rest.chars().take_while(char::is_ascii_digit).collect();
                assert!(
                    heading(doc, &n),
                    "{} cites {doc} §{n}, which docs/{doc} has no heading for",
                    path.display()
                );
                cited += 1;
            }
        }
    }
    assert!(cited > 50, "only {cited} citations found");
}
