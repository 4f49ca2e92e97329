//! The `gyrolat` tool run as a process, for the tests of its subcommands
//! (`tests/daemon/cli*.rs`).
#![allow(dead_code)]

use crate::common::{GYROLAT, run};
use serde_json::Value;
use std::process::Command;

/// Runs `gyrolat` with `args`: (exit code, stdout, stderr).
pub fn gyrolat(args: &[&str]) -> (i32, String, String) {
    run(Command::new(GYROLAT).args(args))
}

/// Runs `gyrolat` with `args`, which must exit 0 and print one JSON value.
pub fn json(args: &[&str]) -> Value {
    let (code, out, err) = gyrolat(args);
    assert_eq!(code, 0, "{args:?}: {err}");
    serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("{args:?}: {e}: {out}"))
}
