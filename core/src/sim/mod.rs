//! The IMU model: what an IMU at a known latitude and attitude would output, with the errors a
//! real one has. For the tests, the built-in simulator source, `gyrolat simulate` and the
//! evaluation. Pure and seeded: the same seed gives the same samples, bit for bit.
//!
//! The truth is exact: the WGS-84 Earth rate and Somigliana's normal gravity in body axes, and,
//! while the scenario moves the body, the exact rotation increment over each sample interval.
//! The errors, per triad: a constant bias, a bias instability (first-order Gauss–Markov), a
//! scale-factor and misalignment matrix, white noise (angle / velocity random walk), and the
//! quantisation of increments with the residual carried over, as a real device does.
//!
//! A scenario may add a parked vehicle's disturbances ([`Vehicle`]): engine vibration, rocking,
//! occupants and settling, a heading wander; [`Scenario::vehicle`] and
//! [`ImuSpec::real_record`] reproduce a real record.

mod vehicle;
mod wave;

#[cfg(test)]
pub(crate) use vehicle::Settling;
pub use vehicle::Vehicle;

use crate::physics::{self, Datasheet, EARTH_RATE_RAD_S, deg_h_to_rad_s};
use crate::sample::Sample;
use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::f64::consts::PI;
use vehicle::Motion;
use wave::{Wave, sum};

/// Correlation time of the modelled bias instability, seconds. Bias instability is flicker
/// noise; a Gauss–Markov process with a correlation time as long as a typical window behaves
/// like it over that window.
pub(crate) const BIAS_CORRELATION_S: f64 = 300.0;

/// A sensor grade: the noise figures of METHOD.md §4.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Grade {
    /// No errors at all.
    Ideal,
    /// A navigation-grade ring-laser gyro IMU: 0.002 °/√h, 0.003 °/h.
    Navigation,
    /// A tactical fibre-optic IMU, KVH 1750 class: 0.012 °/√h, 0.05 °/h.
    Tactical,
    /// A MEMS IMU, STIM300 class: 0.15 °/√h, 0.5 °/h.
    Mems,
}

impl Grade {
    /// Every grade.
    pub(crate) const ALL: [Grade; 4] = [
        Grade::Ideal,
        Grade::Navigation,
        Grade::Tactical,
        Grade::Mems,
    ];

    /// The config's name for it.
    pub fn as_str(self) -> &'static str {
        match self {
            Grade::Ideal => "ideal",
            Grade::Navigation => "navigation",
            Grade::Tactical => "tactical",
            Grade::Mems => "mems",
        }
    }

    /// The datasheet figures. The gyro figures are METHOD.md §4's; the accelerometer ones are
    /// typical of the same classes (navigation: 20 µg; KVH 1750 and STIM300: 0.05 mg).
    pub fn datasheet(self) -> Datasheet {
        match self {
            // No noise at all.
            Grade::Ideal => Datasheet {
                gyro_arw_deg_rt_h: 0.0,
                gyro_bias_instability_deg_h: 0.0,
                accel_vrw_m_s_rt_h: 0.0,
                accel_bias_instability_m_s2: 0.0,
            },
            // Ring-laser gyros; accelerometers of 20 µg.
            Grade::Navigation => Datasheet {
                gyro_arw_deg_rt_h: 0.002,
                gyro_bias_instability_deg_h: 0.003,
                accel_vrw_m_s_rt_h: 0.01,
                accel_bias_instability_m_s2: 0.0002,
            },
            // A FOG of the KVH 1750 class: the estimator's default.
            Grade::Tactical => Datasheet::TACTICAL,
            // A MEMS IMU of the STIM300 class.
            Grade::Mems => Datasheet {
                gyro_arw_deg_rt_h: 0.15,
                gyro_bias_instability_deg_h: 0.5,
                accel_vrw_m_s_rt_h: 0.07,
                accel_bias_instability_m_s2: 0.0005,
            },
        }
    }
}

impl std::str::FromStr for Grade {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Grade::ALL
            .into_iter()
            .find(|g| g.as_str() == s)
            .ok_or_else(|| format!("unknown grade {s:?} (ideal, navigation, tactical, mems)"))
    }
}

