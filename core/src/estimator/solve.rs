//! The window's estimate: the latitude by the atan2 form from the window means (sway-compensated
//! when the base rocks), its σ from the noise in those means (module `noise`) through the
//! Jacobian of METHOD.md §4 floored by the datasheet figures, the scalar checks of METHOD.md §7, the
//! attitude of METHOD.md §9 and the time still needed to converge.

use super::config::{EstimatorConfig, FLOOR_MARGIN, MIN_BLOCKS};
use super::noise::Series;
use super::positions::{self, Combined, Positions, Segment};
use super::sway;
use super::window::Window;
use crate::physics::{self, Solution};
use gyrolat_proto::{Estimate, Fault, Faults};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use std::f64::consts::FRAC_PI_2;

/// The scalar checks' tolerance widens by this many σ of the measured norm.
const CHECK_SIGMAS: f64 = 3.0;

/// What a block close solves: the estimate (status left for the caller: it knows the phase and
/// the device's own flags), the segment now for the positions to keep, and the body-axes rate
/// it measures, for the motion detector and the integration of a move (`None` when there is no
/// estimate).
pub(crate) struct Solved {
    pub estimate: Estimate,
    pub segment: Option<Segment>,
    pub earth_rate_body: Option<Vector3<f64>>,
}

/// The estimate of `window` combined with the stored `positions`.
pub(crate) fn solve(window: &Window, positions: &Positions, c: &EstimatorConfig) -> Solved {
    let stats = window.stats();
    let mut e = Estimate {
        window_s: stats.weight,
        samples: stats.samples,
        ..Estimate::EMPTY
    };
    let nothing = |estimate| Solved {
        estimate,
        segment: None,
        earth_rate_body: None,
    };
    let (Some(cov), true) = (stats.covariance_of_mean(), stats.blocks >= MIN_BLOCKS) else {
        return nothing(e);
    };
    let m = stats.mean();
    let mut omega = Vector3::new(m[0], m[1], m[2]);
    let f = Vector3::new(m[3], m[4], m[5]);
    let Ok(sol) = physics::solve(&omega, &f) else {
        // All-zero means: no sensible vectors at all. Both checks fail.
        e.faults.insert(Fault::EarthRate);
        e.faults.insert(Fault::Gravity);
        return nothing(e);
    };
    let t = stats.weight;
    let accel_up_var =
        (sol.up.transpose() * cov.fixed_view::<3, 3>(3, 3) * sol.up)[(0, 0)].max(0.0);
    let sway = sway::analyse(
        stats,
        &omega,
        &sol.up,
        sol.gravity,
        accel_up_var,
        c.accel_bias_instability,
    );
    let tilt_var = sway.map_or(0.0, |s| s.tilt_var);
    let sway = sway.filter(|s| s.swaying());
    let mean_omega = omega;
    if let Some(s) = &sway {
        omega += s.correction;
    }

    let segment = segment(
        window,
        &sol,
        (omega, mean_omega, f),
        sway.as_ref(),
        tilt_var,
        c,
    );
    let solved = |estimate| Solved {
        estimate,
        segment: Some(segment),
        earth_rate_body: Some(omega),
    };
    let Some(comb) = positions.combine(&segment, c) else {
        e.faults.insert(Fault::EarthRate);
        return solved(e);
    };
    let Some((sol, var)) = latitude(&comb) else {
        e.faults.insert(Fault::EarthRate);
        return solved(e);
    };
    // What staying here longer cannot take away: the rest falls as 1/T.
    let floor = positions
        .combine_floor(&segment, c)
        .and_then(|k| latitude(&k))
        .map_or(0.0, |(_, v)| v)
        .min(var);
    let (w, g) = (comb.gyro.vector, comb.accel.vector);
    e.sway = sway.is_some();
    e.faults = scalar_checks(&sol, &comb, c);
    e.lat_deg = Some(sol.latitude.to_degrees());
    e.sigma_deg = Some(var.sqrt().to_degrees());
    // A sliding window caps the averaging: the data's part falls as 1/T only until it is full.
    let reachable = if c.window_s > 0.0 {
        floor + (var - floor) * (t / c.window_s).min(1.0)
    } else {
        floor
    };
    e.sigma_floor_deg = Some(reachable.sqrt().to_degrees());
    // Waiting is over when what it can still take away is small beside what it leaves, the
    // turn-on bias not counted: a turn removes that, waiting never does (the advice says what
    // a turn buys), and a σ it dominates would call a 2-minute record of an uncalibrated
    // gyro done while its bias instability and noise are still being averaged down.
    let settled = positions
        .combine_floor(&segment, &c.calibrated())
        .and_then(|k| latitude(&k))
        .map_or(0.0, |(_, v)| v)
        .min(floor);
    e.waited_out =
        settled + (var - floor) <= (1.0 + FLOOR_MARGIN).powi(2) * (settled + (reachable - floor));
    e.earth_rate_deg_h = Some(physics::rad_s_to_deg_h(sol.earth_rate));
    e.gravity_m_s2 = Some(sol.gravity);
    e.lat_paper_deg = physics::solve_paper(&w, &g).ok().map(f64::to_degrees);
    attitude(&mut e, &sol, &comb, positions);
    biases(&mut e, &sol, &comb, &segment, c);
    // The best turn and what it would buy; whether to advise it is the estimator's (it keeps
    // advice steady across block closes).
    if let Some((deg, after)) =
        positions.best_turn(&segment, &sol.up, c, |k| latitude(k).map(|(_, v)| v))
    {
        e.advice_turn_deg = Some(deg);
        e.advice_sigma_deg = Some(after.sqrt().to_degrees());
    }
    e.eta_s = eta(t, var - floor, floor, c);
    solved(e)
}

