//! A month of data: the estimator fed 30 days of a 200 Hz navigation IMU on a still base
//! (5.2 × 10⁸ samples from the simulator at full speed), with `window_s = 0` and with a 600 s
//! sliding window. Reports the latitude and σ at the end, against a reference that sums the
//! same samples in compensated (Neumaier) arithmetic (window 0) or a fresh estimator fed only the
//! last 600 s (window 600), the resident memory at day 1 and at the end, and the time.
//!
//!     cargo bench --bench month                          # 30 days, both windows (minutes)
//!     GYROLAT_MONTH_DAYS=2 cargo bench --bench month     # a shorter try
//!
//! A benchmark, not a test: it reports, and exits 1 only if a check fails (the agreement
//! within 1e-6°, the memory within 1 %).

use gyrolat::Sample;
use gyrolat::estimator::{Estimator, EstimatorConfig};
use gyrolat::physics;
use gyrolat::sim::{Grade, ImuSpec, Scenario, Simulator};
use nalgebra::Vector3;
use std::collections::VecDeque;
use std::time::Instant;

const RATE_HZ: f64 = 200.0;
const LATITUDE_DEG: f64 = 50.45;
/// Samples fed at a time.
const CHUNK: usize = 20_000;
const DAY_S: f64 = 86_400.0;

/// A compensated sum (Neumaier's variant of Kahan's): the reference the estimator's plain sums
/// are held to.
#[derive(Clone, Copy, Default)]
struct Neumaier {
    sum: f64,
    c: f64,
}

impl Neumaier {
    fn add(&mut self, x: f64) {
        let t = self.sum + x;
        if self.sum.abs() >= x.abs() {
            self.c += (self.sum - t) + x;
        } else {
            self.c += (x - t) + self.sum;
        }
        self.sum = t;
    }

    fn value(&self) -> f64 {
        self.sum + self.c
    }
}

/// This process's resident and peak resident memory, KiB.
fn rss_kib() -> (u64, u64) {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .unwrap_or(0)
    };
    (field("VmRSS:"), field("VmHWM:"))
}

fn config(window_s: f64) -> EstimatorConfig {
    EstimatorConfig {
        window_s,
        ..EstimatorConfig::for_calibrated_imu().with_datasheet(Grade::Navigation.datasheet())
    }
}

/// One month-long run; true when its checks hold.
fn run(days: f64, window_s: f64) -> bool {
    let mut est = Estimator::new(config(window_s));
    // White noise only, so that the window's latitude is the atan2 form of its plain means (no
    // slow bias wander for the sway test to correct), which the reference can recompute.
    let mut sim = Simulator::new(
        ImuSpec::white_only(Grade::Navigation),
        Scenario::still(LATITUDE_DEG, 1.5, -2.0, 40.0),
        RATE_HZ,
        1,
    );
    let total = (days * DAY_S * RATE_HZ).round() as u64;
    let tail_len = (600.0 * RATE_HZ) as usize;
    let mut tail: VecDeque<Sample> = VecDeque::with_capacity(tail_len + CHUNK);
    let (mut w, mut f, mut t) = (
        [Neumaier::default(); 3],
        [Neumaier::default(); 3],
        Neumaier::default(),
    );
    let mut chunk = Vec::with_capacity(CHUNK);
    let start = Instant::now();
    let mut day1 = None;
    let mut fed = 0u64;
    while fed < total {
        chunk.clear();
        let n = CHUNK.min((total - fed) as usize);
        chunk.extend((0..n).map(|_| sim.next_sample()));
        est.extend(&chunk);
        for s in &chunk {
            for i in 0..3 {
                w[i].add(s.gyro[i] * s.dt_s);
                f[i].add(s.accel[i] * s.dt_s);
            }
            t.add(s.dt_s);
        }
        if window_s > 0.0 {
            tail.extend(chunk.iter().copied());
            while tail.len() > tail_len {
                tail.pop_front();
            }
        }
        fed += n as u64;
        if day1.is_none() && fed as f64 >= DAY_S * RATE_HZ {
            day1 = Some((rss_kib(), start.elapsed().as_secs_f64()));
        }
    }
    let elapsed = start.elapsed().as_secs_f64();
    let (rss_end, peak) = rss_kib();
    let ((rss_day1, _), day1_s) = day1.unwrap_or(((rss_end, peak), elapsed));
    let e = est.estimate();
    let (lat, sigma) = (
        e.lat_deg.unwrap_or(f64::NAN),
        e.sigma_deg.unwrap_or(f64::NAN),
    );
    let (what, reference) = if window_s > 0.0 {
        let mut fresh = Estimator::new(config(window_s));
        fresh.extend(tail.iter());
        (
            "a fresh estimator fed the last 600 s",
            fresh.estimate().lat_deg.unwrap_or(f64::NAN),
        )
    } else {
        let mean = |s: &[Neumaier; 3]| Vector3::from_fn(|i, _| s[i].value() / t.value());
        let sol = physics::solve(&mean(&w), &mean(&f)).expect("still data");
        ("the compensated sums' atan2", sol.latitude.to_degrees())
    };
    let agree = (lat - reference).abs();
    let memory = rss_end as f64 / rss_day1.max(1) as f64 - 1.0;
    println!(
        "window_s {window_s}: {fed} samples ({days} days at {RATE_HZ} Hz) in {elapsed:.0} s \
         ({:.1} M samples/s, day 1 at {day1_s:.0} s)",
        fed as f64 / elapsed / 1e6
    );
    println!(
        "  latitude {lat:.9}° (error {:+.2e}°), σ {sigma:.3e}°, window {:.0} s; against {what}: \
         {reference:.9}°, |Δ| {agree:.1e}°",
        lat - LATITUDE_DEG,
        e.window_s
    );
    println!(
        "  RSS day 1 {:.1} MiB, end {:.1} MiB ({:+.2} %), peak {:.1} MiB",
        rss_day1 as f64 / 1024.0,
        rss_end as f64 / 1024.0,
        memory * 100.0,
        peak as f64 / 1024.0
    );
    let ok = agree <= 1e-6 && memory.abs() <= 0.01;
    if !ok {
        println!("  CHECK FAILED: |Δ| ≤ 1e-6° and RSS within 1 % of day 1");
    }
    ok
}

fn main() {
    // `cargo bench` passes `--bench`; a filter that is not ours skips this benchmark.
    if std::env::args()
        .skip(1)
        .any(|a| !a.starts_with('-') && !"month".contains(&a))
    {
        return;
    }
    let days: f64 = std::env::var("GYROLAT_MONTH_DAYS")
        .ok()
        .and_then(|s| s.parse().ok())
        .filter(|d: &f64| d.is_finite() && *d > 0.0)
        .unwrap_or(30.0);
    let mut ok = true;
    for window_s in [0.0, 600.0] {
        ok &= run(days, window_s);
    }
    if !ok {
        std::process::exit(1);
    }
}
