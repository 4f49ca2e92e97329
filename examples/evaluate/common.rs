//! What every section shares: the estimator's settings, the run loops through the real path,
//! the statistics, and the report the sections write into.

use bytes::BytesMut;
use gyrolat::estimator::{ConvergedBy, Estimate, Estimator, EstimatorConfig};
use gyrolat::frame::kvh::{self, KvhFormat, KvhSettings};
use gyrolat::frame::{SerialCodec, SerialProtocol};
use gyrolat::physics::{self, EARTH_RATE_RAD_S};
use gyrolat::sim::{Grade, ImuSpec, Scenario, Simulator};
use std::fmt::Write as _;

/// Sample rate of the simulated IMU. White-noise statistics of the window means do not depend
/// on it; a low rate keeps the evaluation short.
pub(crate) const RATE_HZ: f64 = 20.0;
/// Where the evaluation writes `results.md` and its plots.
pub(crate) const OUT: &str = "docs/accuracy";

/// The datasheet floors under a run's σ.
#[derive(Clone, Copy, PartialEq)]
pub(crate) enum Floors {
    /// The white noise only: for white-noise IMUs.
    White,
    /// The white noise and the bias instability.
    WithBias,
}

/// The estimator settings of a deployed daemon for a grade: the datasheet figures as floors
/// ([`Floors::WithBias`] adds the bias instability), a window since the last reset.
pub(crate) fn config(grade: Grade, floors: Floors) -> EstimatorConfig {
    let sheet = grade.datasheet();
    // The model's IMUs have no turn-on bias unless a section gives them one.
    let c = EstimatorConfig {
        window_s: 0.0,
        ..EstimatorConfig::for_calibrated_imu().with_datasheet(sheet)
    };
    if floors == Floors::WithBias {
        c
    } else {
        EstimatorConfig {
            gyro_bias_instability: 0.0,
            accel_bias_instability: 0.0,
            ..c
        }
    }
}

/// One simulated session through encode → decode → calibrate → estimate; `observe` sees the
/// estimate after every second of data.
pub(crate) fn session(
    spec: ImuSpec,
    scenario: Scenario,
    seed: u64,
    est: EstimatorConfig,
    duration_s: f64,
    observe: impl FnMut(f64, &Estimate),
) {
    session_at(RATE_HZ, spec, scenario, seed, est, duration_s, observe);
}

/// [`session`] at `rate_hz`.
pub(crate) fn session_at(
    rate_hz: f64,
    spec: ImuSpec,
    scenario: Scenario,
    seed: u64,
    est: EstimatorConfig,
    duration_s: f64,
    mut observe: impl FnMut(f64, &Estimate),
) {
    let settings = KvhSettings {
        rate_hz,
        ..KvhSettings::default()
    };
    let mut sim = Simulator::new(spec, scenario, rate_hz, seed);
    let mut codec = SerialCodec::new(&SerialProtocol::Kvh1750(settings.clone()));
    let mut estimator = Estimator::new(est);
    let mut bytes = Vec::new();
    let mut buf = BytesMut::new();
    let per_second = rate_hz as usize;
    let mut k = 0u64;
    for second in 1..=(duration_s as usize) {
        bytes.clear();
        for _ in 0..per_second {
            encode_next(&mut sim, &settings, k, &mut bytes);
            k += 1;
        }
        buf.extend_from_slice(&bytes);
        estimator.feed(codec.records(&mut buf));
        observe(second as f64, &estimator.estimate());
    }
    assert_eq!(
        codec.counts().bad(),
        0,
        "the codec rejected simulated frames"
    );
}

/// The simulator's next sample as the `k`-th KVH 1750 Format A frame, onto `bytes`.
pub(crate) fn encode_next(
    sim: &mut Simulator,
    settings: &KvhSettings,
    k: u64,
    bytes: &mut Vec<u8>,
) {
    kvh::encode(
        &sim.next_sample(),
        settings,
        KvhFormat::A,
        (k % 128) as u8,
        bytes,
    );
}

/// `f(i)` for i in 0..n on two threads, in index order.
pub(crate) fn par_map<T: Send>(n: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    let threads = std::thread::available_parallelism()
        .map_or(2, |p| p.get())
        .min(8);
    let mut slots: Vec<Option<T>> = (0..n).map(|_| None).collect();
    std::thread::scope(|s| {
        let chunks: Vec<_> = slots
            .chunks_mut(n.div_ceil(threads).max(1))
            .enumerate()
            .collect();
        let size = n.div_ceil(threads).max(1);
        for (c, chunk) in chunks {
            let f = &f;
            s.spawn(move || {
                for (j, slot) in chunk.iter_mut().enumerate() {
                    *slot = Some(f(c * size + j));
                }
            });
        }
    });
    slots
        .into_iter()
        .map(|x| x.expect("every slot filled"))
        .collect()
}

