//! The README's examples work: its Python subscriber, with the Python client, against the real
//! daemon.

use crate::common;

use common::Daemon;
use std::time::Duration;

/// A README example running against `daemon`'s socket, with the Python client from the source
/// tree (tests/peers/clients.rs installs it with pip), its stdout piped.
fn python(code: &str, daemon: &Daemon) -> std::process::Child {
    let code = code.replace("/run/gyrolat/gyrolat.sock", daemon.socket.to_str().unwrap());
    let client = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("clients/python");
    std::process::Command::new("python3")
        .arg("-c")
        .arg(&code)
        .env("PYTHONPATH", client)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("python3 is needed (bash tests/run.sh installs it)")
}

#[test]
fn the_python_subscriber_in_the_readme_runs() {
    let readme = include_str!("../../README.md");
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
    let mut child = python(code, &daemon);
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

#[test]
fn the_python_sample_logger_in_the_readme_runs() {
    let readme = include_str!("../../README.md");
    let code = (readme.split("```python\n"))
        .find(|b| b.contains(".samples("))
        .and_then(|rest| rest.split("```").next())
        .expect("the README has a python logger of samples");
    assert!(
        code.lines().count() <= 8,
        "the example should stay a few lines"
    );
    let daemon = Daemon::start(&common::sim_config(50.45, ""));
    let mut child = python(code, &daemon);
    // The simulator at 100 Hz × 10: a thousand samples a second, a hundred lines of the logger.
    std::thread::sleep(Duration::from_secs(2));
    child.kill().unwrap();
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<Vec<&str>> = text.lines().map(|l| l.split(' ').collect()).collect();
    assert!(lines.len() >= 50, "{text}");
    let seqs: Vec<u64> = lines.iter().map(|f| f[0].parse().unwrap()).collect();
    assert!(seqs.iter().all(|s| s % 10 == 9), "{seqs:?}");
    assert!(seqs.windows(2).all(|w| w[1] == w[0] + 10), "{seqs:?}");
    for f in &lines {
        // seq, time, three gyro, three accelerometer, and no channel flagged.
        assert_eq!(f.len(), 9, "{f:?}");
        let accel_z: f64 = f[7].parse().unwrap();
        assert!(f[1].parse::<i64>().unwrap() > 1_700_000_000_000_000_000 && accel_z.abs() > 5.0);
        assert_eq!(f[8], "");
    }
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
        "config", "systemd", "docs", "ros2", "mqtt",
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

use crate::common::markdown;

/// The `.rs` files under `dir` (recursively), as paths from the repository's root.
fn rust_files(root: &std::path::Path, dir: &str, out: &mut Vec<String>) {
    for entry in std::fs::read_dir(root.join(dir)).unwrap() {
        let path = entry.unwrap().path();
        let rel = path
            .strip_prefix(root)
            .unwrap()
            .to_string_lossy()
            .into_owned();
        if path.is_dir() {
            rust_files(root, &rel, out);
        } else if rel.ends_with(".rs") {
            out.push(rel);
        }
    }
}

#[test]
fn the_readme_counts_the_bad_configs_there_are() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let fixtures = std::fs::read_dir(root.join("tests/configs/bad"))
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "toml")
        })
        .count();
    // "47 bad configs": the word before, where it is a number.
    let said: Vec<&str> = readme
        .match_indices(" bad configs")
        .map(|(at, _)| readme[..at].rsplit(' ').next().unwrap())
        .filter(|w| !w.is_empty() && w.bytes().all(|b| b.is_ascii_digit()))
        .collect();
    assert!(
        !said.is_empty(),
        "the README no longer counts the bad configs"
    );
    for n in said {
        assert_eq!(
            n,
            fixtures.to_string(),
            "the README says {n} bad configs; tests/configs/bad has {fixtures}"
        );
    }
}

