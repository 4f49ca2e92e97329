//! Going on after a restart (METHOD.md §17): what the estimator needs to continue its window
//! exactly (its blocks' sums, the Allan sums behind σ, the positions kept), not a copy of the
//! samples, and the test that the base did not move while nobody was looking.
//!
//! A window is taken up again only under the very settings it was made under (`[averaging]`,
//! `[sensor]`, `[calibration]`: anything else would mix two different sums). It is then used at
//! once, so the first report after a restart has the window, σ and status it had, and stands on
//! probation for [`PROBATION_S`] of new data: the new data's tilt must be within the motion
//! detector's angle of the window's (the same bar motion is held to while running), and its
//! horizontal Earth rate within [`BASE_SIGMAS`] of the window's, by the new data's own noise.
//! A base that fails either was moved while the daemon was down: the carried-over part is
//! dropped and the window goes on from the new data alone, which it kept apart meanwhile.

use super::Estimator;
use super::config::{EstimatorConfig, MIN_BLOCKS};
use super::positions::Positions;
use super::stats::BlockStats;
use super::sums::Accum;
use super::window::Window;
use crate::calibration::Calibration;
use gyrolat_proto::Estimate;
use nalgebra::Vector3;

/// Seconds of new data after which a resumed window is off probation.
pub(crate) const PROBATION_S: f64 = 30.0;
/// How far the new data's horizontal Earth rate may be from the resumed window's, in its σ.
pub(crate) const BASE_SIGMAS: f64 = 4.0;

/// An estimator's averaging between blocks, to go on from after a restart
/// ([`Estimator::checkpoint`], [`Estimator::resume`]); any serde format stores it.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Checkpoint {
    config: EstimatorConfig,
    calibration: Calibration,
    window: Window,
    positions: Positions,
    earth_rate_body: Vector3<f64>,
    seen: u64,
    solved: Estimate,
}

/// What [`Estimator::resume`] took up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Resumed {
    /// Seconds of still data in the resumed window.
    pub window_s: f64,
    /// Seconds of new data the window is on probation for ([`Estimator::take_verdict`]).
    pub probation_s: f64,
}

/// Why a checkpoint was not taken up.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum Refused {
    /// Other `[averaging]`, `[sensor]` or `[calibration]` settings.
    #[error("it was made under other [averaging], [sensor] or [calibration] settings")]
    Settings,
    /// Nothing in it to go on from, or sums that no window could have.
    #[error("it holds no usable window")]
    Unusable,
}

/// What the probation of a resumed window decided.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Verdict {
    /// The base agrees: the window goes on with this many seconds carried over.
    Kept {
        /// Seconds of the window from before the restart.
        resumed_s: f64,
    },
    /// The base was tilted by `deg`, more than the motion detector allows (`bound_deg`).
    Tilted {
        /// Degrees between the tilt before and after.
        deg: f64,
        /// The bound, degrees.
        bound_deg: f64,
    },
    /// The horizontal Earth rate differs by `deg_h` (°/h), more than `bound_deg_h`: turned.
    Turned {
        /// °/h between the horizontal Earth rate before and after.
        deg_h: f64,
        /// The bound, °/h.
        bound_deg_h: f64,
    },
}

/// A resumed window on probation: the new data kept apart, and what it is compared with.
#[derive(Clone, Debug)]
pub(super) struct Probation {
    /// The window's mean up and body-axes Earth rate before the restart.
    up: Vector3<f64>,
    earth_rate: Vector3<f64>,
    /// The new blocks alone (the window to go on from if the base moved), and their statistics.
    fresh: Vec<Accum>,
    stats: BlockStats,
}

impl Estimator {
    /// The averaging to go on from after a restart; `None` while there is no window (no data,
    /// moving, settling).
    pub fn checkpoint(&self) -> Option<Checkpoint> {
        if self.window.stats().blocks < MIN_BLOCKS || self.phase != super::Phase::Averaging {
            return None;
        }
        // On probation the window holds the carried-over part and the new data together: a restart
        // then carries both on, and the next start's probation tests them as one.
        Some(Checkpoint {
            config: self.config,
            calibration: self.calibration,
            window: self.window.clone(),
            positions: self.positions.clone(),
            earth_rate_body: self.earth_rate_body,
            seen: self.seen,
            solved: self.solved,
        })
    }

