//! The windowed latitude estimator (physics §2–§8, interface §3). Pure: samples and their time
//! come in as arguments; no clock, no I/O.
//!
//! Samples are summed into sub-blocks of [`motion::SUB_BLOCK_S`] (the motion detector's step),
//! sub-blocks into blocks of `block_s`, and blocks into a sliding window of `window_s` (or one
//! running sum since the last reset when `window_s` is 0). The latitude comes from the window
//! means by the atan2 form; its σ from the spread of the block means through the Jacobian of
//! physics §4, floored by the datasheet figures. The status machine is interface §3.

pub mod motion;
pub mod sway;
pub mod window;

use crate::calibration::Calibration;
use crate::physics::{self, Solution};
use crate::sample::{Record, Sample};
use motion::{MotionConfig, MotionDetector, SUB_BLOCK_S};
use nalgebra::Vector3;
use std::borrow::Borrow;
use std::collections::VecDeque;
use window::{Accum, BlockStats, EvenRun, VerticalBatches, vertical_turn};

/// Blocks needed before the estimator gives a latitude: two for a spread, one more so that the
/// first figure is not a two-point guess.
pub const MIN_BLOCKS: usize = 3;
/// How long a sample flagged invalid by the device keeps the `sensor_status` fault up, seconds
/// of device time.
pub const SENSOR_FAULT_HOLD_S: f64 = 1.0;
/// The scalar checks' tolerance widens by this many σ of the measured norm.
const CHECK_SIGMAS: f64 = 3.0;

/// Default `[averaging] window_s`.
pub const DEFAULT_WINDOW_S: f64 = 300.0;
/// Default `[averaging] block_s`.
pub const DEFAULT_BLOCK_S: f64 = 1.0;
/// Default `[averaging] min_duration_s`.
pub const DEFAULT_MIN_DURATION_S: f64 = 30.0;
/// Default `[convergence] target_sigma_deg`.
pub const DEFAULT_TARGET_SIGMA_DEG: f64 = 0.1;
/// Default `[sensor] gyro_arw_deg_rt_h` (a KVH 1750 class FOG).
pub const DEFAULT_GYRO_ARW_DEG_RT_H: f64 = 0.012;
/// Default `[sensor] gyro_bias_instability_deg_h`.
pub const DEFAULT_GYRO_BIAS_INSTABILITY_DEG_H: f64 = 0.05;
/// Default `[sensor] accel_vrw_m_s_rt_h`.
pub const DEFAULT_ACCEL_VRW_M_S_RT_H: f64 = 0.03;
/// Default `[sensor] accel_bias_instability_m_s2`.
pub const DEFAULT_ACCEL_BIAS_INSTABILITY_M_S2: f64 = 0.0005;
/// Default `[checks] earth_rate_tolerance_deg_h`.
pub const DEFAULT_EARTH_RATE_TOLERANCE_DEG_H: f64 = 1.0;
/// Default `[checks] gravity_tolerance_m_s2`.
pub const DEFAULT_GRAVITY_TOLERANCE_M_S2: f64 = 0.05;
/// Default `[checks] settle_s`.
pub const DEFAULT_SETTLE_S: f64 = 5.0;
/// Default `[checks] motion_deg`: an attitude change that is motion, not sway.
pub const DEFAULT_MOTION_DEG: f64 = 0.5;
/// Default `[checks] motion_m_s2`: a change of mean specific force that is motion.
pub const DEFAULT_MOTION_M_S2: f64 = 0.2;