/// The README's table of the code ("room | holds") against the tree: every module file of the
/// crates' `src` folders is named, by its path in the first column or, in the row of a folder
/// it is in, by its path from that folder or its file name (`mod.rs` by its folder); and every
/// path the table names exists. Files on disk, not `pub mod` lines: a private module is a room
/// too. Test modules (`tests.rs`) are the rooms' own.
#[test]
fn the_readme_s_module_table_names_every_module_and_nothing_else() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let table = markdown::tables(&readme)
        .into_iter()
        .find(|t| t.header.first().is_some_and(|c| c.text == "room"))
        .expect("the README has the table of the code (room | holds)");
    // Each row: the paths of its first column, and every code span of the row.
    let rows: Vec<(Vec<String>, Vec<String>)> = table
        .rows
        .iter()
        .map(|r| {
            (
                r[0].code.clone(),
                r.iter().flat_map(|c| c.code.clone()).collect(),
            )
        })
        .collect();
    let mut files = Vec::new();
    for dir in [
        "src",
        "core/src",
        "proto/src",
        "client/src",
        "ros2/src",
        "mqtt/src",
    ] {
        rust_files(root, dir, &mut files);
    }
    files.retain(|f| !f.ends_with("/tests.rs"));
    assert!(files.len() > 60, "only {} module files", files.len());
    let named_in = |file: &str, (first, all): &(Vec<String>, Vec<String>)| {
        first.iter().any(|p| p == file)
            || first.iter().filter(|d| d.ends_with('/')).any(|d| {
                let Some(rel) = file.strip_prefix(d.as_str()) else {
                    return false;
                };
                let name = rel.rsplit('/').next().unwrap();
                rel == "mod.rs"
                    || all.iter().any(|s| s == rel || s == name)
                    || rel
                        .strip_suffix("mod.rs")
                        .is_some_and(|sub| all.iter().any(|s| s == sub))
            })
    };
    let unnamed: Vec<&String> = files
        .iter()
        .filter(|f| !rows.iter().any(|row| named_in(f, row)))
        .collect();
    assert!(
        unnamed.is_empty(),
        "the README's table of the code does not name {unnamed:?}"
    );
    for (first, all) in &rows {
        for p in first.iter().filter(|p| p.contains('/')) {
            assert!(
                root.join(p).exists(),
                "the README's table names {p}, which is not there"
            );
        }
        for dir in first.iter().filter(|d| d.ends_with('/')) {
            let mut under = Vec::new();
            if dir.contains("src") {
                rust_files(root, dir, &mut under);
            }
            let names = all.iter().filter(|s| {
                (s.ends_with(".rs") || s.ends_with('/')) && !s.contains([' ', ':']) && s != &dir
            });
            for name in names {
                assert!(
                    root.join(dir).join(name).exists()
                        || under.iter().any(|f| f.ends_with(&format!("/{name}"))),
                    "the README's row of {dir} names {name}, which is not in it"
                );
            }
        }
    }
}

/// The README's figures of a turn (the error in one position and after two at headings 180°
/// apart) are the evaluation's (`docs/accuracy/results.md`, section (f)), to the digits the
/// README gives.
#[test]
fn the_readme_s_figures_of_a_turn_are_the_evaluation_s() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let results = std::fs::read_to_string(root.join("docs/accuracy/results.md")).unwrap();
    let table = markdown::tables(&results)
        .into_iter()
        .find(|t| t.section.starts_with("(f) "))
        .expect("results.md has section (f)");
    let rms = table
        .column("latitude RMS °")
        .expect("a latitude RMS column");
    let measured = |layout: &str| -> f64 {
        let row = table
            .rows
            .iter()
            .find(|r| r[0].text == layout)
            .unwrap_or_else(|| panic!("results.md (f) has no row {layout:?}"));
        row[rms].text.parse().unwrap()
    };
    // The number written just before `marker` in the README.
    let written = |marker: &str| -> String {
        let at = readme
            .find(marker)
            .unwrap_or_else(|| panic!("the README no longer says {marker:?}"));
        readme[..at].rsplit(' ').next().unwrap().to_owned()
    };
    for (marker, layout) in [
        (
            "° RMS for a KVH-class FOG",
            "two, 180° apart, turned in place",
        ),
        ("° in one (", "one position"),
    ] {
        let said = written(marker);
        let decimals = said.split_once('.').map_or(0, |(_, d)| d.len());
        let value = measured(layout);
        assert_eq!(
            said,
            format!("{value:.decimals$}"),
            "the README says {said}° where results.md (f), {layout:?}, has {value}°"
        );
    }
}