    /// Goes on from `c` (made by [`Estimator::checkpoint`] under this estimator's settings): its
    /// window and estimate at once, on probation ([`Estimator::take_verdict`] says when it ends,
    /// and how). What this estimator had averaged is replaced. `Err` leaves it as it was.
    pub fn resume(&mut self, c: Checkpoint) -> Result<Resumed, Refused> {
        if c.config != self.config || c.calibration != self.calibration {
            return Err(Refused::Settings);
        }
        let t = c.window.stats().weight;
        let mean = c.window.stats().mean();
        let up = Vector3::new(mean[3], mean[4], mean[5]);
        if c.window.stats().blocks < MIN_BLOCKS
            || !(t.is_finite() && t > 0.0)
            || !mean.iter().all(|v| v.is_finite())
            || up.norm() == 0.0
            || !c.window.is_sane(&self.config)
        {
            return Err(Refused::Unusable);
        }
        self.reset();
        self.probation = Some(Box::new(Probation {
            up: up.normalize(),
            earth_rate: c.earth_rate_body,
            fresh: Vec::new(),
            stats: BlockStats::default(),
        }));
        self.window = c.window;
        self.window.reserve(&self.config);
        self.positions = c.positions;
        self.earth_rate_body = c.earth_rate_body;
        self.seen = c.seen;
        self.solved = c.solved;
        self.resumed_s = t;
        self.solved.resumed_s = t;
        self.refresh();
        Ok(Resumed {
            window_s: t,
            probation_s: PROBATION_S,
        })
    }

    /// What the probation of a resumed window decided, once, when it has (for the caller's
    /// log); `None` meanwhile and afterwards.
    pub fn take_verdict(&mut self) -> Option<Verdict> {
        self.verdict.take()
    }

    /// A block closed during probation: kept in the new data too, and the base tested.
    pub(super) fn on_probation(&mut self, block: &Accum) {
        let Some(p) = &mut self.probation else {
            return;
        };
        p.fresh.push(*block);
        p.stats.push(block);
        let verdict = p.test(&self.config, self.resumed_s);
        if let Some(v) = verdict {
            if !matches!(v, Verdict::Kept { .. }) {
                // Moved: only the new data is of this base.
                self.window = Window::new(self.config.window_s, self.config.block_s);
                for b in &p.fresh {
                    self.window.push(*b);
                }
                self.positions.clear();
                self.resumed_s = 0.0;
            }
            self.probation = None;
            self.verdict = Some(v);
        }
    }
}

impl Probation {
    /// The base test on the new data so far: a verdict once it fails, or once it has passed for
    /// [`PROBATION_S`] (`resumed_s`: the seconds carried over, for the verdict).
    fn test(&self, c: &EstimatorConfig, resumed_s: f64) -> Option<Verdict> {
        let stats = &self.stats;
        let m = stats.mean();
        let (w, f) = (
            Vector3::new(m[0], m[1], m[2]),
            Vector3::new(m[3], m[4], m[5]),
        );
        if f.norm() > 0.0 {
            let deg = f
                .normalize()
                .dot(&self.up)
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees();
            let bound_deg = c.motion_angle.to_degrees();
            if deg > bound_deg {
                return Some(Verdict::Tilted { deg, bound_deg });
            }
        }
        if stats.blocks >= MIN_BLOCKS {
            // The horizontal part of the difference, by the new data's noise: the datasheet's
            // white noise or the blocks' own spread (a rocking base), whichever is more.
            let d = w - self.earth_rate;
            let d = d - self.up * self.up.dot(&d);
            let dir = if d.norm() > 0.0 { d.normalize() } else { d };
            let spread = stats.covariance_of_mean().map_or(0.0, |cov| {
                (dir.transpose() * cov.fixed_view::<3, 3>(0, 0) * dir)[0]
            });
            let var = (c.gyro_arw.powi(2) / stats.weight).max(spread);
            let bound = BASE_SIGMAS * var.sqrt();
            if d.norm() > bound {
                return Some(Verdict::Turned {
                    deg_h: crate::physics::rad_s_to_deg_h(d.norm()),
                    bound_deg_h: crate::physics::rad_s_to_deg_h(bound),
                });
            }
        }
        (stats.weight >= PROBATION_S * (1.0 - 1e-9)).then_some(Verdict::Kept { resumed_s })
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