/// A seeded random attitude: each run sees the IMU mounted differently.
pub(crate) fn attitude(seed: u64) -> (f64, f64, f64) {
    let u = |k: u64| {
        ((seed.wrapping_add(k).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 11) as f64)
            / (1u64 << 53) as f64
    };
    (u(1) * 60.0 - 30.0, u(2) * 60.0 - 30.0, u(3) * 360.0)
}

/// A seeded latitude, 5–75° in either hemisphere (north for even seeds).
pub(crate) fn site_latitude(seed: u64) -> f64 {
    let u = (seed.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64;
    (5.0 + 70.0 * u) * if seed.is_multiple_of(2) { 1.0 } else { -1.0 }
}

/// The root mean square of `xs`.
pub(crate) fn rms(xs: &[f64]) -> f64 {
    (xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64).sqrt()
}

/// The mean of `xs`.
pub(crate) fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len() as f64
}

/// The error function (Abramowitz and Stegun 7.1.26, |error| < 1.5e-7).
pub(crate) fn erf(x: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
    let y = 1.0
        - (((((1.061_405_429 * t - 1.453_152_027) * t) + 1.421_413_741) * t - 0.284_496_736) * t
            + 0.254_829_592)
            * t
            * (-x * x).exp();
    y.copysign(x)
}

/// The Cramér–Rao bound of METHOD.md §4 for white noise, degrees.
pub(crate) fn bound_deg(grade: Grade, t: f64, lat: f64) -> f64 {
    let spec = ImuSpec::white_only(grade);
    let g = physics::normal_gravity(lat.to_radians(), 0.0);
    ((spec.gyro.white / EARTH_RATE_RAD_S).powi(2) / t + (spec.accel.white / g).powi(2) / t)
        .sqrt()
        .to_degrees()
}

/// A run's first `converged` report: its time, seconds, its latitude error and σ, degrees, and
/// why it came.
pub(crate) type FirstConverged = (f64, f64, f64, ConvergedBy);

/// What the first `converged` reports of some runs say together.
pub(crate) struct Firsts {
    /// How many of the runs converged.
    pub(crate) count: usize,
    /// The median time to it, seconds, as written in a table (`—` when none converged).
    pub(crate) median_s: String,
    /// How many converged by the floor.
    pub(crate) by_floor: usize,
    /// How many had their error within 2σ then.
    pub(crate) within_2_sigma: usize,
    /// The RMS error then, degrees.
    pub(crate) rms_deg: f64,
    /// The mean σ then, degrees.
    pub(crate) mean_sigma_deg: f64,
}

impl Firsts {
    /// The first `converged` reports of the runs that converged.
    pub(crate) fn of(firsts: &[FirstConverged]) -> Firsts {
        let mut times: Vec<f64> = firsts.iter().map(|f| f.0).collect();
        times.sort_by(f64::total_cmp);
        Firsts {
            count: firsts.len(),
            median_s: times
                .get(times.len() / 2)
                .map_or("—".into(), |t| format!("{t:.0}")),
            by_floor: firsts.iter().filter(|f| f.3 == ConvergedBy::Floor).count(),
            within_2_sigma: firsts.iter().filter(|f| f.1.abs() <= 2.0 * f.2).count(),
            rms_deg: rms(&firsts.iter().map(|f| f.1).collect::<Vec<_>>()),
            mean_sigma_deg: mean(&firsts.iter().map(|f| f.2).collect::<Vec<_>>()),
        }
    }
}

/// An acceptance figure: what it checks, the value found, and whether it passed.
pub(crate) struct Check {
    name: String,
    value: String,
    pass: bool,
}

/// What the sections write: the markdown of `results.md`, and the acceptance checks.
pub(crate) struct Report {
    /// The markdown so far.
    pub(crate) md: String,
    checks: Vec<Check>,
    /// Section (g)'s σ / RMS of the record's model at 300 and 600 s, for section (j).
    pub(crate) model_ratios: Option<[f64; 2]>,
}

impl Report {
    /// An empty report.
    pub(crate) fn new() -> Report {
        Report {
            md: String::new(),
            checks: Vec::new(),
            model_ratios: None,
        }
    }

    /// Records an acceptance check.
    pub(crate) fn check(&mut self, name: impl Into<String>, value: String, pass: bool) {
        self.checks.push(Check {
            name: name.into(),
            value,
            pass,
        });
    }

    /// Writes the acceptance table of every check so far.
    pub(crate) fn write_acceptance(&mut self) {
        let _ = writeln!(
            self.md,
            "## Acceptance\n\n| check | value | |\n|---|---|---|"
        );
        for c in &self.checks {
            let _ = writeln!(
                self.md,
                "| {} | {} | {} |",
                c.name,
                c.value,
                if c.pass { "pass" } else { "**FAIL**" }
            );
        }
    }

    /// Whether any check failed.
    pub(crate) fn failed(&self) -> bool {
        self.checks.iter().any(|c| !c.pass)
    }
}