/// The estimator's settings, in SI units (the config layer converts from the file's units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimatorConfig {
    /// Sliding window, seconds; 0 = everything since the last reset.
    pub window_s: f64,
    /// Block length for the data-driven noise estimate, seconds.
    pub block_s: f64,
    /// Never `converged` before this much still data, seconds.
    pub min_duration_s: f64,
    /// `converged` needs σ at or under this, radians.
    pub target_sigma: f64,
    /// Gyro angle random walk, rad/√s: a floor under the data-driven white-noise term.
    pub gyro_arw: f64,
    /// Gyro bias instability, rad/s: adds `(B_g/Ω)²` to σ².
    pub gyro_bias_instability: f64,
    /// Accelerometer velocity random walk, m/s/√s.
    pub accel_vrw: f64,
    /// Accelerometer bias instability, m/s²: adds `(B_a/g)²` to σ².
    pub accel_bias_instability: f64,
    /// `|ω̄|` may differ from Ω by this much (plus 3σ), rad/s.
    pub earth_rate_tolerance: f64,
    /// `|f̄|` may differ from normal gravity by this much (plus 3σ), m/s².
    pub gravity_tolerance: f64,
    /// Height for normal gravity, metres.
    pub height_m: f64,
    /// Still time after motion before averaging restarts, seconds.
    pub settle_s: f64,
    /// Attitude change that counts as motion, radians.
    pub motion_angle: f64,
    /// Change of mean specific force that counts as motion, m/s².
    pub motion_accel: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        EstimatorConfig {
            window_s: DEFAULT_WINDOW_S,
            block_s: DEFAULT_BLOCK_S,
            min_duration_s: DEFAULT_MIN_DURATION_S,
            target_sigma: DEFAULT_TARGET_SIGMA_DEG.to_radians(),
            gyro_arw: physics::arw_deg_rt_h_to_rad_rt_s(DEFAULT_GYRO_ARW_DEG_RT_H),
            gyro_bias_instability: physics::deg_h_to_rad_s(DEFAULT_GYRO_BIAS_INSTABILITY_DEG_H),
            accel_vrw: physics::vrw_m_s_rt_h_to_m_s_rt_s(DEFAULT_ACCEL_VRW_M_S_RT_H),
            accel_bias_instability: DEFAULT_ACCEL_BIAS_INSTABILITY_M_S2,
            earth_rate_tolerance: physics::deg_h_to_rad_s(DEFAULT_EARTH_RATE_TOLERANCE_DEG_H),
            gravity_tolerance: DEFAULT_GRAVITY_TOLERANCE_M_S2,
            height_m: 0.0,
            settle_s: DEFAULT_SETTLE_S,
            motion_angle: DEFAULT_MOTION_DEG.to_radians(),
            motion_accel: DEFAULT_MOTION_M_S2,
        }
    }
}

impl EstimatorConfig {
    /// This config with no datasheet floors: σ from the data alone.
    pub fn without_floors(self) -> Self {
        EstimatorConfig {
            gyro_arw: 0.0,
            gyro_bias_instability: 0.0,
            accel_vrw: 0.0,
            accel_bias_instability: 0.0,
            ..self
        }
    }
}

/// The convergence status of interface §3.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// No valid frames.
    NoData,
    /// Motion detected; the window was dropped.
    Moving,
    /// Averaging; σ above target or `min_duration_s` not reached.
    Converging,
    /// σ at or under target, still for at least `min_duration_s`, checks pass.
    Converged,
    /// A scalar check or the sensor's own status fails.
    Fault,
}

impl Status {
    /// The protocol's name for it.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::NoData => "no_data",
            Status::Moving => "moving",
            Status::Converging => "converging",
            Status::Converged => "converged",
            Status::Fault => "fault",
        }
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A failing check.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Fault {
    /// `|ω̄|` is not the Earth rate.
    EarthRate = 1,
    /// `|f̄|` is not normal gravity.
    Gravity = 2,
    /// The device flags a channel invalid, or its built-in test fails.
    SensorStatus = 4,
    /// The source has gone silent (set by the daemon, which has the clock).
    Stale = 8,
}

impl Fault {
    /// Every fault, in the order they are reported.
    pub const ALL: [Fault; 4] = [
        Fault::EarthRate,
        Fault::Gravity,
        Fault::SensorStatus,
        Fault::Stale,
    ];

    /// The protocol's name for it.
    pub fn as_str(self) -> &'static str {
        match self {
            Fault::EarthRate => "earth_rate",
            Fault::Gravity => "gravity",
            Fault::SensorStatus => "sensor_status",
            Fault::Stale => "stale",
        }
    }
}

/// A set of [`Fault`]s.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Faults(u8);

impl Faults {
    /// Adds a fault.
    pub fn insert(&mut self, fault: Fault) {
        self.0 |= fault as u8;
    }

    /// Whether the set holds `fault`.
    pub fn contains(self, fault: Fault) -> bool {
        self.0 & fault as u8 != 0
    }

