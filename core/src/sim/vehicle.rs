//! A parked vehicle's disturbances: how the base of an IMU moves on a vehicle that stands still
//! with its engine running and people about it (METHOD.md §8). Four parts, each optional:
//!
//! - [`Engine`]: angular and linear vibration at the engine's orders, in body axes. Bounded: the
//!   angle and the velocity are sums of sinusoids, so neither drifts; their rates average away.
//! - [`Rocking`]: the body rocking on its suspension, a few tenths of a hertz, about north, east
//!   and down. Bounded too. (A stronger wind is [`Scenario::sway`](super::Scenario::sway), which
//!   composes with it.)
//! - [`Settling`]: occupants and the suspension: tilt steps of a tenth of a degree or so, each
//!   over a second or two, some undone a few minutes later, and one slow exponential settling.
//!   Not bounded in time: a net tilt change, the disturbance an estimator must remove.
//! - [`YawWander`]: a slow heading wander of a few hundredths of a degree over tens of minutes.
//!
//! [`Vehicle::REAL_RECORD`] has the figures of a real record (a ring-laser-gyro IMU on a parked,
//! disturbed vehicle, 100 Hz, 31 minutes); [`Vehicle::VIBRATION`] is its engine alone, vibration
//! without tilt change. Every part draws from its own stream of the simulator's seed: switching
//! one part off leaves the others as they were, sample for sample.

use super::wave::{Wave, sum};
use nalgebra::{Rotation3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// Engine orders in the vibration, per axis.
pub(crate) const ENGINE_ORDERS: usize = 3;

/// Sinusoids per axis in the rocking.
pub(crate) const ROCKING_WAVES: usize = 4;

/// Sinusoids in the yaw wander.
pub(crate) const YAW_WAVES: usize = 2;

/// How far ahead the settling's steps are drawn, seconds of simulated time: a day. Past it the
/// base stays where the last step left it (vibration, rocking and yaw wander go on).
pub(crate) const SETTLING_SPAN_S: f64 = 86_400.0;

/// Engine vibration: per body axis, one sinusoid of angle and one of velocity at each order,
/// sharing the axis's RMS equally, phases drawn from the seed.
///
/// The RMS figures are of the continuous motion. A sample is the mean over its interval, which
/// keeps `sinc(π f dt)` of a component at `f`: at 100 Hz, 0.98, 0.90 and 0.79 of the
/// [`REAL_RECORD`](Vehicle::REAL_RECORD) orders, 0.89 of their RMS together.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Engine {
    /// The orders' frequencies, Hz.
    pub hz: [f64; ENGINE_ORDERS],
    /// RMS angular rate of the angular vibration about body x, y, z, °/h.
    pub rate_rms_deg_h: [f64; 3],
    /// RMS linear acceleration along body x, y, z, m/s².
    pub accel_rms: [f64; 3],
}

/// The body rocking on its suspension: per axis (north, east, down) a sum of
/// [`ROCKING_WAVES`] sinusoids, frequencies and phases drawn from the seed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Rocking {
    /// Peak angle about north, east and down, degrees (the sum of the waves' amplitudes).
    pub peak_deg: [f64; 3],
    /// Lowest frequency, Hz.
    pub min_hz: f64,
    /// Highest frequency, Hz.
    pub max_hz: f64,
}

/// Occupants and a settling suspension: tilt steps about a random horizontal axis at random
/// times, and one exponential settling from the start. Ranges are drawn uniformly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Settling {
    /// Mean time between steps, seconds; each gap is drawn in 0.5–1.5 times it. 0: no steps.
    pub step_interval_s: f64,
    /// Smallest step, degrees.
    pub step_min_deg: f64,
    /// Largest step, degrees.
    pub step_max_deg: f64,
    /// Shortest time a step takes (a cosine ramp), seconds (> 0).
    pub step_min_s: f64,
    /// Longest time a step takes, seconds.
    pub step_max_s: f64,
    /// Probability that a step is undone later: an occupant who gets out again.
    pub return_probability: f64,
    /// Shortest stay before a step is undone, seconds.
    pub stay_min_s: f64,
    /// Longest stay, seconds.
    pub stay_max_s: f64,
    /// A step that would leave the tilt, settled, further than this from the start goes the
    /// other way instead, degrees.
    pub bound_deg: f64,
    /// The exponential settling's total, degrees, about a random horizontal axis.
    pub drift_deg: f64,
    /// Its time constant, seconds (> 0).
    pub drift_tau_s: f64,
}

