//! The window's estimate: the latitude by the atan2 form from the window means (sway-compensated
//! when the base rocks), its σ from the block spread through the Jacobian of physics §4 floored
//! by the datasheet figures, the scalar checks of physics §7, the attitude of physics §9 and the
//! time still needed to converge.

use super::estimate::{Estimate, Fault, Faults};
use super::stats::Mat6;
use super::window::Window;
use super::{EstimatorConfig, MIN_BLOCKS, sway};
use crate::physics::{self, Solution};
use nalgebra::Vector3;

/// The scalar checks' tolerance widens by this many σ of the measured norm.
const CHECK_SIGMAS: f64 = 3.0;

/// The estimate of `window` (status left for the caller: it knows the phase and the device's
/// own flags), and the body-axes Earth rate it implies, for the motion detector (`None` when
/// there is no estimate).
pub(crate) fn solve(window: &Window, c: &EstimatorConfig) -> (Estimate, Option<Vector3<f64>>) {
    let stats = window.stats();
    let mut e = Estimate {
        window_s: stats.weight,
        samples: stats.samples,
        ..Estimate::EMPTY
    };
    let (Some(cov), true) = (stats.covariance_of_mean(), stats.blocks >= MIN_BLOCKS) else {
        return (e, None);
    };
    let m = stats.mean();
    let mut omega = Vector3::new(m[0], m[1], m[2]);
    let f = Vector3::new(m[3], m[4], m[5]);
    let Ok(mut sol) = physics::solve(&omega, &f) else {
        // All-zero means: no sensible vectors at all. Both checks fail.
        e.faults.insert(Fault::EarthRate);
        e.faults.insert(Fault::Gravity);
        return (e, None);
    };
    let t = stats.weight;
    let accel_up_var =
        (sol.up.transpose() * cov.fixed_view::<3, 3>(3, 3) * sol.up)[(0, 0)].max(0.0);
    let batch_variance = || window.vertical_batches().variance_of_mean();
    let sway = sway::analyse(
        stats,
        batch_variance,
        &omega,
        &sol.up,
        sol.gravity,
        accel_up_var,
        c.accel_bias_instability,
    )
    .filter(|s| s.swaying());
    if let Some(s) = &sway
        && let Ok(corrected) = physics::solve(&(omega + s.correction), &f)
    {
        omega += s.correction;
        sol = corrected;
    }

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
    let white = (c.gyro_arw / sol.earth_rate).powi(2) / t + (c.accel_vrw / sol.gravity).powi(2) / t;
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
    let var_east = match &sway {
        None => (east.transpose() * cov.fixed_view::<3, 3>(0, 0) * east)[(0, 0)].max(0.0),
        // The block spread holds the base's motion that the correction took out.
        Some(s) => s.horizontal_var,
    };
    let var_north_f =
        (sol.north.transpose() * cov.fixed_view::<3, 3>(3, 3) * sol.north)[(0, 0)].max(0.0);
    let var_east_f = (east.transpose() * cov.fixed_view::<3, 3>(3, 3) * east)[(0, 0)].max(0.0);
    e.tilt_sigma_deg = Some((var_north_f.max(var_east_f).sqrt() / sol.gravity).to_degrees());
    e.heading_sigma_deg = att.heading.map(|_| {
        ((var_east + c.gyro_bias_instability.powi(2)).sqrt() / sol.horizontal_rate).to_degrees()
    });
    e.eta_s = eta(t, white_var, floor, c);
    (e, Some(omega))
}

/// The scalar checks of physics §7: `|ω̄|` against Ω and `|f̄|` against normal gravity, each with
/// its tolerance widened by 3σ of the measured norm.
fn scalar_checks(sol: &Solution, omega: &Vector3<f64>, cov: &Mat6, c: &EstimatorConfig) -> Faults {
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