    /// True when no check fails.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// The faults in the set.
    pub fn iter(self) -> impl Iterator<Item = Fault> {
        Fault::ALL.into_iter().filter(move |f| self.contains(*f))
    }
}

/// What the estimator knows now.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// The convergence status.
    pub status: Status,
    /// Latitude, degrees north positive, atan2 form.
    pub lat_deg: Option<f64>,
    /// 1-σ uncertainty of `lat_deg`, degrees.
    pub sigma_deg: Option<f64>,
    /// Seconds of still data behind the estimate.
    pub window_s: f64,
    /// Samples behind the estimate.
    pub samples: u64,
    /// Estimated seconds until `converged`; `None` if unknown or unreachable.
    pub eta_s: Option<f64>,
    /// `|ω̄|`, °/h.
    pub earth_rate_deg_h: Option<f64>,
    /// `|f̄|`, m/s².
    pub gravity_m_s2: Option<f64>,
    /// Failing checks.
    pub faults: Faults,
    /// Latitude by the paper's form (nominal constants), degrees; `None` where undefined.
    pub paper_lat_deg: Option<f64>,
    /// Roll of the body, degrees (physics §9).
    pub roll_deg: Option<f64>,
    /// Pitch of the body, degrees.
    pub pitch_deg: Option<f64>,
    /// True heading of the body x-axis, degrees, 0…360; `None` at a pole.
    pub heading_deg: Option<f64>,
    /// 1-σ of roll and pitch, degrees: the accelerometers' horizontal noise over g.
    pub tilt_sigma_deg: Option<f64>,
    /// 1-σ of the heading, degrees: the east gyro noise (and bias floor) over the horizontal
    /// Earth rate `Ω cos φ`, so poor near the poles (physics §9).
    pub heading_sigma_deg: Option<f64>,
    /// The window sways (wind on a parked vehicle) and the estimate is sway-compensated.
    pub sway: bool,
}

impl Estimate {
    /// The estimate before any data.
    pub const EMPTY: Estimate = Estimate {
        status: Status::NoData,
        lat_deg: None,
        sigma_deg: None,
        window_s: 0.0,
        samples: 0,
        eta_s: None,
        earth_rate_deg_h: None,
        gravity_m_s2: None,
        faults: Faults(0),
        paper_lat_deg: None,
        roll_deg: None,
        pitch_deg: None,
        heading_deg: None,
        tilt_sigma_deg: None,
        heading_sigma_deg: None,
        sway: false,
    };
}

/// Whether averaging is on, or suspended by motion.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    Averaging,
    /// Motion seen; `still_s` seconds of still data since.
    Settling {
        still_s: f64,
    },
}

/// What [`Estimator`]'s per-sample loops hold in locals and write back when they call out.
#[derive(Clone, Copy)]
struct Cursor {
    run: EvenRun,
    seen: u64,
    latest: f64,
}

/// The windowed latitude estimator.
#[derive(Clone, Debug)]
pub struct Estimator {
    config: EstimatorConfig,
    /// Applied to each sub-block's sums (calibration is linear), not to each sample.
    calibration: Calibration,
    /// Sub-block being filled, uncalibrated: the sums before `run`.
    sub: Accum,
    /// The samples since, which all have one interval, summed apart (see [`EvenRun`]).
    run: EvenRun,
    sub_close: f64,
    /// Block being filled from sub-blocks.
    block: Accum,
    block_close: f64,
    /// Completed blocks of a sliding window (empty when the window is unbounded), each with its
    /// [`vertical_turn`], kept so that the sway analysis's batches cost a pass of additions,
    /// not a vertical per block held at every block close.
    blocks: VecDeque<(Accum, f64)>,
    /// Statistics of the window's blocks.
    stats: BlockStats,
    /// Block closes since `stats` was last recomputed from the blocks (sliding window).
    since_recompute: usize,
    /// The vertical noise batches of an unbounded window (a sliding one makes them from its
    /// blocks' vertical turns when it needs them: only under sway).
    vertical: VerticalBatches,
    motion: MotionDetector,
    phase: Phase,
    /// Body-axes Earth rate from the last window with an estimate, for the motion detector.
    earth_rate_body: Vector3<f64>,
    /// Samples accepted since the last reset.
    seen: u64,
    /// Samples refused: not finite or no weight.
    rejected: u64,
    /// Device time up to which `sensor_status` is raised.
    sensor_fault_until: f64,
    /// The device's last built-in test failed.
    bit_failed: bool,
    latest_time: f64,
    /// The window part of the estimate, computed when a block completes.
    solved: Estimate,
    current: Estimate,
}

