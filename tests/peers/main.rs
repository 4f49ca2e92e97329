//! The outside-programs tier: the daemon against programs that are not ours (Debian's gpsd,
//! node_exporter and promtool, pynmea2 from PyPI, the Python client in a venv, a cargo project
//! of a user's), installed as the README's test command (`bash tests/run.sh`) installs them.
//!
//! One test binary for the tier: see `tests/library/main.rs`.

#[path = "../common/mod.rs"]
mod common;

mod clients;
mod gnss;
mod nmea;
mod prometheus;
mod readme;