/// A slow heading wander: a sum of [`YAW_WAVES`] sinusoids, periods and phases drawn from the
/// seed. Its range is at most twice the peak.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct YawWander {
    /// Peak heading deviation, degrees (the sum of the waves' amplitudes).
    pub peak_deg: f64,
    /// Shortest period, seconds.
    pub min_period_s: f64,
    /// Longest period, seconds.
    pub max_period_s: f64,
}

/// What disturbs a parked vehicle: each part on or off.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Vehicle {
    /// Engine vibration.
    pub(crate) engine: Option<Engine>,
    /// Rocking on the suspension.
    pub(crate) rocking: Option<Rocking>,
    /// Tilt steps and settling.
    pub(crate) settling: Option<Settling>,
    /// Heading wander.
    pub(crate) yaw_wander: Option<YawWander>,
}

impl Vehicle {
    /// Nothing: the base is still.
    pub const NONE: Vehicle = Vehicle {
        engine: None,
        rocking: None,
        settling: None,
        yaw_wander: None,
    };

    /// The real record's disturbance, with [`ImuSpec::real_record`](super::ImuSpec::real_record)
    /// sampled at 100 Hz. The record: per-sample gyro SD 80 / 165 / 70 °/h (x, y, z), accel
    /// 0.14 / 0.18 / 0.12 m/s²; 1 s block means, gyro 20 / 60 / 7 °/h; 100 s blocks, 2.2 /
    /// 2.7 / 0.23 °/h; the tilt wandering by up to ±0.2° in steps and drifts (accelerometer tilt
    /// ranges of 0.40° and 0.29° over 31 min); the heading by at most 0.07°. The engine's
    /// figures are those per-sample SDs less the rocking's share and the quanta's, divided by
    /// what 100 Hz sampling keeps (`Engine`); the rocking gives the 1 s blocks; the steps
    /// and the settling the 100 s blocks and the ranges; the yaw wander the 100 s z figure. Its
    /// x, y figures hold for a body level and heading north (rocking and tilt act about north
    /// and east).
    pub const REAL_RECORD: Vehicle = Vehicle {
        // An idling four-cylinder engine, 744 rpm: its first three orders.
        engine: Some(Engine {
            hz: [12.4, 24.8, 37.2],
            rate_rms_deg_h: [86.0, 160.0, 78.0],
            accel_rms: [0.146, 0.194, 0.121],
        }),
        rocking: Some(Rocking {
            peak_deg: [0.003, 0.026, 0.0033],
            min_hz: 0.1,
            max_hz: 0.6,
        }),
        settling: Some(Settling {
            step_interval_s: 360.0,
            step_min_deg: 0.05,
            step_max_deg: 0.3,
            step_min_s: 1.0,
            step_max_s: 3.0,
            return_probability: 0.5,
            stay_min_s: 30.0,
            stay_max_s: 300.0,
            bound_deg: 0.2,
            drift_deg: 0.15,
            drift_tau_s: 300.0,
        }),
        // The record's z spread of 100 s blocks (0.23 °/h) from periods of minutes: a slower
        // wander of the same 100 s spread would turn the heading by ~0.03° between the ends of
        // a 5-minute window, 0.3 °/h of vertical rate, 0.7° of latitude, which the record's
        // own corrected errors (0.18° RMS over 300 s) rule out.
        yaw_wander: Some(YawWander {
            peak_deg: 0.006,
            min_period_s: 150.0,
            max_period_s: 400.0,
        }),
    };

    /// The real record's engine vibration alone: vibration without tilt change.
    pub const VIBRATION: Vehicle = Vehicle {
        engine: Vehicle::REAL_RECORD.engine,
        ..Vehicle::NONE
    };