impl Estimator {
    /// A new estimator. `config` must be valid (positive block, non-negative window, ...), as
    /// the config layer ensures.
    pub fn new(config: EstimatorConfig) -> Self {
        let sub_s = SUB_BLOCK_S.min(config.block_s);
        // Close a run once its seconds reach the length, allowing for rounding in Σ dt.
        let close = |len: f64| len * (1.0 - 1e-9);
        let capacity = if config.window_s > 0.0 {
            (config.window_s / config.block_s).ceil() as usize + 2
        } else {
            0
        };
        Estimator {
            calibration: Calibration::IDENTITY,
            sub: Accum::default(),
            run: EvenRun::default(),
            sub_close: close(sub_s),
            block: Accum::default(),
            block_close: close(config.block_s),
            blocks: VecDeque::with_capacity(capacity),
            stats: BlockStats::default(),
            since_recompute: 0,
            vertical: VerticalBatches::default(),
            motion: MotionDetector::new(
                MotionConfig {
                    angle_rad: config.motion_angle,
                    accel_m_s2: config.motion_accel,
                    gyro_arw: config.gyro_arw,
                    accel_vrw: config.accel_vrw,
                },
                sub_s,
            ),
            phase: Phase::Averaging,
            earth_rate_body: Vector3::zeros(),
            seen: 0,
            rejected: 0,
            sensor_fault_until: f64::NEG_INFINITY,
            bit_failed: false,
            latest_time: f64::NEG_INFINITY,
            solved: Estimate::EMPTY,
            current: Estimate::EMPTY,
            config,
        }
    }

    /// The same estimator, taking decoded samples and applying `calibration` (physics §6).
    pub fn with_calibration(mut self, calibration: Calibration) -> Self {
        self.calibration = calibration;
        self
    }

    /// The settings.
    pub fn config(&self) -> &EstimatorConfig {
        &self.config
    }

    /// Adds what a decoder yields, in order: runs of samples go to [`Estimator::extend`]
    /// together, and a built-in-test verdict between them to [`Estimator::push_self_test`].
    /// Records by value (straight from a decoder) or borrowed (a batch).
    pub fn feed<R: Borrow<Record>>(&mut self, records: impl IntoIterator<Item = R>) {
        let mut records = records.into_iter();
        let mut verdict = None;
        loop {
            // Samples up to the next self-test report, which ends the run.
            let run = std::iter::from_fn(|| match *records.next()?.borrow() {
                Record::Sample(s) => Some(s),
                Record::SelfTest { passed } => {
                    verdict = Some(passed);
                    None
                }
            });
            self.extend(run);
            match verdict.take() {
                Some(passed) => self.push_self_test(passed),
                None => return,
            }
        }
    }

    /// Adds one decoded sample (calibrated here, in the sums: see [`Estimator::with_calibration`]).
    pub fn push(&mut self, s: &Sample) {
        self.extend(std::iter::once(s));
    }

    /// Adds a run of decoded samples, borrowed from a batch or by value straight from a
    /// decoder. The run being summed ([`EvenRun`]) lives in locals for the call, so its sums can
    /// stay in registers instead of going through memory at every sample: this is the
    /// per-sample path.
    pub fn extend<S: Borrow<Sample>>(&mut self, samples: impl IntoIterator<Item = S>) {
        let mut c = self.cursor();
        for s in samples {
            let s = s.borrow();
            // A sample that would poison the window (NaN, infinity, no weight) is refused
            // rather than averaged. Non-short-circuit `&`: seven independent tests, no chain of
            // additions or branches.
            let (g, a) = (&s.gyro, &s.accel);
            let finite = g.x.is_finite()
                & g.y.is_finite()
                & g.z.is_finite()
                & a.x.is_finite()
                & a.y.is_finite()
                & a.z.is_finite()
                & s.dt_s.is_finite();
            if !(finite & (s.dt_s > 0.0)) {
                self.rejected += 1;
                continue;
            }
            c.latest = s.time_s;
            if !s.status.all_valid() {
                self.sensor_fault_until = s.time_s + SENSOR_FAULT_HOLD_S;
                if !self.current.faults.contains(Fault::SensorStatus) {
                    self.put(&c);
                    self.refresh();
                }
                continue;
            }
            self.accept(&mut c, s.dt_s, &s.gyro, &s.accel);
        }
        self.put(&c);
    }

