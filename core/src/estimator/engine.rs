//! [`Estimator`]: the per-sample loop, sub-block and block closes, the status machine, and going
//! on after a restart (what it carries over and what it tests: `checkpoint`).

use super::checkpoint::{Carried, Checkpoint, Probation, Refused, Resumed, Verdict};
use super::config::{EstimatorConfig, MIN_BLOCKS};
use super::motion::{MotionConfig, MotionDetector, SUB_BLOCK_S};
use super::positions::{self, Positions};
use super::solve;
use super::sums::{Accum, EvenRun};
use super::window::Window;
use crate::calibration::Calibration;
use crate::sample::{Record, SENSOR_FAULT_HOLD_S, Sample};
use gyrolat_proto::{ConvergedBy, Estimate, Fault, Status};
use nalgebra::Vector3;
use std::borrow::Borrow;

/// Advice, once given or withdrawn, stands for at least this many seconds of device time.
pub(crate) const ADVICE_HOLD_S: f64 = 60.0;

/// Whether averaging is on, or suspended by motion.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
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
    /// The completed blocks behind the estimate.
    window: Window,
    motion: MotionDetector,
    phase: Phase,
    /// Body-axes Earth rate from the last window with an estimate, for the motion detector.
    earth_rate_body: Vector3<f64>,
    /// The still positions kept across moves.
    positions: Positions,
    /// Samples accepted since the last reset.
    seen: u64,
    /// Samples refused: not finite or no weight.
    #[cfg(test)]
    rejected: u64,
    /// Device time up to which `sensor_status` is raised.
    sensor_fault_until: f64,
    /// The device's last built-in test failed.
    bit_failed: bool,
    latest_time: f64,
    /// The advice standing (a turn, degrees), and the device time it was last changed.
    advice: (Option<f64>, f64),
    /// What the caller knows of the source.
    source: SourceState,
    /// The window part of the estimate, computed when a block completes.
    solved: Estimate,
    current: Estimate,
    /// Seconds carried over by [`Estimator::resume`], and new seconds since.
    resumed_s: f64,
    since_resume_s: f64,
    /// A resumed window not yet off probation (boxed: a window of its own, rarely there), and
    /// what the last one's ended in.
    probation: Option<Box<Probation>>,
    verdict: Option<Verdict>,
}

/// What only the caller can know of the source, having the clock and the device: whether it is
/// open and whether it has gone silent. The status it makes is the estimator's to decide, with
/// the rest ([`Estimator::set_source`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SourceState {
    /// Samples come, or came and the source has ended (a replay: its last estimate stands).
    #[default]
    Open,
    /// Not open (yet, or again): `no_data`.
    Closed,
    /// Open, but no valid sample for the stale time: `no_data` with the `stale` fault.
    Silent,
}

impl Estimator {
    /// A new estimator. `config` must be valid (positive block, non-negative window, ...), as
    /// the config layer ensures.
    pub fn new(config: EstimatorConfig) -> Self {
        let sub_s = SUB_BLOCK_S.min(config.block_s);
        // Close a run once its seconds reach the length, allowing for rounding in Σ dt.
        let close = |len: f64| len * (1.0 - 1e-9);
        Estimator {
            calibration: Calibration::IDENTITY,
            sub: Accum::default(),
            run: EvenRun::default(),
            sub_close: close(sub_s),
            block: Accum::default(),
            block_close: close(config.block_s),
            window: Window::new(config.window_s, config.block_s),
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
            positions: Positions::new(&config),
            seen: 0,
            #[cfg(test)]
            rejected: 0,
            sensor_fault_until: f64::NEG_INFINITY,
            bit_failed: false,
            latest_time: f64::NEG_INFINITY,
            advice: (None, f64::NEG_INFINITY),
            source: SourceState::Open,
            solved: Estimate::EMPTY,
            current: Estimate::EMPTY,
            resumed_s: 0.0,
            since_resume_s: 0.0,
            probation: None,
            verdict: None,
            config,
        }
    }

    /// The same estimator, taking decoded samples and applying `calibration` (METHOD.md §6).
    pub fn with_calibration(mut self, calibration: Calibration) -> Self {
        self.calibration = calibration;
        self
    }

