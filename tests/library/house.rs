//! The house rules the code is held to: no source file over 800 lines and no
//! function over 120 lines outside tests (`tests/` and `tests.rs` files are exempt from both,
//! `#[cfg(test)] mod` blocks from the second), in every crate, the evaluation, the benchmarks
//! and the fuzz targets; and no import cycle among the modules of `gyrolat` or `gyrolat-core`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const MAX_FILE_LINES: usize = 800;
const MAX_FN_LINES: usize = 120;
/// Where the code lives: every crate's sources, the evaluation, the benchmarks, the fuzz targets.
const ROOTS: [&str; 11] = [
    "src",
    "core/src",
    "proto/src",
    "client/src",
    "ros2/src",
    "ros2/tests",
    "mqtt/src",
    "mqtt/tests",
    "examples",
    "benches",
    "fuzz/fuzz_targets",
];

/// The repository: this one, or (to see a rule bite) the one `GYROLAT_HOUSE_ROOT` names.
fn root() -> PathBuf {
    std::env::var_os("GYROLAT_HOUSE_ROOT")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")))
}

fn sources() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap().map(Result::unwrap) {
            let path = entry.path();
            if path.is_dir() {
                walk(&path, out);
            } else if path.extension().is_some_and(|e| e == "rs") {
                out.push(path);
            }
        }
    }
    let root = root();
    let mut out = Vec::new();
    for dir in ROOTS {
        walk(&root.join(dir), &mut out);
    }
    out.sort();
    out
}

fn is_test_file(path: &Path) -> bool {
    path.file_name().is_some_and(|n| n == "tests.rs")
}

/// The non-test lines of a file: all but its `#[cfg(test)] mod … { … }` blocks (a
/// `mod tests;` is a file of its own), each block skipped to the `}` at its own indent.
fn code_lines(text: &str) -> Vec<&str> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let opens = lines[i].trim() == "#[cfg(test)]"
            && lines
                .get(i + 1)
                .is_some_and(|l| l.trim().starts_with("mod ") && l.trim().ends_with('{'));
        if opens {
            let indent = lines[i + 1].len() - lines[i + 1].trim_start().len();
            let close = (i + 2..lines.len()).find(|&j| {
                let l = lines[j];
                l.len() > indent && l[..indent].trim().is_empty() && l[indent..].starts_with('}')
            });
            i = close.map_or(lines.len(), |c| c + 1);
            continue;
        }
        out.push(lines[i]);
        i += 1;
    }
    out
}

/// Each function with a body: its name, first line (1-based) and length in lines, from its
/// `fn` line to the `}` at the same indent.
fn functions(lines: &[&str]) -> Vec<(String, usize, usize)> {
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let t = line.trim_start();
        let rest = ["pub(crate) ", "pub(super) ", "pub "]
            .iter()
            .find_map(|p| t.strip_prefix(p))
            .unwrap_or(t);
        let rest = ["const ", "async ", "unsafe "]
            .iter()
            .fold(rest, |r, p| r.strip_prefix(p).unwrap_or(r));
        let Some(sig) = rest.strip_prefix("fn ") else {
            continue;
        };
        if line.trim_end().ends_with(';') {
            continue;
        }
        let indent = line.len() - t.len();
        let name: String = sig
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        let end = (i + 1..lines.len()).find(|&j| {
            let l = lines[j];
            l.len() > indent && l[..indent].trim().is_empty() && l[indent..].starts_with('}')
        });
        if let Some(end) = end {
            out.push((name, i + 1, end - i + 1));
        }
    }
    out
}

#[test]
fn no_source_file_is_over_800_lines() {
    let long: Vec<String> = sources()
        .into_iter()
        .filter(|p| !is_test_file(p))
        .filter_map(|p| {
            let n = std::fs::read_to_string(&p).unwrap().lines().count();
            (n > MAX_FILE_LINES).then(|| format!("{}: {n} lines", p.display()))
        })
        .collect();
    assert!(
        long.is_empty(),
        "over {MAX_FILE_LINES} lines:\n{}",
        long.join("\n")
    );
}