    /// The state the per-sample loops keep in locals, so that it stays in registers.
    #[inline(always)]
    fn cursor(&self) -> Cursor {
        Cursor {
            run: self.run,
            seen: self.seen,
            latest: self.latest_time,
        }
    }

    /// Writes back what [`Estimator::cursor`] took.
    #[inline(always)]
    fn put(&mut self, c: &Cursor) {
        (self.run, self.seen, self.latest_time) = (c.run, c.seen, c.latest);
    }

    /// Sums one usable sample of interval `dt` into the run in `c` (held by the caller's loop;
    /// `c.latest` already its time) and closes the sub-block when full.
    #[inline(always)]
    fn accept(&mut self, c: &mut Cursor, dt: f64, gyro: &Vector3<f64>, accel: &Vector3<f64>) {
        if dt == c.run.dt {
            c.run.add(gyro, accel);
        } else {
            // A new interval ends the run, and this sample is summed on its own, so that
            // intervals that change at every sample (a text source's time steps) cost no more
            // than summing each; the run of the new interval starts with the next sample.
            c.run.end_into(&mut self.sub);
            c.run = EvenRun::of(dt);
            self.sub.add(dt, gyro, accel);
        }
        c.seen += 1;
        if c.run.weight_after(&self.sub, c.run.samples) >= self.sub_close {
            self.close_run(c);
        } else if c.seen == 1 {
            self.put(c);
            self.refresh();
        }
    }

    /// Ends the run in `c` into the sub-block, which is full, and closes it.
    #[cold]
    fn close_run(&mut self, c: &mut Cursor) {
        c.run.end_into(&mut self.sub);
        self.put(c);
        self.close_sub();
    }

    /// Records the device's built-in-test result: a failure raises `sensor_status` until a
    /// passing one.
    pub fn push_self_test(&mut self, passed: bool) {
        self.bit_failed = !passed;
        self.refresh();
    }

    /// Drops everything averaged so far; averaging restarts with the next sample.
    pub fn reset(&mut self) {
        self.sub = Accum::default();
        self.run = EvenRun::default();
        self.drop_window();
        self.motion.clear();
        self.phase = Phase::Averaging;
        self.seen = 0;
        self.refresh();
    }

    /// The current estimate.
    pub fn estimate(&self) -> Estimate {
        self.current
    }

    /// The current status (cheap: for change detection after every batch of samples).
    pub fn status(&self) -> Status {
        self.current.status
    }

    /// Completed blocks held in memory: O(window / block), whatever the sample rate.
    pub fn blocks_held(&self) -> usize {
        self.blocks.len()
    }

    /// Capacity of the block store, in blocks: it is allocated once and never grows.
    pub fn blocks_capacity(&self) -> usize {
        self.blocks.capacity()
    }

    /// Samples refused as not finite or weightless since the estimator was made.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    #[inline(never)]
    fn close_sub(&mut self) {
        let sub = std::mem::take(&mut self.sub).calibrated(&self.calibration);
        if self.motion.check(&sub, &self.earth_rate_body) {
            self.drop_window();
            self.phase = Phase::Settling { still_s: 0.0 };
            self.refresh();
            return;
        }
        match &mut self.phase {
            Phase::Settling { still_s } => {
                *still_s += sub.weight;
                if *still_s >= self.config.settle_s {
                    self.phase = Phase::Averaging;
                    self.refresh();
                }
            }
            Phase::Averaging => {
                self.block.merge(&sub);
                if self.block.weight >= self.block_close {
                    self.close_block();
                } else {
                    self.refresh();
                }
            }
        }
    }