/// The error model of one triad, SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriadErrors {
    /// White noise density: rad/√s for gyros (ARW), m/s/√s for accelerometers (VRW).
    pub white: f64,
    /// Constant (turn-on) bias: rad/s or m/s².
    pub bias: Vector3<f64>,
    /// Bias instability, the Gauss–Markov σ: rad/s or m/s².
    pub bias_instability: f64,
    /// Gauss–Markov correlation time, seconds.
    pub bias_correlation_s: f64,
    /// Measured = `matrix · true`: scale factors on the diagonal, misalignment off it.
    pub matrix: Matrix3<f64>,
    /// Increment quantum (rad or m/s); 0 = none.
    pub quantum: f64,
}

impl TriadErrors {
    /// No error.
    pub(crate) const NONE: TriadErrors = TriadErrors {
        white: 0.0,
        bias: Vector3::new(0.0, 0.0, 0.0),
        bias_instability: 0.0,
        bias_correlation_s: BIAS_CORRELATION_S,
        matrix: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        quantum: 0.0,
    };
}

/// The whole IMU's error model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuSpec {
    /// Gyro errors.
    pub gyro: TriadErrors,
    /// Accelerometer errors.
    pub accel: TriadErrors,
}

impl ImuSpec {
    /// The noise figures of a grade: white noise and bias instability, no constant bias, no
    /// scale or misalignment error, no quantisation.
    pub fn grade(grade: Grade) -> Self {
        let d = grade.datasheet();
        ImuSpec {
            gyro: TriadErrors {
                white: d.gyro_arw(),
                bias_instability: d.gyro_bias_instability(),
                ..TriadErrors::NONE
            },
            accel: TriadErrors {
                white: d.accel_vrw(),
                bias_instability: d.accel_bias_instability_m_s2,
                ..TriadErrors::NONE
            },
        }
    }

    /// White noise only: the grade's ARW and VRW, nothing else.
    pub fn white_only(grade: Grade) -> Self {
        let mut s = ImuSpec::grade(grade);
        s.gyro.bias_instability = 0.0;
        s.accel.bias_instability = 0.0;
        s
    }

    /// The IMU of the parked-vehicle record ([`Vehicle::REAL_RECORD`]): a ring-laser-gyro IMU
    /// with navigation-grade noise, increments in quanta of 0.1″ (gyro) and 125 µg·s
    /// (accelerometer), and a turn-on gyro bias of 0.03 °/h on each axis, its signs drawn from
    /// `seed`. The figures are the spec's own fields (`gyro.quantum`, `gyro.bias`, …).
    pub fn real_record(seed: u64) -> Self {
        let mut s = ImuSpec::grade(Grade::Navigation);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(BIAS_STREAM);
        let bias = deg_h_to_rad_s(REAL_RECORD_GYRO_BIAS_DEG_H);
        s.gyro.bias = Vector3::from_fn(|_, _| if rng.random_bool(0.5) { bias } else { -bias });
        s.gyro.quantum = REAL_RECORD_GYRO_QUANTUM_RAD;
        s.accel.quantum = REAL_RECORD_ACCEL_QUANTUM_M_S;
        s
    }

    /// This IMU with turn-on biases drawn from `seed`: N(0, `gyro_rad_s`²) per gyro and
    /// N(0, `accel_m_s2`²) per accelerometer, added to its constant biases (a power-up's).
    pub fn with_turn_on(mut self, gyro_rad_s: f64, accel_m_s2: f64, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(TURN_ON_STREAM);
        self.gyro.bias += normal3(&mut rng) * gyro_rad_s;
        self.accel.bias += normal3(&mut rng) * accel_m_s2;
        self
    }
}

/// The record's gyro quantum: 0.1″ per increment (10 °/h per count at 100 Hz).
pub(crate) const REAL_RECORD_GYRO_QUANTUM_RAD: f64 = 0.1 / 3600.0 * PI / 180.0;

/// The record's accelerometer quantum: 125 µg·s per increment (12.5 mg per count at 100 Hz).
pub(crate) const REAL_RECORD_ACCEL_QUANTUM_M_S: f64 = 125e-6 * physics::STANDARD_GRAVITY;

/// The record's gyro bias, °/h per axis.
pub(crate) const REAL_RECORD_GYRO_BIAS_DEG_H: f64 = 0.03;

/// The seed's stream for [`ImuSpec::real_record`]'s bias signs (0 is the simulator's noise,
/// 1–4 the vehicle's parts).
const BIAS_STREAM: u64 = 5;
/// The seed's stream for [`ImuSpec::with_turn_on`].
const TURN_ON_STREAM: u64 = 6;