#[test]
fn no_function_is_over_120_lines_outside_tests() {
    let mut long = Vec::new();
    let mut seen = 0;
    for path in sources().into_iter().filter(|p| !is_test_file(p)) {
        let text = std::fs::read_to_string(&path).unwrap();
        for (name, at, n) in functions(&code_lines(&text)) {
            seen += 1;
            if n > MAX_FN_LINES {
                long.push(format!("{}:{at} {name}: {n} lines", path.display()));
            }
        }
    }
    // The scanner must see the code: a broken one would find nothing and pass.
    assert!(seen > 500, "only {seen} functions found");
    assert!(
        long.is_empty(),
        "over {MAX_FN_LINES} lines:\n{}",
        long.join("\n")
    );
}

#[test]
fn the_function_scanner_measures_a_function() {
    let text =
        "fn a() {\n    if x {\n    }\n}\n\npub(crate) fn b(x: u8) -> u8 {\n    x\n}\nfn c();\n";
    let found = functions(&code_lines(text));
    assert_eq!(found, [("a".into(), 1, 4), ("b".into(), 6, 3)]);
}

/// The module a file is, as a path from its crate's root (`daemon::link`), and its crate.
fn module_of(path: &Path) -> Option<(&'static str, String)> {
    let rel = path.strip_prefix(root()).ok()?;
    let (krate, base) = [("core", "core/src"), ("gyrolat", "src")]
        .into_iter()
        .find(|(_, b)| rel.starts_with(b))?;
    let inner = rel.strip_prefix(base).ok()?.with_extension("");
    let mut parts: Vec<String> = inner
        .iter()
        .map(|p| p.to_string_lossy().into_owned())
        .collect();
    if parts.last().is_some_and(|p| p == "mod" || p == "lib") {
        parts.pop();
    }
    if parts.first().is_some_and(|p| p == "bin") {
        return None;
    }
    Some((krate, parts.join("::")))
}

/// The modules a file names within its crate, in `use` items (their `{…}` groups expanded,
/// over as many lines as they take) and in paths (`crate::a::b`, `super::c`), comments left out.
fn imports(text: &str, module: &str) -> BTreeSet<String> {
    let mut paths = Vec::new();
    let mut statement: Option<String> = None;
    for line in code_lines(text) {
        let code = line.split("//").next().unwrap_or("");
        let t = code.trim_start();
        let t = ["pub(crate) ", "pub(super) ", "pub "]
            .iter()
            .find_map(|p| t.strip_prefix(p))
            .unwrap_or(t);
        if statement.is_none()
            && let Some(rest) = t.strip_prefix("use ")
        {
            statement = Some(String::new());
            statement.as_mut().unwrap().push_str(rest);
        } else if let Some(s) = statement.as_mut() {
            s.push_str(code.trim());
        } else {
            paths.extend(inline_paths(code));
            continue;
        }
        if let Some(s) = statement.take_if(|s| s.contains(';')) {
            let s: String = s
                .split(';')
                .next()
                .unwrap_or("")
                .split_whitespace()
                .collect();
            expand(&s, &mut paths);
        }
    }
    let mut out = BTreeSet::new();
    for path in paths {
        let segs: Vec<&str> = path.split("::").filter(|s| !s.is_empty()).collect();
        let mut here: Vec<&str> = module.split("::").filter(|s| !s.is_empty()).collect();
        let mut rest = &segs[..];
        match rest.first() {
            Some(&"crate") => {
                here.clear();
                rest = &rest[1..];
            }
            Some(&"super") | Some(&"self") => {}
            _ => continue,
        }
        // `super` is the module's parent, whether the module is a file or a `mod.rs`.
        while let Some(&s) = rest.first().filter(|s| **s == "super" || **s == "self") {
            if s == "super" {
                here.pop();
            }
            rest = &rest[1..];
        }
        let target: Vec<&str> = here.into_iter().chain(rest.iter().copied()).collect();
        out.insert(target.join("::"));
    }
    out
}