    fn close_block(&mut self) {
        let block = std::mem::take(&mut self.block);
        self.stats.push(&block);
        if self.config.window_s > 0.0 {
            self.blocks.push_back((block, vertical_turn(&block)));
            // Slide: the oldest blocks go while the rest still fill the window. Removal is the
            // inverse of adding, O(1); a recompute from the blocks once per window length keeps
            // rounding from building up, at O(1) per block on average.
            while let Some((front, _)) = self.blocks.front() {
                if self.stats.weight - front.weight < self.config.window_s * (1.0 - 1e-9) {
                    break;
                }
                let front = *front;
                self.stats.remove_front(&front);
                self.blocks.pop_front();
            }
            self.since_recompute += 1;
            if self.since_recompute >= self.blocks.capacity() {
                self.stats = BlockStats::of(self.blocks.iter().map(|(b, _)| b));
                self.since_recompute = 0;
            }
        } else {
            self.vertical.push(block.weight, vertical_turn(&block));
        }
        self.solve();
        self.refresh();
    }

    fn drop_window(&mut self) {
        self.block = Accum::default();
        self.blocks.clear();
        self.stats = BlockStats::default();
        self.vertical = VerticalBatches::default();
        self.solved = Estimate::EMPTY;
    }

    /// Recomputes the window's latitude, σ and checks from the block statistics.
    fn solve(&mut self) {
        let stats = &self.stats;
        let mut e = Estimate {
            window_s: stats.weight,
            samples: stats.samples,
            ..Estimate::EMPTY
        };
        let (Some(cov), true) = (stats.covariance_of_mean(), stats.blocks >= MIN_BLOCKS) else {
            self.solved = e;
            return;
        };
        let m = stats.mean();
        let mut omega = Vector3::new(m[0], m[1], m[2]);
        let f = Vector3::new(m[3], m[4], m[5]);
        let Ok(mut sol) = physics::solve(&omega, &f) else {
            // All-zero means: no sensible vectors at all. Both checks fail.
            e.faults.insert(Fault::EarthRate);
            e.faults.insert(Fault::Gravity);
            self.solved = e;
            return;
        };
        let c = &self.config;
        let t = stats.weight;
        let accel_up_var =
            (sol.up.transpose() * cov.fixed_view::<3, 3>(3, 3) * sol.up)[(0, 0)].max(0.0);
        let (blocks, unbounded) = (&self.blocks, &self.vertical);
        let batch_variance = || {
            if c.window_s > 0.0 {
                VerticalBatches::of(blocks.iter().map(|(b, turn)| (b.weight, *turn)))
                    .variance_of_mean()
            } else {
                unbounded.variance_of_mean()
            }
        };
        let sway = sway::analyse(
            stats,
            batch_variance,
            &omega,
            &sol.up,
            sol.gravity,
            accel_up_var,
        )
        .filter(|s| s.swaying());
        if let Some(s) = &sway
            && let Ok(corrected) = physics::solve(&(omega + s.correction), &f)
        {
            omega += s.correction;
            sol = corrected;
        }
        self.earth_rate_body = omega;

        // σ² = max(data, datasheet white noise) + bias-instability floor (physics §4). The data
        // part is the block spread through the Jacobian, or, under sway, the sway-proof noise
        // levels through the corrected estimator.
        let j = sol.jacobian();
        let data = match &sway {
            None => (j.transpose() * cov * j)[(0, 0)].max(0.0),
            Some(s) => {
                let (cos, sin) = (sol.latitude.cos(), sol.latitude.sin());
                (cos * cos * s.vertical_var + sin * sin * s.horizontal_var) / sol.earth_rate.powi(2)
                    + accel_up_var / sol.gravity.powi(2)
            }
        };
        let white =
            (c.gyro_arw / sol.earth_rate).powi(2) / t + (c.accel_vrw / sol.gravity).powi(2) / t;
        let floor = (c.gyro_bias_instability / sol.earth_rate).powi(2)
            + (c.accel_bias_instability / sol.gravity).powi(2);
        let white_var = data.max(white);
        let sigma = (white_var + floor).sqrt();
        e.sway = sway.is_some();

        e.faults = scalar_checks(&sol, &omega, &cov, c);
        e.lat_deg = Some(sol.latitude.to_degrees());
        e.sigma_deg = Some(sigma.to_degrees());
        e.earth_rate_deg_h = Some(physics::rad_s_to_deg_h(sol.earth_rate));
        e.gravity_m_s2 = Some(sol.gravity);
        e.paper_lat_deg = physics::solve_paper(&omega, &f).ok().map(f64::to_degrees);
        let att = sol.attitude();
        e.roll_deg = Some(att.roll.to_degrees());
        e.pitch_deg = Some(att.pitch.to_degrees());
        e.heading_deg = att.heading.map(f64::to_degrees);
        // Physics §9: heading error ≈ δω_east / (Ω cos φ); tilt error ≈ δf_horizontal / g.
        let east = sol.north.cross(&sol.up);
        let var_east = (east.transpose() * cov.fixed_view::<3, 3>(0, 0) * east)[(0, 0)].max(0.0);
        let var_north_f =
            (sol.north.transpose() * cov.fixed_view::<3, 3>(3, 3) * sol.north)[(0, 0)].max(0.0);
        let var_east_f = (east.transpose() * cov.fixed_view::<3, 3>(3, 3) * east)[(0, 0)].max(0.0);
        e.tilt_sigma_deg = Some((var_north_f.max(var_east_f).sqrt() / sol.gravity).to_degrees());
        e.heading_sigma_deg = att.heading.map(|_| {
            ((var_east + c.gyro_bias_instability.powi(2)).sqrt() / sol.horizontal_rate).to_degrees()
        });
        e.eta_s = eta(t, white_var, floor, c);
        self.solved = e;
    }