/// The segment a window makes: its means (`omega` sway-corrected, `mean_omega` as measured, `f`)
/// and the covariances of those means, from the noise that is in them at the window's length.
fn segment(
    window: &Window,
    sol: &Solution,
    (omega, mean_omega, f): (Vector3<f64>, Vector3<f64>, Vector3<f64>),
    sway: Option<&sway::SwayAnalysis>,
    tilt_var: f64,
    c: &EstimatorConfig,
) -> Segment {
    let t = window.stats().weight;
    // The segment now: its means and the covariances of those means, from the noise that is
    // in them at the window's length (module `noise`), along north, east and up: the plain
    // means' own, or under sway the corrected rate's along the horizontal (the correction
    // takes out the tilt that moves ω and f together, and the accelerometers' noise is then
    // the same in every direction as along up, which no tilt reaches). Never under the
    // datasheet white noise (METHOD.md §4).
    let noise = window.noise();
    let east = sol.north.cross(&sol.up);
    let dirs = [sol.north, east, sol.up];
    let along = |series, d: &Vector3<f64>, mean: &Vector3<f64>, white| {
        noise.variance_of_mean(series, d, mean, t, white)
    };
    let var = |v: Option<f64>| v.unwrap_or(0.0);
    // The sensors' white noise is their datasheet's (`[sensor]`): what a parked vehicle's means
    // hold beyond it is the base's motion, bounded in angle (a yaw wobble in the vertical gyro,
    // which no window tells from white noise by its Allan variance, but whose spread it
    // measures), and counts as such (module `noise`). Under sway the horizontal corrected rate
    // holds the accelerometers' noise too, which hides the gyros' white noise from its fit: its
    // own fit counts only where it resolves more than the datasheet's.
    let (gyro, accel) = (c.gyro_arw.powi(2), c.accel_vrw.powi(2));
    let gyro_var = |i: usize| match &sway {
        Some(s) if i < 2 => {
            var(along(
                Series::Corrected { up: sol.up },
                &dirs[i],
                &mean_omega,
                gyro,
            )) + s.drift_var
        }
        None if i < 2 => var(along(Series::Gyro, &dirs[i], &mean_omega, gyro)) + tilt_var,
        _ => var(along(Series::Gyro, &dirs[i], &mean_omega, gyro)),
    };
    let c_omega = (0..3).fold(Matrix3::zeros(), |m, i| {
        m + dirs[i] * dirs[i].transpose() * gyro_var(i)
    });
    let c_f = match &sway {
        None => (0..3).fold(Matrix3::zeros(), |m, i| {
            m + dirs[i] * dirs[i].transpose() * var(along(Series::Accel, &dirs[i], &f, accel))
        }),
        Some(_) => Matrix3::identity() * var(along(Series::Accel, &sol.up, &f, accel)),
    };
    Segment {
        omega,
        f,
        c_omega: floored(&c_omega, c.gyro_arw.powi(2) / t),
        c_f: floored(&c_f, c.accel_vrw.powi(2) / t),
    }
}

/// The attitude of METHOD.md §9 with its σ, and the positions combined.
fn attitude(e: &mut Estimate, sol: &Solution, comb: &Combined, positions: &Positions) {
    let att = sol.attitude();
    e.roll_deg = Some(att.roll.to_degrees());
    e.pitch_deg = Some(att.pitch.to_degrees());
    e.heading_deg = att.heading.map(f64::to_degrees);
    // METHOD.md §9: heading error ≈ δW_east / (Ω cos φ); tilt error ≈ δG_horizontal / g.
    let east = sol.north.cross(&sol.up);
    let along = |m: &Matrix3<f64>, v: &Vector3<f64>| v.dot(&(m * v)).max(0.0);
    let cg = &comb.accel.cov;
    e.tilt_sigma_deg =
        Some((along(cg, &sol.north).max(along(cg, &east)).sqrt() / sol.gravity).to_degrees());
    e.heading_sigma_deg = att
        .heading
        .map(|_| (along(&comb.gyro.cov, &east).sqrt() / sol.horizontal_rate).to_degrees());
    e.positions = comb.count as u8;
    e.heading_spread_deg = Some(positions::heading_spread(
        positions.maps(),
        &sol.north,
        &east,
    ));
}

