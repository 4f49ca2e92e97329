//! The real record in the test data: the first 1200 s of a ring-laser-gyro IMU on a parked
//! vehicle (PSINS `data/lasergyro.imu`, 100 Hz, 34.246048° N; `tests/data/README.md`), replayed
//! in windows through the daemon's own pipeline (`gyrolat replay`), each window a capture of its
//! own with `window_s = 0`: what a daemon started at the window's start reports at its end.
//! Shared by `tests/library/real_record.rs`, `tests/daemon/state.rs` and the evaluation's
//! section (j) (`examples/evaluate/real_record.rs`), each of which uses part of it.
#![allow(dead_code)]

use gyrolat::cli::tools::replay;
use gyrolat::config::Config;
use gyrolat::estimator::Estimate;
use std::io::Read;
use std::path::{Path, PathBuf};

/// The site's latitude, degrees (PSINS's reference).
pub const LATITUDE_DEG: f64 = 34.246048;
/// The record's length, seconds.
pub const LENGTH_S: f64 = 1200.0;

/// The `[sensor]` of the record's README: a navigation-grade laser gyro, its turn-on biases.
pub const SENSOR: &str = "[sensor]\ngyro_arw_deg_rt_h = 0.005\ngyro_bias_instability_deg_h = 0.01\n\
    gyro_turn_on_bias_deg_h = 0.03\naccel_turn_on_bias_m_s2 = 0.001\n";

/// The record's lines (`t gx gy gz ax ay az`, °/h and m/s²), decompressed from the test data.
pub fn lines() -> Vec<String> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/lasergyro-parked-first-1200s.txt.xz");
    let packed = std::fs::read(&path).expect("the record in tests/data");
    let mut text = Vec::new();
    lzma_rs::xz_decompress(&mut packed.as_slice(), &mut text).expect("the record decompresses");
    let mut s = String::new();
    text.as_slice()
        .read_to_string(&mut s)
        .expect("the record is text");
    s.lines().map(str::to_owned).collect()
}

/// One window's outcome: its start, seconds, and the final estimate.
#[derive(Clone, Copy, Debug)]
pub struct Window {
    pub start_s: f64,
    pub estimate: Estimate,
}

impl Window {
    /// The latitude's error, degrees.
    pub fn error_deg(&self) -> f64 {
        self.estimate.lat_deg.expect("a latitude") - LATITUDE_DEG
    }

    /// σ, degrees.
    pub fn sigma_deg(&self) -> f64 {
        self.estimate.sigma_deg.expect("a σ")
    }
}

/// The record's samples from `start_s` to `start_s + length_s` as a capture of its own, in a
/// temporary folder, with its config (`extra`: sections after `[source]`).
pub fn capture(
    lines: &[String],
    start_s: f64,
    length_s: f64,
    extra: &str,
) -> (tempfile::TempDir, Config, PathBuf) {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let capture = dir.path().join("window.txt");
    let mut text = String::new();
    for l in lines {
        let t: f64 = l
            .split_whitespace()
            .next()
            .and_then(|t| t.parse().ok())
            .expect("a time");
        if t >= start_s && t < start_s + length_s {
            text.push_str(l);
            text.push('\n');
        }
    }
    std::fs::write(&capture, text).expect("writing the window");
    let config = format!(
        "[source]\nkind = \"replay\"\nprotocol = \"text\"\nfile = \"window.txt\"\nspeed = 0\n\
         [source.text]\ngyro_unit = \"deg/h\"\naccel_unit = \"m/s2\"\n{extra}"
    );
    let config =
        Config::parse(&config, &dir.path().join("record.toml")).expect("the record's config");
    (dir, config, capture)
}

/// Replays the record's samples from `start_s` to `start_s + length_s` as a capture of its own,
/// with `extra` config (sections after `[source]`).
pub fn window(lines: &[String], start_s: f64, length_s: f64, extra: &str) -> Window {
    let (_dir, config, capture) = self::capture(lines, start_s, length_s, extra);
    let report = replay(&config, &capture).expect("the window replays");
    Window {
        start_s,
        estimate: report.estimate,
    }
}

/// Windows of `length_s` at a `stride_s` over the record, `window_s = 0` and [`SENSOR`].
pub fn windows(lines: &[String], length_s: f64, stride_s: f64) -> Vec<Window> {
    let extra = format!("[averaging]\nwindow_s = 0\n{SENSOR}");
    let mut out = Vec::new();
    let mut start = 0.0;
    while start + length_s <= LENGTH_S + 1e-9 {
        out.push(window(lines, start, length_s, &extra));
        start += stride_s;
    }
    out
}

/// RMS error and mean σ of windows, degrees.
pub fn rms_and_mean_sigma(ws: &[Window]) -> (f64, f64) {
    let n = ws.len() as f64;
    let rms = (ws.iter().map(|w| w.error_deg().powi(2)).sum::<f64>() / n).sqrt();
    let sigma = ws.iter().map(Window::sigma_deg).sum::<f64>() / n;
    (rms, sigma)
}