    /// Whether any part is on.
    pub(crate) fn moves(&self) -> bool {
        self.engine.is_some()
            || self.rocking.is_some()
            || self.settling.is_some()
            || self.yaw_wander.is_some()
    }
}

impl Default for Vehicle {
    /// [`Vehicle::REAL_RECORD`].
    fn default() -> Self {
        Vehicle::REAL_RECORD
    }
}

/// The seed's stream for each part (stream 0 is the sensor noise's).
const ENGINE_STREAM: u64 = 1;
const ROCKING_STREAM: u64 = 2;
const SETTLING_STREAM: u64 = 3;
const YAW_STREAM: u64 = 4;

fn stream(seed: u64, part: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(part);
    rng
}

/// One tilt step: a cosine ramp of `delta` (radians about north and east) from `start_s`.
#[derive(Clone, Copy, Debug)]
struct Step {
    start_s: f64,
    duration_s: f64,
    delta: [f64; 2],
    /// The sum of the steps before it.
    before: [f64; 2],
}

/// A vehicle's motion, drawn from a seed: the attitude and velocity disturbances as pure
/// functions of time.
#[derive(Clone, Debug)]
pub(super) struct Motion {
    /// Engine angle about body x, y, z, radians.
    angle: [[Wave; ENGINE_ORDERS]; 3],
    /// Engine velocity along body x, y, z, m/s.
    velocity: [[Wave; ENGINE_ORDERS]; 3],
    /// Rocking about north, east, down, radians.
    rocking: [[Wave; ROCKING_WAVES]; 3],
    yaw: [Wave; YAW_WAVES],
    /// In time order, never overlapping.
    steps: Vec<Step>,
    /// The settling's total about north and east, radians, and its time constant.
    drift: [f64; 2],
    drift_tau_s: f64,
}

impl Motion {
    pub(super) fn new(v: &Vehicle, seed: u64) -> Self {
        let mut m = Motion {
            angle: [[Wave::NONE; ENGINE_ORDERS]; 3],
            velocity: [[Wave::NONE; ENGINE_ORDERS]; 3],
            rocking: [[Wave::NONE; ROCKING_WAVES]; 3],
            yaw: [Wave::NONE; YAW_WAVES],
            steps: Vec::new(),
            drift: [0.0; 2],
            drift_tau_s: 1.0,
        };
        if let Some(e) = v.engine {
            let mut rng = stream(seed, ENGINE_STREAM);
            // Each order's share of the axis's mean square is 1/N: amplitude RMS·√(2/N).
            let share = (2.0 / ENGINE_ORDERS as f64).sqrt();
            for (waves, rms) in [
                (
                    &mut m.angle,
                    e.rate_rms_deg_h.map(crate::physics::deg_h_to_rad_s),
                ),
                (&mut m.velocity, e.accel_rms),
            ] {
                for (axis, rms) in waves.iter_mut().zip(rms) {
                    for (w, hz) in axis.iter_mut().zip(e.hz) {
                        let omega = 2.0 * PI * hz;
                        *w = Wave {
                            // Rate or acceleration amplitude over ω: the angle or velocity's.
                            amplitude: rms * share / omega,
                            omega,
                            phase: rng.random_range(0.0..2.0 * PI),
                        };
                    }
                }
            }
        }
        if let Some(r) = v.rocking {
            let mut rng = stream(seed, ROCKING_STREAM);
            for (axis, peak) in m.rocking.iter_mut().zip(r.peak_deg) {
                for w in axis.iter_mut() {
                    *w = Wave {
                        amplitude: peak.to_radians() / ROCKING_WAVES as f64,
                        omega: 2.0 * PI * rng.random_range(r.min_hz..=r.max_hz),
                        phase: rng.random_range(0.0..2.0 * PI),
                    };
                }
            }
        }
        if let Some(y) = v.yaw_wander {
            let mut rng = stream(seed, YAW_STREAM);
            for w in &mut m.yaw {
                *w = Wave {
                    amplitude: y.peak_deg.to_radians() / YAW_WAVES as f64,
                    omega: 2.0 * PI / rng.random_range(y.min_period_s..=y.max_period_s),
                    phase: rng.random_range(0.0..2.0 * PI),
                };
            }
        }
        if let Some(s) = v.settling {
            let mut rng = stream(seed, SETTLING_STREAM);
            let axis = rng.random_range(0.0..2.0 * PI);
            let drift = s.drift_deg.to_radians();
            m.drift = [drift * axis.cos(), drift * axis.sin()];
            m.drift_tau_s = s.drift_tau_s;
            m.steps = steps(&s, m.drift, &mut rng);
        }
        m
    }