/// A heading change: a smooth (cosine) ramp of `delta_deg` over `duration_s` from `start_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Turn {
    /// Start, seconds of simulated time.
    pub start_s: f64,
    /// Duration, seconds (> 0).
    pub duration_s: f64,
    /// Heading change, degrees.
    pub delta_deg: f64,
    /// 0: turned in place (a turntable, a tracked vehicle). Otherwise driven: the vehicle
    /// speeds up along its x-axis and slows to a stop over the turn with a peak tangential
    /// acceleration of this many m/s², and feels the turn's centripetal acceleration too.
    pub driven_m_s2: f64,
}

impl Turn {
    /// The fraction of the turn done at `t`, 0…1.
    fn progress(&self, t: f64) -> f64 {
        ((t - self.start_s) / self.duration_s).clamp(0.0, 1.0)
    }

    /// The heading turned by `t`, degrees.
    fn turned_deg(&self, t: f64) -> f64 {
        self.delta_deg * (1.0 - (PI * self.progress(t)).cos()) / 2.0
    }

    /// The speed at `t`, m/s: `A T / 2π · (1 − cos 2πx)`, from rest to rest.
    fn speed(&self, t: f64) -> f64 {
        let x = self.progress(t);
        self.driven_m_s2 * self.duration_s / (2.0 * PI) * (1.0 - (2.0 * PI * x).cos())
    }
}

/// Quasi-static sway: roll and pitch wander as a sum of sinusoids, like wind on a parked
/// vehicle. Frequencies and phases are drawn from the simulator's seed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sway {
    /// Peak tilt, degrees, per axis.
    pub amplitude_deg: f64,
    /// Lowest frequency, Hz.
    pub min_hz: f64,
    /// Highest frequency, Hz.
    pub max_hz: f64,
}

impl Sway {
    /// ±0.05° at 0.2–2 Hz.
    pub const WIND: Sway = Sway {
        amplitude_deg: 0.05,
        min_hz: 0.2,
        max_hz: 2.0,
    };
}

/// Where the IMU is and how it moves.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Latitude, degrees.
    pub latitude_deg: f64,
    /// Height, metres (normal gravity).
    pub height_m: f64,
    /// Initial roll, degrees.
    pub roll_deg: f64,
    /// Initial pitch, degrees.
    pub pitch_deg: f64,
    /// Initial heading, degrees.
    pub heading_deg: f64,
    /// Sway, if any.
    pub sway: Option<Sway>,
    /// Heading changes, in time order.
    pub turns: Vec<Turn>,
    /// A parked vehicle's disturbances, if any. They compose with the sway and the turns.
    pub vehicle: Option<Vehicle>,
}

impl Scenario {
    /// Still at a latitude, in an attitude.
    pub fn still(latitude_deg: f64, roll_deg: f64, pitch_deg: f64, heading_deg: f64) -> Self {
        Scenario {
            latitude_deg,
            height_m: 0.0,
            roll_deg,
            pitch_deg,
            heading_deg,
            sway: None,
            turns: Vec::new(),
            vehicle: None,
        }
    }

    /// Parked at a latitude, in an attitude, disturbed like the real record
    /// ([`Vehicle::REAL_RECORD`]).
    pub fn vehicle(latitude_deg: f64, roll_deg: f64, pitch_deg: f64, heading_deg: f64) -> Self {
        Scenario {
            vehicle: Some(Vehicle::REAL_RECORD),
            ..Scenario::still(latitude_deg, roll_deg, pitch_deg, heading_deg)
        }
    }

    /// Still positions `step_deg` apart in heading, `dwell_s` each, turning for `turn_s`
    /// between them (the paper's Fig. 3 experiment uses 30° steps).
    pub fn steps(self, count: usize, step_deg: f64, dwell_s: f64, turn_s: f64) -> Self {
        let headings: Vec<f64> = (0..count).map(|i| i as f64 * step_deg).collect();
        self.positions(&headings, dwell_s, turn_s, 0.0)
    }

    /// Still positions at `headings` (degrees, from the initial heading, in order), `dwell_s`
    /// each, turning for `turn_s` from one to the next: in place when `driven_m_s2` is 0,
    /// else driven (see [`Turn::driven_m_s2`]).
    pub fn positions(
        mut self,
        headings: &[f64],
        dwell_s: f64,
        turn_s: f64,
        driven_m_s2: f64,
    ) -> Self {
        self.turns = headings
            .windows(2)
            .enumerate()
            .map(|(i, w)| Turn {
                start_s: (i + 1) as f64 * dwell_s + i as f64 * turn_s,
                duration_s: turn_s,
                delta_deg: w[1] - w[0],
                driven_m_s2,
            })
            .collect();
        self
    }