/// The gyro bias where turns observed it, and what this power-up's sensors show beyond the
/// Earth rate and gravity the estimate implies.
fn biases(
    e: &mut Estimate,
    sol: &Solution,
    comb: &Combined,
    segment: &Segment,
    c: &EstimatorConfig,
) {
    let prior = positions::common(c.gyro_turn_on_bias, c.gyro_bias_instability).sqrt();
    for i in 0..3 {
        let sigma = comb.gyro.bias_cov[(i, i)].max(0.0).sqrt();
        // A component is observed once the data have cut its prior σ by half.
        if sigma < 0.5 * prior {
            e.gyro_bias_deg_h[i] = Some(physics::rad_s_to_deg_h(comb.gyro.bias[i]));
            e.gyro_bias_sigma_deg_h[i] = Some(physics::rad_s_to_deg_h(sigma));
        }
    }
    // What this power-up's sensors show beyond the Earth rate and gravity the estimate implies
    // (METHOD.md §10): the means now less `Ω (cos φ n + sin φ u)` and `γ u`. In one position
    // the latitude and attitude come from these very means, so only the norms' excess is left
    // (the part of the bias that one position observes); after turns, the gyro part holds the
    // vertical bias too, `v − Ω sin φ`.
    let implied_w =
        physics::EARTH_RATE_RAD_S * (sol.latitude.cos() * sol.north + sol.latitude.sin() * sol.up);
    let implied_f = physics::normal_gravity(sol.latitude, c.height_m) * sol.up;
    e.gyro_residual_deg_h = Some(
        (segment.omega - implied_w)
            .map(physics::rad_s_to_deg_h)
            .into(),
    );
    e.accel_residual_m_s2 = Some((segment.f - implied_f).into());
}

/// `c` raised, if its mean variance is under `white`, by the difference in every direction:
/// a few blocks' spread may say less than the sensor's datasheet noise.
fn floored(c: &Matrix3<f64>, white: f64) -> Matrix3<f64> {
    let mean = c.trace() / 3.0;
    if mean < white {
        c + Matrix3::identity() * (white - mean)
    } else {
        *c
    }
}

/// The latitude of a combination and its variance: the elevation of `W` above the horizontal
/// plane of `G`, with the known Earth rate weighing the horizontal and vertical parts of `W`
/// by their covariance (METHOD.md §10). Where they are known alike this is the atan2 form; where
/// the vertical holds a bias no turn observed, it leans on `arccos(h / Ω)`, whose error
/// `δh / (Ω sin φ)` that bias does not reach. The tilt of `G` towards north adds its own.
///
/// One position keeps the atan2 form and its variance: there the turn-on bias is the same in
/// every direction, and the known rate would add nothing but a way for the norm's errors (a
/// scale factor, vibration rectification) into the latitude. (Several positions with a gyro
/// scale error lean on a wrong `h`; the Earth-rate check reports it.)
fn latitude(comb: &Combined) -> Option<(Solution, f64)> {
    let known_rate = comb.count > 1;
    let mut sol = physics::solve(&comb.gyro.vector, &comb.accel.vector).ok()?;
    let (u, n, cw) = (sol.up, sol.north, &comb.gyro.cov);
    let s = Matrix2::new(
        n.dot(&(cw * n)),
        n.dot(&(cw * u)),
        u.dot(&(cw * n)),
        u.dot(&(cw * u)),
    );
    let tilt = n.dot(&(comb.accel.cov * n)).max(0.0) / sol.gravity.powi(2);
    if !known_rate {
        let (sin, cos) = sol.latitude.sin_cos();
        let j = Vector2::new(-sin, cos) / sol.earth_rate;
        return Some((sol, j.dot(&(s * j)) + tilt));
    }
    let p = s.try_inverse()?;
    let (h, v) = (sol.horizontal_rate, sol.vertical_rate);
    let rate = physics::EARTH_RATE_RAD_S;
    // Gauss–Newton on min rᵀ S⁻¹ r, r(φ) = (h − Ω cos φ, v − Ω sin φ), from the atan2 form.
    let mut phi = sol.latitude;
    let mut info = 0.0;
    for _ in 0..10 {
        let (sin, cos) = phi.sin_cos();
        let r = Vector2::new(h - rate * cos, v - rate * sin);
        let j = Vector2::new(rate * sin, -rate * cos);
        info = j.dot(&(p * j));
        if info.is_nan() || info <= 0.0 {
            return None;
        }
        let step = j.dot(&(p * r)) / info;
        phi = (phi - step).clamp(-FRAC_PI_2, FRAC_PI_2);
        if step.abs() < 1e-13 {
            break;
        }
    }
    sol.latitude = phi;
    Some((sol, 1.0 / info + tilt))
}

/// The scalar checks of METHOD.md §7: `|W|` against Ω and `|G|` against normal gravity, each with
/// its tolerance widened by 3σ of the estimated norm (which holds the turn-on bias no position
/// observed: a 1 °/h bias is no fault in an IMU that says so).
fn scalar_checks(sol: &Solution, comb: &Combined, c: &EstimatorConfig) -> Faults {
    let mut faults = Faults::default();
    let w_hat = comb.gyro.vector / sol.earth_rate;
    let u = sol.up;
    let var_w = w_hat.dot(&(comb.gyro.cov * w_hat)).max(0.0);
    let var_f = u.dot(&(comb.accel.cov * u)).max(0.0);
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