    /// The tilt about north and east (z = 0) at `t`, radians: settling and rocking.
    pub(super) fn tilt(&self, t: f64) -> Vector3<f64> {
        let settled = 1.0 - (-t.max(0.0) / self.drift_tau_s).exp();
        let mut tilt = [self.drift[0] * settled, self.drift[1] * settled];
        // The last step begun by `t`: the ones before it are complete.
        let begun = self.steps.partition_point(|s| s.start_s <= t);
        if let Some(s) = begun.checked_sub(1).map(|i| &self.steps[i]) {
            let x = ((t - s.start_s) / s.duration_s).clamp(0.0, 1.0);
            let ramp = (1.0 - (PI * x).cos()) / 2.0;
            for (i, tilt) in tilt.iter_mut().enumerate() {
                *tilt += s.before[i] + s.delta[i] * ramp;
            }
        }
        Vector3::new(
            tilt[0] + sum(&self.rocking[0], t),
            tilt[1] + sum(&self.rocking[1], t),
            0.0,
        )
    }

    /// The heading offset at `t`, radians: the yaw wander and the rocking about down.
    pub(super) fn yaw(&self, t: f64) -> f64 {
        sum(&self.yaw, t) + sum(&self.rocking[2], t)
    }

    /// The engine's angular vibration at `t`: a rotation in body axes.
    pub(super) fn vibration(&self, t: f64) -> Rotation3<f64> {
        Rotation3::from_scaled_axis(Vector3::from_fn(|i, _| sum(&self.angle[i], t)))
    }

    /// The engine's vibration velocity at `t`, body axes, m/s: the specific force over an
    /// interval gains its change over the interval's length.
    pub(super) fn velocity(&self, t: f64) -> Vector3<f64> {
        Vector3::from_fn(|i, _| sum(&self.velocity[i], t))
    }
}