    fn moves(&self) -> bool {
        self.sway.is_some() || !self.turns.is_empty() || self.vehicle.is_some_and(|v| v.moves())
    }
}

/// Sinusoids per axis in the sway.
const SWAY_WAVES: usize = 3;

/// The IMU model: an endless stream of [`Sample`]s.
#[derive(Clone, Debug)]
pub struct Simulator {
    spec: ImuSpec,
    scenario: Scenario,
    dt: f64,
    rng: ChaCha8Rng,
    k: u64,
    earth_rate_nav: Vector3<f64>,
    force_nav: Vector3<f64>,
    /// Truth in body axes when the body does not move.
    still: Option<(Vector3<f64>, Vector3<f64>)>,
    sway: [[Wave; SWAY_WAVES]; 2],
    /// The vehicle's motion, from streams of the seed of their own.
    motion: Option<Motion>,
    gyro_gm: Vector3<f64>,
    accel_gm: Vector3<f64>,
    gyro_residual: Vector3<f64>,
    accel_residual: Vector3<f64>,
}

impl Simulator {
    /// A simulator at `rate_hz` samples per second, seeded.
    pub fn new(spec: ImuSpec, scenario: Scenario, rate_hz: f64, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let lat = scenario.latitude_deg.to_radians();
        let earth_rate_nav = EARTH_RATE_RAD_S * Vector3::new(lat.cos(), 0.0, -lat.sin());
        let force_nav = Vector3::new(0.0, 0.0, -physics::normal_gravity(lat, scenario.height_m));
        let mut sway = [[Wave::NONE; SWAY_WAVES]; 2];
        if let Some(s) = scenario.sway {
            for axis in &mut sway {
                for w in axis.iter_mut() {
                    let hz = rng.random_range(s.min_hz..=s.max_hz);
                    *w = Wave {
                        // Peak of the sum is at most the amplitude.
                        amplitude: s.amplitude_deg.to_radians() / SWAY_WAVES as f64,
                        omega: 2.0 * PI * hz,
                        phase: rng.random_range(0.0..2.0 * PI),
                    };
                }
            }
        }
        let motion = scenario
            .vehicle
            .filter(Vehicle::moves)
            .map(|v| Motion::new(&v, seed));
        // Start the bias instability in its stationary distribution.
        let gyro_gm = normal3(&mut rng) * spec.gyro.bias_instability;
        let accel_gm = normal3(&mut rng) * spec.accel.bias_instability;
        let mut sim = Simulator {
            spec,
            dt: 1.0 / rate_hz,
            rng,
            k: 0,
            earth_rate_nav,
            force_nav,
            still: None,
            sway,
            motion,
            gyro_gm,
            accel_gm,
            gyro_residual: Vector3::zeros(),
            accel_residual: Vector3::zeros(),
            scenario,
        };
        if !sim.scenario.moves() {
            let c = sim.attitude(0.0);
            sim.still = Some((c.inverse() * earth_rate_nav, c.inverse() * force_nav));
        }
        sim
    }