    /// Adds what a decoder yields, in order: samples, and built-in-test verdicts
    /// (a [`Record::SelfTest`]). Records by value (straight from a decoder) or borrowed
    /// (a batch).
    pub fn feed<R: Borrow<Record>>(&mut self, records: impl IntoIterator<Item = R>) {
        let mut c = self.cursor();
        for r in records {
            match r.borrow() {
                Record::Sample(s) => self.take(&mut c, s),
                Record::SelfTest { passed } => {
                    self.put(&c);
                    self.push_self_test(*passed);
                }
            }
        }
        self.put(&c);
    }

    /// Adds one decoded sample, for the tests (samples come in by [`Estimator::extend`], a
    /// decoder's records by [`Estimator::feed`]).
    #[cfg(test)]
    pub(crate) fn push(&mut self, s: &Sample) {
        self.extend(std::iter::once(s));
    }

    /// Adds decoded samples, borrowed from a batch or by value straight from a decoder.
    pub fn extend<S: Borrow<Sample>>(&mut self, samples: impl IntoIterator<Item = S>) {
        let mut c = self.cursor();
        for s in samples {
            self.take(&mut c, s.borrow());
        }
        self.put(&c);
    }

    /// Takes one sample into the run in `c`, which the caller's loop holds in locals so that
    /// its sums can stay in registers instead of going through memory at every sample (the
    /// run, `EvenRun`, is written back when the loop calls out): this is the per-sample path.
    #[inline(always)]
    fn take(&mut self, c: &mut Cursor, s: &Sample) {
        // A sample that would poison the window (NaN, infinity, values so large that their
        // sum overflows, no weight) is refused rather than averaged: one sum tells, since NaN
        // and infinity carry through it (and 0 × it is then NaN, not 0).
        let (g, a) = (&s.gyro, &s.accel);
        let total = (g.x + g.y) + (g.z + a.x) + (a.y + a.z);
        if !((total * 0.0 == 0.0) & s.dt_s.is_finite() & (s.dt_s > 0.0)) {
            #[cfg(test)]
            {
                self.rejected += 1;
            }
            return;
        }
        c.latest = s.time_s;
        if !s.status.all_valid() {
            self.sensor_fault_until = s.time_s + SENSOR_FAULT_HOLD_S;
            if !self.current.faults.contains(Fault::SensorStatus) {
                self.put(c);
                self.refresh();
            }
            return;
        }
        self.accept(c, s.dt_s, &s.gyro, &s.accel);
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
    pub(crate) fn push_self_test(&mut self, passed: bool) {
        self.bit_failed = !passed;
        self.refresh();
    }

    /// Drops everything averaged so far; averaging restarts with the next sample.
    pub fn reset(&mut self) {
        self.sub = Accum::default();
        self.run = EvenRun::default();
        self.drop_window();
        self.motion.clear();
        self.positions.clear();
        self.phase = Phase::Averaging;
        self.seen = 0;
        self.refresh();
    }

    /// Tells the estimator what the source is doing (the caller has the clock): a source that
    /// is closed or silent has no data, whatever was averaged (which the caller resets, since
    /// the base may have moved meanwhile).
    pub fn set_source(&mut self, source: SourceState) {
        if source != self.source {
            self.source = source;
            self.refresh();
        }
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
    #[cfg(test)]
    pub(crate) fn blocks_held(&self) -> usize {
        self.window.blocks_held()
    }

    /// Capacity of the block store, in blocks: it is allocated once and never grows.
    #[cfg(test)]
    pub(crate) fn blocks_capacity(&self) -> usize {
        self.window.blocks_capacity()
    }

    /// Samples refused as not finite or weightless since the estimator was made.
    #[cfg(test)]
    pub(crate) fn rejected(&self) -> u64 {
        self.rejected
    }

    #[inline(never)]
    fn close_sub(&mut self) {
        let sub = std::mem::take(&mut self.sub).calibrated(&self.calibration);
        self.positions.turn(&sub, &self.earth_rate_body);
        if self.motion.check(&sub, &self.earth_rate_body) {
            self.positions.motion(&self.earth_rate_body);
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
                    if let Some(w) = self.positions.settled() {
                        self.earth_rate_body = w;
                    }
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
        self.window.push(block);
        self.on_probation(&block);
        let solved = solve::solve(&self.window, &self.positions, &self.config);
        self.positions.block_closed(solved.segment);
        self.solved = solved.estimate;
        if self.resumed_s > 0.0 {
            // A sliding window lets the carried-over seconds go first.
            self.since_resume_s += block.weight;
            let kept = (self.solved.window_s - self.since_resume_s).max(0.0);
            self.resumed_s = self.resumed_s.min(kept);
            self.solved.resumed_s = self.resumed_s;
        }
        self.steady_advice();
        if let Some(w) = solved.earth_rate_body {
            self.earth_rate_body = w;
        }
        self.refresh();
    }

    /// Advises a turn when one more position would cut σ below [`positions::ADVICE_GAIN`] of
    /// today's, keeps the advice while it would still cut it below [`positions::ADVICE_KEEP`],
    /// and changes it (on, off, or to another turn) at most once in [`ADVICE_HOLD_S`]: on still
    /// data σ wanders about any threshold, and advice that comes and goes every second says
    /// nothing.
    fn steady_advice(&mut self) {
        // Not before `min_duration_s`: a few seconds' σ says little of what a turn would buy.
        let settled = self.long_enough(&self.solved);
        let e = &mut self.solved;
        let (standing, changed) = self.advice;
        let gain = if standing.is_some() {
            positions::ADVICE_KEEP
        } else {
            positions::ADVICE_GAIN
        };
        let wanted = match (e.advice_turn_deg, e.advice_sigma_deg, e.sigma_deg) {
            (Some(deg), Some(after), Some(now)) if settled && after < gain * now => Some(deg),
            _ => None,
        };
        let now = self.latest_time;
        if wanted != standing && now - changed >= ADVICE_HOLD_S {
            self.advice = (wanted, now);
        }
        e.advice_turn_deg = self.advice.0;
        if e.advice_turn_deg.is_none() {
            e.advice_sigma_deg = None;
        }
    }

    fn drop_window(&mut self) {
        // Whatever was carried over goes with the window.
        (self.resumed_s, self.since_resume_s, self.probation) = (0.0, 0.0, None);
        self.advice = (None, f64::NEG_INFINITY);
        self.block = Accum::default();
        self.window.clear();
        self.solved = Estimate::EMPTY;
    }

    /// Recomputes the current estimate's status and faults from the solved window and the
    /// estimator's state.
    fn refresh(&mut self) {
        if self.source != SourceState::Open {
            let mut e = Estimate::EMPTY;
            if self.source == SourceState::Silent {
                e.faults.insert(Fault::Stale);
            }
            self.current = e;
            return;
        }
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
            e.converged_by = self.converged_by(&e);
            if e.converged_by.is_some() {
                Status::Converged
            } else {
                Status::Converging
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

    /// Whether `e` stands on `min_duration_s` of still data (allowing for rounding in its sum).
    fn long_enough(&self, e: &Estimate) -> bool {
        e.window_s >= self.config.min_duration_s * (1.0 - 1e-9)
    }

    /// Whether a still window with passing checks is done (INTERFACE.md §3): σ at the target, or
    /// waiting can no longer cut it ([`Estimate`]'s `waited_out`); never before
    /// `min_duration_s`.
    fn converged_by(&self, e: &Estimate) -> Option<ConvergedBy> {
        let sigma = e.sigma_deg?;
        if !self.long_enough(e) {
            return None;
        }
        if sigma <= self.config.target_sigma.to_degrees() {
            Some(ConvergedBy::Target)
        } else {
            e.waited_out.then_some(ConvergedBy::Floor)
        }
    }
}

// Going on after a restart (METHOD.md §17): what is carried over, its checks and its probation
// are `checkpoint`'s; here they are taken from and put into the estimator's state.
impl Estimator {
    /// The averaging to go on from after a restart; `None` while there is no window (no data,
    /// moving, settling).
    pub fn checkpoint(&self) -> Option<Checkpoint> {
        if self.window.stats().blocks < MIN_BLOCKS || self.phase != Phase::Averaging {
            return None;
        }
        // On probation the window holds the carried-over part and the new data together: a restart
        // then carries both on, and the next start's probation tests them as one.
        Some(Checkpoint::new(
            self.config,
            self.calibration,
            Carried {
                window: self.window.clone(),
                positions: self.positions.clone(),
                earth_rate_body: self.earth_rate_body,
                seen: self.seen,
                solved: self.solved,
            },
        ))
    }

    /// Goes on from `c` (made by [`Estimator::checkpoint`] under this estimator's settings): its
    /// window and estimate at once, on probation ([`Estimator::take_verdict`] says when it ends,
    /// and how). What this estimator had averaged is replaced. `Err` leaves it as it was.
    pub fn resume(&mut self, c: Checkpoint) -> Result<Resumed, Refused> {
        let (carried, probation, resumed) = c.take_up(&self.config, &self.calibration)?;
        self.reset();
        self.probation = Some(Box::new(probation));
        self.window = carried.window;
        self.window.reserve(&self.config);
        self.positions = carried.positions;
        self.earth_rate_body = carried.earth_rate_body;
        self.seen = carried.seen;
        self.solved = carried.solved;
        self.resumed_s = resumed.window_s;
        self.solved.resumed_s = resumed.window_s;
        self.refresh();
        Ok(resumed)
    }

    /// What the probation of a resumed window decided, once, when it has (for the caller's
    /// log); `None` meanwhile and afterwards.
    pub fn take_verdict(&mut self) -> Option<Verdict> {
        self.verdict.take()
    }

    /// A block closed during probation: kept in the new data too, and the base tested.
    fn on_probation(&mut self, block: &Accum) {
        let Some(p) = &mut self.probation else {
            return;
        };
        p.push(block);
        let verdict = p.test(&self.config, self.resumed_s);
        if let Some(v) = verdict {
            if !matches!(v, Verdict::Kept { .. }) {
                // Moved: only the new data is of this base.
                self.window = p.fresh_window(&self.config);
                self.positions.clear();
                self.resumed_s = 0.0;
            }
            self.probation = None;
            self.verdict = Some(v);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{Grade, ImuSpec, Scenario, Simulator};

    const RATE_HZ: f64 = 50.0;

    fn config() -> EstimatorConfig {
        EstimatorConfig::for_calibrated_imu().with_datasheet(Grade::Tactical.datasheet())
    }

    /// `seconds` of the tactical model at 40° from `start_s`, the IMU at `roll`°, heading `h`°.
    fn data(seed: u64, roll: f64, h: f64, seconds: f64) -> Vec<crate::sample::Sample> {
        let n = (seconds * RATE_HZ).round() as usize;
        Simulator::new(
            ImuSpec::grade(Grade::Tactical),
            Scenario::still(40.0, roll, 3.0, h),
            RATE_HZ,
            seed,
        )
        .take(n)
        .collect()
    }

    /// A checkpoint of 200 s, through JSON and back.
    fn saved(c: EstimatorConfig) -> (Estimator, Checkpoint) {
        let mut e = Estimator::new(c);
        e.extend(data(1, 2.0, 30.0, 200.0));
        let text = serde_json::to_string(&e.checkpoint().unwrap()).unwrap();
        (e, serde_json::from_str(&text).unwrap())
    }

    #[test]
    fn a_resumed_window_goes_on_as_if_nothing_had_happened() {
        let (mut before, c) = saved(config());
        let mut after = Estimator::new(config());
        after.resume(c).unwrap();
        // At once: the window, σ and status it had.
        let (b, a) = (before.estimate(), after.estimate());
        assert_eq!(a.window_s, b.window_s);
        assert_eq!(a.sigma_deg, b.sigma_deg);
        assert_eq!(a.status, b.status);
        assert_eq!(a.resumed_s, b.window_s);
        assert_eq!(b.resumed_s, 0.0);
        // The same data on: the same estimate (to rounding), and off probation after 30 s.
        let more = data(2, 2.0, 30.0, 60.0);
        before.extend(&more);
        after.extend(&more);
        let (b, a) = (before.estimate(), after.estimate());
        assert!(
            (a.lat_deg.unwrap() - b.lat_deg.unwrap()).abs() < 1e-9,
            "{a:?}\n{b:?}"
        );
        assert!((a.sigma_deg.unwrap() / b.sigma_deg.unwrap() - 1.0).abs() < 1e-9);
        match after.take_verdict() {
            Some(Verdict::Kept { resumed_s }) => assert!((resumed_s - 200.0).abs() < 1e-9),
            v => panic!("{v:?}"),
        }
        assert_eq!(after.take_verdict(), None);
        assert!((a.resumed_s - 200.0).abs() < 1e-9, "{a:?}");
    }

    #[test]
    fn a_base_tilted_while_down_is_not_resumed() {
        let (_, c) = saved(config());
        let mut after = Estimator::new(config());
        after.resume(c).unwrap();
        after.extend(data(2, 7.0, 30.0, 5.0));
        match after.take_verdict() {
            Some(Verdict::Tilted { deg, .. }) => assert!((deg - 5.0).abs() < 0.1, "{deg}"),
            v => panic!("{v:?}"),
        }
        let e = after.estimate();
        assert!(e.window_s < 6.0 && e.resumed_s == 0.0, "{e:?}");
    }

    #[test]
    fn a_base_turned_while_down_is_not_resumed() {
        let (_, c) = saved(config());
        let mut after = Estimator::new(config());
        after.resume(c).unwrap();
        after.extend(data(2, 2.0, 120.0, 30.0));
        assert!(
            matches!(after.take_verdict(), Some(Verdict::Turned { .. })),
            "a 90° turn"
        );
        assert_eq!(after.estimate().resumed_s, 0.0);
    }

    /// A parked vehicle rocks, its tilt wanders: not a move. Ten restarts of the record's model,
    /// each resumed.
    #[test]
    fn a_rocking_parked_vehicle_is_resumed() {
        use crate::sim::Vehicle;
        let c = config();
        for seed in 0..10 {
            let mut sc = Scenario::still(40.0, 2.0, 3.0, 30.0 * seed as f64);
            sc.vehicle = Some(Vehicle::REAL_RECORD);
            let mut sim = Simulator::new(ImuSpec::real_record(seed), sc, 100.0, seed);
            let mut e = Estimator::new(c);
            e.extend(sim.by_ref().take(20_000));
            let mut after = Estimator::new(c);
            after.resume(e.checkpoint().unwrap()).unwrap();
            after.extend(sim.take(4_000));
            assert!(
                matches!(after.take_verdict(), Some(Verdict::Kept { .. })),
                "seed {seed}: {:?}",
                after.estimate()
            );
        }
    }

    #[test]
    fn other_settings_are_refused_and_change_nothing() {
        let (_, c) = saved(config());
        let mut other = Estimator::new(EstimatorConfig {
            target_sigma: 0.01,
            ..config()
        });
        other.extend(data(3, 2.0, 30.0, 10.0));
        let before = other.estimate();
        assert_eq!(other.resume(c), Err(Refused::Settings));
        assert_eq!(other.estimate(), before);
    }

    /// Flipped bits anywhere in a stored checkpoint: an error, a refusal, or a window that goes
    /// on; never a panic.
    #[test]
    fn a_damaged_checkpoint_never_panics() {
        let (_, c) = saved(EstimatorConfig {
            window_s: 60.0,
            ..config()
        });
        let text = serde_json::to_vec(&c).unwrap();
        let more = data(4, 2.0, 30.0, 3.0);
        for i in (0..text.len()).step_by(text.len() / 400 + 1) {
            let mut bad = text.clone();
            bad[i] ^= 1 << (i % 7);
            let Ok(c) = serde_json::from_slice::<Checkpoint>(&bad) else {
                continue;
            };
            let mut e = Estimator::new(EstimatorConfig {
                window_s: 60.0,
                ..config()
            });
            if e.resume(c).is_ok() {
                e.extend(&more);
                let _ = e.estimate();
            }
        }
    }
}