/// The settling's steps up to [`SETTLING_SPAN_S`].
fn steps(s: &Settling, drift: [f64; 2], rng: &mut ChaCha8Rng) -> Vec<Step> {
    let mut steps = Vec::new();
    if !(s.step_interval_s > 0.0 && s.step_interval_s.is_finite()) {
        return steps;
    }
    let bound = s.bound_deg.to_radians();
    let mut level = [0.0f64; 2];
    let mut t = 0.0;
    let mut push = |t: &mut f64, delta: [f64; 2], level: &mut [f64; 2], rng: &mut ChaCha8Rng| {
        let duration_s = rng.random_range(s.step_min_s..=s.step_max_s);
        steps.push(Step {
            start_s: *t,
            duration_s,
            delta,
            before: *level,
        });
        *level = [level[0] + delta[0], level[1] + delta[1]];
        *t += duration_s;
    };
    loop {
        t += s.step_interval_s * rng.random_range(0.5..=1.5);
        if t >= SETTLING_SPAN_S {
            break;
        }
        let size = rng
            .random_range(s.step_min_deg..=s.step_max_deg)
            .to_radians();
        let axis = rng.random_range(0.0..2.0 * PI);
        let mut delta = [size * axis.cos(), size * axis.sin()];
        let settled = (level[0] + delta[0] + drift[0]).hypot(level[1] + delta[1] + drift[1]);
        if settled > bound {
            delta = [-delta[0], -delta[1]];
        }
        push(&mut t, delta, &mut level, rng);
        if rng.random_bool(s.return_probability.clamp(0.0, 1.0)) {
            t += rng.random_range(s.stay_min_s..=s.stay_max_s);
            push(&mut t, [-delta[0], -delta[1]], &mut level, rng);
        }
    }
    steps
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_are_in_order_never_overlap_and_undo_what_they_undo() {
        let s = Vehicle::REAL_RECORD.settling.unwrap();
        for seed in 0..20 {
            let m = Motion::new(&Vehicle::REAL_RECORD, seed);
            assert!(m.steps.len() > 100, "{} steps in a day", m.steps.len());
            for w in m.steps.windows(2) {
                assert!(w[0].start_s + w[0].duration_s <= w[1].start_s);
                for i in 0..2 {
                    assert_eq!(w[0].before[i] + w[0].delta[i], w[1].before[i]);
                }
            }
            for step in &m.steps {
                let size = step.delta[0].hypot(step.delta[1]).to_degrees();
                assert!((s.step_min_deg - 1e-12..=s.step_max_deg + 1e-12).contains(&size));
                assert!((s.step_min_s..=s.step_max_s).contains(&step.duration_s));
            }
            // Some are undone: the next step is the exact opposite.
            let undone = m
                .steps
                .windows(2)
                .filter(|w| w[1].delta == [-w[0].delta[0], -w[0].delta[1]])
                .count();
            assert!(undone > m.steps.len() / 5, "{undone} of {}", m.steps.len());
        }
    }

    #[test]
    fn the_tilt_ramps_smoothly_through_a_step() {
        let v = Vehicle {
            settling: Some(Settling {
                drift_deg: 0.0,
                ..Vehicle::REAL_RECORD.settling.unwrap()
            }),
            ..Vehicle::NONE
        };
        let m = Motion::new(&v, 5);
        let step = m.steps[3];
        let at = |t: f64| m.tilt(t);
        let before = Vector3::new(step.before[0], step.before[1], 0.0);
        let after = before + Vector3::new(step.delta[0], step.delta[1], 0.0);
        assert!((at(step.start_s - 1.0) - before).norm() < 1e-15);
        assert!((at(step.start_s + step.duration_s + 1.0) - after).norm() < 1e-15);
        let mid = at(step.start_s + step.duration_s / 2.0);
        assert!((mid - (before + after) / 2.0).norm() < 1e-12);
        // No jump anywhere in it: at most the cosine ramp's peak rate times a millisecond.
        let peak = PI / 2.0 * (after - before).norm() / step.duration_s * 1e-3;
        let mut t = step.start_s - 0.5;
        while t < step.start_s + step.duration_s + 0.5 {
            assert!((at(t + 1e-3) - at(t)).norm() <= peak * 1.001);
            t += 1e-3;
        }
    }

    #[test]
    fn each_part_draws_from_its_own_stream() {
        let all = Motion::new(&Vehicle::REAL_RECORD, 9);
        let engine = Motion::new(&Vehicle::VIBRATION, 9);
        let settling = Motion::new(
            &Vehicle {
                settling: Vehicle::REAL_RECORD.settling,
                ..Vehicle::NONE
            },
            9,
        );
        for t in [0.0, 1.234, 600.0, 1799.9] {
            assert_eq!(all.vibration(t), engine.vibration(t));
            assert_eq!(all.velocity(t), engine.velocity(t));
        }
        assert_eq!(all.steps.len(), settling.steps.len());
        assert_eq!(all.drift, settling.drift);
        // Engine alone: no tilt, no yaw.
        assert_eq!(engine.tilt(100.0), Vector3::zeros());
        assert_eq!(engine.yaw(100.0), 0.0);
    }

    #[test]
    fn the_yaw_wander_stays_within_its_peak() {
        let y = Vehicle::REAL_RECORD.yaw_wander.unwrap();
        let v = Vehicle {
            yaw_wander: Some(y),
            ..Vehicle::NONE
        };
        let worst: Vec<f64> = (0..10)
            .map(|seed| {
                let m = Motion::new(&v, seed);
                (0..7200)
                    .map(|k| m.yaw(k as f64).abs())
                    .fold(0.0, f64::max)
                    .to_degrees()
            })
            .collect();
        // Within the peak; near it for some seeds (two waves of close periods can stay in
        // opposition for hours).
        assert!(
            worst.iter().all(|&w| w > 0.0 && w <= y.peak_deg),
            "{worst:?}"
        );
        assert!(worst.iter().any(|&w| w > 0.8 * y.peak_deg), "{worst:?}");
    }
}