    /// Body-to-NED rotation at time `t`: the initial attitude, turned about the vertical by the
    /// turns so far, then tilted about the horizontal north and east axes by the sway (wind
    /// rocks a parked vehicle about horizontal axes, whatever the IMU's own mounting). A
    /// vehicle adds its heading wander and yaw rocking to the turns, its settling and rocking
    /// to the tilt, and its engine's angular vibration in body axes, under all of them.
    pub fn attitude(&self, t: f64) -> Rotation3<f64> {
        let s = &self.scenario;
        let turned = self.turned_deg(t);
        let base = Rotation3::from_euler_angles(
            s.roll_deg.to_radians(),
            s.pitch_deg.to_radians(),
            s.heading_deg.to_radians(),
        );
        let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), turned.to_radians());
        let sway = Rotation3::from_scaled_axis(Vector3::new(
            sum(&self.sway[0], t),
            sum(&self.sway[1], t),
            0.0,
        ));
        let Some(m) = &self.motion else {
            return sway * turn * base;
        };
        let yaw = Rotation3::from_axis_angle(&Vector3::z_axis(), m.yaw(t));
        Rotation3::from_scaled_axis(m.tilt(t)) * sway * yaw * turn * base * m.vibration(t)
    }

    /// Heading turned by the scenario's turns at `t`, degrees.
    fn turned_deg(&self, t: f64) -> f64 {
        self.scenario
            .turns
            .iter()
            .map(|turn| turn.turned_deg(t))
            .sum()
    }

    /// Velocity over the ground at `t` from the driven turns, NED, m/s: along the heading.
    fn ground_velocity(&self, t: f64) -> Vector3<f64> {
        let speed: f64 = self.scenario.turns.iter().map(|turn| turn.speed(t)).sum();
        if speed == 0.0 {
            return Vector3::zeros();
        }
        let heading = (self.scenario.heading_deg + self.turned_deg(t)).to_radians();
        speed * Vector3::new(heading.cos(), heading.sin(), 0.0)
    }

    /// True body rate (rad/s) and specific force (m/s²) over the interval from `t0` to
    /// `t0 + dt`.
    fn truth(&self, t0: f64) -> (Vector3<f64>, Vector3<f64>) {
        if let Some(still) = self.still {
            return still;
        }
        let c0 = self.attitude(t0);
        let c1 = self.attitude(t0 + self.dt);
        // Rotation of the body relative to NED over the interval, in body axes.
        let turned = rotation_vector(&(c0.inverse() * c1)) / self.dt;
        let c_mid = c0.slerp(&c1, 0.5);
        let omega = c_mid.inverse() * self.earth_rate_nav + turned;
        let mut f = (c0.inverse() * self.force_nav + c1.inverse() * self.force_nav) / 2.0;
        f += c_mid.inverse() * (self.ground_velocity(t0 + self.dt) - self.ground_velocity(t0))
            / self.dt;
        if let Some(m) = &self.motion {
            f += (m.velocity(t0 + self.dt) - m.velocity(t0)) / self.dt;
        }
        (omega, f)
    }

    /// The next sample.
    pub fn next_sample(&mut self) -> Sample {
        let t0 = self.k as f64 * self.dt;
        let (omega, f) = self.truth(t0);
        let gyro = measure(
            &self.spec.gyro,
            &omega,
            self.dt,
            &mut self.gyro_gm,
            &mut self.gyro_residual,
            &mut self.rng,
        );
        let accel = measure(
            &self.spec.accel,
            &f,
            self.dt,
            &mut self.accel_gm,
            &mut self.accel_residual,
            &mut self.rng,
        );
        self.k += 1;
        Sample::new(t0 + self.dt, self.dt, gyro, accel)
    }
}

impl Iterator for Simulator {
    type Item = Sample;
    fn next(&mut self) -> Option<Sample> {
        Some(self.next_sample())
    }
}

/// The rotation vector of `r`, accurate for small angles too: nalgebra's `scaled_axis` takes the
/// angle from the trace by `acos`, which cannot resolve a rotation under ~1e-8 rad (a slow
/// drift over one sample) and loses digits well above it.
fn rotation_vector(r: &Rotation3<f64>) -> Vector3<f64> {
    let m = r.matrix();
    // sin θ times the axis, and cos θ.
    let sin_axis = Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    ) / 2.0;
    let sin = sin_axis.norm();
    if sin == 0.0 {
        // No rotation (a half turn over one sample does not happen here).
        return Vector3::zeros();
    }
    sin_axis * (sin.atan2((m.trace() - 1.0) / 2.0) / sin)
}

fn normal3(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    Vector3::new(
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
    )
}