/// The `crate::…` and `super::…` paths written inline in a line of code.
fn inline_paths(code: &str) -> Vec<String> {
    let mut out = Vec::new();
    for start in ["crate::", "super::"] {
        for (at, _) in code.match_indices(start) {
            // A path starts here, not inside a longer word (`my_crate::`).
            let before = code[..at].chars().next_back();
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
                continue;
            }
            out.push(
                code[at..]
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':')
                    .collect(),
            );
        }
    }
    out
}

/// The paths of one `use` tree, spaces taken out: `a::{b, c::{d, e}}` is `a::b`, `a::c::d`,
/// `a::c::e` (an `as` rename is the path's own).
fn expand(tree: &str, out: &mut Vec<String>) {
    let Some(open) = tree.find('{') else {
        let path = tree.split("as").next().unwrap_or(tree);
        out.push(path.trim_end_matches("::*").to_string());
        return;
    };
    let prefix = &tree[..open];
    let inner = &tree[open + 1..tree.rfind('}').unwrap_or(tree.len())];
    let (mut depth, mut from) = (0, 0);
    for (k, c) in inner.char_indices().chain([(inner.len(), ',')]) {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                let part = &inner[from..k];
                if !part.is_empty() {
                    expand(&format!("{prefix}{part}"), out);
                }
                from = k + 1;
            }
            _ => {}
        }
    }
}

#[test]
fn a_use_tree_expands_to_its_paths() {
    let mut out = Vec::new();
    expand(
        "super::{EstimatorConfig,MIN_BLOCKS,sway,a::{b,c}}",
        &mut out,
    );
    assert_eq!(
        out,
        [
            "super::EstimatorConfig",
            "super::MIN_BLOCKS",
            "super::sway",
            "super::a::b",
            "super::a::c"
        ]
    );
    let text = "use super::{\n    x::Y,\n    z,\n};\nfn f() { crate::w::go(); }\n";
    let got: Vec<String> = imports(text, "a::b").into_iter().collect();
    assert_eq!(got, ["a::x::Y", "a::z", "w::go"]);
}

#[test]
fn no_two_modules_import_each_other() {
    let mut modules: BTreeMap<(&str, String), BTreeSet<String>> = BTreeMap::new();
    for path in sources() {
        if is_test_file(&path) {
            continue;
        }
        let Some((krate, module)) = module_of(&path) else {
            continue;
        };
        let text = std::fs::read_to_string(&path).unwrap();
        modules.insert((krate, module.clone()), imports(&text, &module));
    }
    assert!(modules.len() > 50, "only {} modules found", modules.len());
    // Each import, resolved to the longest module it names; a module's own children and
    // parents are its rooms, not cycles.
    let resolve = |krate: &str, path: &str| -> Option<String> {
        let mut p: Vec<&str> = path.split("::").collect();
        while !p.is_empty() {
            let m = p.join("::");
            if modules.contains_key(&(krate, m.clone())) {
                return Some(m);
            }
            p.pop();
        }
        None
    };
    let mut edges: BTreeSet<(&str, String, String)> = BTreeSet::new();
    for ((krate, from), targets) in &modules {
        for t in targets {
            if let Some(to) = resolve(krate, t) {
                let related = to.is_empty()
                    || from.is_empty()
                    || to.starts_with(&format!("{from}::"))
                    || from.starts_with(&format!("{to}::"));
                if &to != from && !related {
                    edges.insert((krate, from.clone(), to));
                }
            }
        }
    }
    // An edge a → b is on a cycle when b reaches a.
    let reaches = |k: &str, from: &str, to: &str| {
        let (mut seen, mut todo) = (BTreeSet::new(), vec![from.to_string()]);
        while let Some(m) = todo.pop() {
            if m == to {
                return true;
            }
            if seen.insert(m.clone()) {
                todo.extend(
                    (edges.iter())
                        .filter(|(ek, a, _)| *ek == k && *a == m)
                        .map(|(_, _, b)| b.clone()),
                );
            }
        }
        false
    };
    let cycles: Vec<String> = (edges.iter())
        .filter(|(k, a, b)| reaches(k, b, a))
        .map(|(k, a, b)| format!("{k}: {a} -> {b}, and back"))
        .collect();
    assert!(
        cycles.is_empty(),
        "modules that import each other:\n{}",
        cycles.join("\n")
    );
}