    /// Recomputes the current estimate's status and faults from the solved window and the
    /// estimator's state.
    fn refresh(&mut self) {
        let mut e = match self.phase {
            Phase::Averaging => self.solved,
            Phase::Settling { .. } => Estimate::EMPTY,
        };
        if self.latest_time < self.sensor_fault_until || self.bit_failed {
            e.faults.insert(Fault::SensorStatus);
        }
        e.status = if e.faults.contains(Fault::SensorStatus) {
            Status::Fault
        } else if let Phase::Settling { .. } = self.phase {
            Status::Moving
        } else if !e.faults.is_empty() {
            Status::Fault
        } else if self.seen == 0 {
            Status::NoData
        } else {
            match e.sigma_deg {
                Some(s)
                    if s <= self.config.target_sigma.to_degrees()
                        && e.window_s >= self.config.min_duration_s * (1.0 - 1e-9) =>
                {
                    Status::Converged
                }
                _ => Status::Converging,
            }
        };
        if e.status != Status::Converging {
            e.eta_s = if e.status == Status::Converged {
                Some(0.0)
            } else {
                None
            };
        }
        self.current = e;
    }
}

/// The scalar checks of physics §7: `|ω̄|` against Ω and `|f̄|` against normal gravity, each with
/// its tolerance widened by 3σ of the measured norm.
fn scalar_checks(
    sol: &Solution,
    omega: &Vector3<f64>,
    cov: &window::Mat6,
    c: &EstimatorConfig,
) -> Faults {
    let mut faults = Faults::default();
    let w_hat = omega / sol.earth_rate;
    let u = sol.up;
    let var_w = (w_hat.transpose() * cov.fixed_view::<3, 3>(0, 0) * w_hat)[(0, 0)].max(0.0);
    let var_f = (u.transpose() * cov.fixed_view::<3, 3>(3, 3) * u)[(0, 0)].max(0.0);
    if (sol.earth_rate - physics::EARTH_RATE_RAD_S).abs()
        > c.earth_rate_tolerance + CHECK_SIGMAS * var_w.sqrt()
    {
        faults.insert(Fault::EarthRate);
    }
    let gamma = physics::normal_gravity(sol.latitude, c.height_m);
    if (sol.gravity - gamma).abs() > c.gravity_tolerance + CHECK_SIGMAS * var_f.sqrt() {
        faults.insert(Fault::Gravity);
    }
    faults
}

/// Seconds until σ reaches the target, from the white-noise part falling as 1/T; `None` when
/// the floor is at or over the target or the window is too short to get there.
fn eta(t: f64, white_var: f64, floor: f64, c: &EstimatorConfig) -> Option<f64> {
    let target = c.target_sigma.powi(2);
    if floor >= target {
        return None;
    }
    let needed = if white_var + floor <= target {
        t
    } else {
        t * white_var / (target - floor)
    };
    if c.window_s > 0.0 && needed > c.window_s {
        return None;
    }
    Some((needed.max(c.min_duration_s) - t).max(0.0))
}

#[cfg(test)]
mod tests;
