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
///
/// [`Estimator::checkpoint`]: super::Estimator::checkpoint
/// [`Estimator::resume`]: super::Estimator::resume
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

/// What [`Estimator::resume`](super::Estimator::resume) took up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Resumed {
    /// Seconds of still data in the resumed window.
    pub window_s: f64,
    /// Seconds of new data the window is on probation for
    /// ([`Estimator::take_verdict`](super::Estimator::take_verdict)).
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

/// What a checkpoint carries over besides the settings it was made under: the window and what
/// goes with it, handed to and from the estimator whole.
pub(super) struct Carried {
    pub(super) window: Window,
    pub(super) positions: Positions,
    pub(super) earth_rate_body: Vector3<f64>,
    /// Samples accepted since the last reset.
    pub(super) seen: u64,
    /// The window part of the estimate.
    pub(super) solved: Estimate,
}

impl Checkpoint {
    /// The checkpoint of an estimator of `config` and `calibration` whose averaging is `carried`.
    pub(super) fn new(config: EstimatorConfig, calibration: Calibration, carried: Carried) -> Self {
        let Carried {
            window,
            positions,
            earth_rate_body,
            seen,
            solved,
        } = carried;
        Checkpoint {
            config,
            calibration,
            window,
            positions,
            earth_rate_body,
            seen,
            solved,
        }
    }

    /// Takes the checkpoint up for an estimator of `config` and `calibration`: what it carries
    /// over, the probation that window stands on, and what was taken up; `Err` if it was made
    /// under other settings or holds no usable window.
    pub(super) fn take_up(
        self,
        config: &EstimatorConfig,
        calibration: &Calibration,
    ) -> Result<(Carried, Probation, Resumed), Refused> {
        if self.config != *config || self.calibration != *calibration {
            return Err(Refused::Settings);
        }
        let t = self.window.stats().weight;
        let mean = self.window.stats().mean();
        let up = Vector3::new(mean[3], mean[4], mean[5]);
        if self.window.stats().blocks < MIN_BLOCKS
            || !(t.is_finite() && t > 0.0)
            || !mean.iter().all(|v| v.is_finite())
            || up.norm() == 0.0
            || !self.window.is_sane(config)
        {
            return Err(Refused::Unusable);
        }
        let probation = Probation {
            up: up.normalize(),
            earth_rate: self.earth_rate_body,
            fresh: Vec::new(),
            stats: BlockStats::default(),
        };
        let carried = Carried {
            window: self.window,
            positions: self.positions,
            earth_rate_body: self.earth_rate_body,
            seen: self.seen,
            solved: self.solved,
        };
        let resumed = Resumed {
            window_s: t,
            probation_s: PROBATION_S,
        };
        Ok((carried, probation, resumed))
    }
}

impl Probation {
    /// A block closed during probation: kept in the new data too.
    pub(super) fn push(&mut self, block: &Accum) {
        self.fresh.push(*block);
        self.stats.push(block);
    }

    /// The window of the new blocks alone: the one to go on from if the base moved.
    pub(super) fn fresh_window(&self, c: &EstimatorConfig) -> Window {
        let mut window = Window::new(c.window_s, c.block_s);
        for b in &self.fresh {
            window.push(*b);
        }
        window
    }

    /// The base test on the new data so far: a verdict once it fails, or once it has passed for
    /// [`PROBATION_S`] (`resumed_s`: the seconds carried over, for the verdict).
    pub(super) fn test(&self, c: &EstimatorConfig, resumed_s: f64) -> Option<Verdict> {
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