/// One triad's output for a true input over `dt`.
fn measure(
    e: &TriadErrors,
    truth: &Vector3<f64>,
    dt: f64,
    gm: &mut Vector3<f64>,
    residual: &mut Vector3<f64>,
    rng: &mut ChaCha8Rng,
) -> Vector3<f64> {
    let mut out = e.matrix * truth + e.bias;
    if e.bias_instability > 0.0 {
        let a = (-dt / e.bias_correlation_s).exp();
        *gm = *gm * a + normal3(rng) * (e.bias_instability * (1.0 - a * a).sqrt());
        out += *gm;
    }
    if e.white > 0.0 {
        out += normal3(rng) * (e.white / dt.sqrt());
    }
    if e.quantum > 0.0 {
        let increment = out * dt + *residual;
        let q = increment.map(|x| (x / e.quantum).round() * e.quantum);
        *residual = increment - q;
        out = q / dt;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ideal_still_gives_the_exact_vectors() {
        let mut sim = Simulator::new(
            ImuSpec::grade(Grade::Ideal),
            Scenario::still(50.45, 3.0, -2.0, 123.0),
            100.0,
            1,
        );
        let s = sim.next_sample();
        let sol = physics::solve(&s.gyro, &s.accel).unwrap();
        assert!((sol.latitude.to_degrees() - 50.45).abs() < 1e-12);
        assert!((sol.earth_rate - EARTH_RATE_RAD_S).abs() < 1e-18);
        assert!((sol.gravity - physics::normal_gravity(50.45f64.to_radians(), 0.0)).abs() < 1e-12);
        let att = sol.attitude();
        assert!((att.roll.to_degrees() - 3.0).abs() < 1e-9);
        assert!((att.pitch.to_degrees() + 2.0).abs() < 1e-9);
        assert!((att.heading.unwrap().to_degrees() - 123.0).abs() < 1e-9);
        assert!((s.time_s - 0.01).abs() < 1e-15 && s.dt_s == 0.01);
    }

    #[test]
    fn seeded_and_reproducible() {
        let make = |seed| {
            let mut sc = Scenario::still(10.0, 0.0, 0.0, 0.0);
            sc.sway = Some(Sway::WIND);
            Simulator::new(ImuSpec::grade(Grade::Mems), sc, 200.0, seed)
                .take(500)
                .collect::<Vec<_>>()
        };
        assert_eq!(make(7), make(7));
        assert_ne!(make(7), make(8));
    }

    #[test]
    fn white_noise_has_the_datasheet_density() {
        let spec = ImuSpec::white_only(Grade::Tactical);
        let rate = 100.0;
        let n = 200_000;
        let sim = Simulator::new(spec, Scenario::still(0.0, 0.0, 0.0, 0.0), rate, 3);
        let truth = EARTH_RATE_RAD_S;
        let var: f64 = sim.take(n).map(|s| (s.gyro.x - truth).powi(2)).sum::<f64>() / n as f64;
        let want = spec.gyro.white.powi(2) * rate;
        assert!((var / want - 1.0).abs() < 0.02, "{var} vs {want}");
    }

    #[test]
    fn a_turn_turns_the_body_by_its_angle() {
        let mut sc = Scenario::still(45.0, 0.0, 0.0, 10.0);
        sc.turns.push(Turn {
            start_s: 1.0,
            duration_s: 3.0,
            delta_deg: 30.0,
            driven_m_s2: 0.0,
        });
        let sim = Simulator::new(ImuSpec::grade(Grade::Ideal), sc, 100.0, 1);
        let earth = sim.attitude(0.0).inverse() * sim.earth_rate_nav;
        // Integrate the body rate less the Earth rate (small over 5 s) about z: 30°.
        let angle: f64 = sim.take(500).map(|s| (s.gyro.z - earth.z) * s.dt_s).sum();
        assert!(
            (angle.to_degrees() - 30.0).abs() < 0.01,
            "{}",
            angle.to_degrees()
        );
    }

    #[test]
    fn the_rotation_vector_is_exact_for_small_angles_too() {
        let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
        for angle in [1e-12, 1e-9, 3e-7, 1e-4, 0.1, 2.0] {
            let r = Rotation3::from_scaled_axis(axis * angle);
            let v = rotation_vector(&r);
            assert!((v - axis * angle).norm() <= 1e-9 * angle, "{angle}: {v}");
        }
        // Where nalgebra's acos of the trace cannot tell the angle.
        let tiny = Rotation3::from_scaled_axis(axis * 1e-9);
        assert!((tiny.scaled_axis().norm() - 1e-9).abs() > 1e-10);
        assert_eq!(rotation_vector(&Rotation3::identity()), Vector3::zeros());
    }

    #[test]
    fn quantisation_keeps_the_sum() {
        let mut spec = ImuSpec::grade(Grade::Ideal);
        spec.gyro.quantum = 1e-6;
        let sim = Simulator::new(spec, Scenario::still(60.0, 0.0, 0.0, 0.0), 1000.0, 1);
        let samples: Vec<_> = sim.take(10_000).collect();
        // Each increment is a whole number of quanta, yet the sum is exact to one quantum.
        for s in &samples[..10] {
            let q = s.gyro.x * s.dt_s / 1e-6;
            assert!((q - q.round()).abs() < 1e-6);
        }
        let total: f64 = samples.iter().map(|s| s.gyro.x * s.dt_s).sum();
        let want = EARTH_RATE_RAD_S * 60f64.to_radians().cos() * 10.0;
        assert!((total - want).abs() <= 1e-6, "{total} vs {want}");
    }
}
