//! Section (g): the IMU model of the real record on a parked vehicle: σ against the error, and
//! when the first `converged` comes; beside it, the same IMU on a still and a windy base.

use crate::common::{
    FirstConverged, Firsts, Floors, Report, attitude, config, mean, par_map, rms, session_at,
    site_latitude,
};
use crate::plot::{Line, plot_lines};
use gyrolat::estimator::EstimatorConfig;
use gyrolat::sim::{Grade, ImuSpec, Scenario, Sway, Vehicle};
use std::fmt::Write as _;

/// The base a [`vehicle`] run stands on.
#[derive(Clone, Copy, PartialEq)]
enum Base {
    Still,
    Wind,
    Vehicle,
}

/// Averaging times at which [`vehicle`] reads the estimate, seconds.
const VEHICLE_TIMES: [f64; 5] = [60.0, 120.0, 300.0, 600.0, 900.0];

/// The IMU model's sample rate for [`vehicle`]: the record's (its engine orders are 25–75 Hz).
const VEHICLE_RATE_HZ: f64 = 100.0;

/// What a [`vehicle`] run gives: (error, σ) at each of [`VEHICLE_TIMES`], and the first
/// `converged` report's time, error, σ and reason.
struct VehicleRun {
    at: Vec<(f64, f64)>,
    first_converged: Option<FirstConverged>,
}

/// One run on `base`: navigation grade is the record's laser gyro (`ImuSpec::real_record`'s
/// quanta) with a laser gyro's `[sensor]` (turn-on 0.03 °/h) and a turn-on bias drawn from
/// what that `[sensor]` says, N(0, 0.03²) per axis (the record's own ±0.03 °/h, one power-up,
/// has no tails: over seeds it would put 100 % of its part of the error inside 2σ, whatever
/// σ's honesty); tactical is the grade's IMU and datasheet floors. Either hemisphere, latitudes
/// 5–75°, roll and pitch within ±10°, any heading; the daemon's default target and
/// `min_duration_s`.
fn vehicle_run(base: Base, grade: Grade, seed: u64) -> VehicleRun {
    let (ro, pi, he) = attitude(seed);
    let lat = site_latitude(seed);
    let mut sc = Scenario::still(lat, ro / 3.0, pi / 3.0, he);
    match base {
        Base::Still => {}
        Base::Wind => sc.sway = Some(Sway::WIND),
        Base::Vehicle => sc.vehicle = Some(Vehicle::REAL_RECORD),
    }
    let (spec, cfg) = if grade == Grade::Navigation {
        let mut spec = ImuSpec::real_record(seed);
        // The record's turn-on gyro bias: the spec's, the same on each axis but for its sign.
        let turn_on = spec.gyro.bias.x.abs();
        spec.gyro.bias = nalgebra::Vector3::zeros();
        (
            spec.with_turn_on(turn_on, 0.0, seed),
            EstimatorConfig {
                gyro_turn_on_bias: turn_on,
                ..config(grade, Floors::WithBias)
            },
        )
    } else {
        (ImuSpec::grade(grade), config(grade, Floors::WithBias))
    };
    let mut at = Vec::new();
    let mut first_converged = None;
    let last = VEHICLE_TIMES[VEHICLE_TIMES.len() - 1];
    session_at(VEHICLE_RATE_HZ, spec, sc, seed, cfg, last, |t, e| {
        let (Some(l), Some(s)) = (e.lat_deg, e.sigma_deg) else {
            return;
        };
        if VEHICLE_TIMES.contains(&t) {
            at.push((l - lat, s));
        }
        if let (None, Some(by)) = (first_converged, e.converged_by) {
            first_converged = Some((t, l - lat, s, by));
        }
    });
    VehicleRun {
        at,
        first_converged,
    }
}

/// The RMS error, mean σ and 2σ coverage of `runs` at the `k`-th of [`VEHICLE_TIMES`].
fn at_time(runs: &[VehicleRun], k: usize) -> (f64, f64, f64) {
    let pairs: Vec<(f64, f64)> = runs.iter().filter_map(|v| v.at.get(k).copied()).collect();
    let cover = pairs.iter().filter(|p| p.0.abs() <= 2.0 * p.1).count() as f64 / pairs.len() as f64;
    (
        rms(&pairs.iter().map(|p| p.0).collect::<Vec<_>>()),
        mean(&pairs.iter().map(|p| p.1).collect::<Vec<_>>()),
        cover,
    )
}

/// Section (g): σ on a disturbed base, and when `converged` comes.
pub(crate) fn vehicle(r: &mut Report, runs: usize) {
    let _ = writeln!(
        r.md,
        "## (g) A parked vehicle: σ against the error, and the first `converged`\n\n\
         The IMU model of the real record (`Vehicle::REAL_RECORD`: engine vibration, rocking, tilt \
         steps and settling, a slow heading wander) at {VEHICLE_RATE_HZ} Hz through KVH bytes, {runs} \
         runs per grade, latitudes 5–75° in both hemispheres, roll and pitch within ±10°, any \
         heading, a window since the reset. Navigation is the record's laser gyro (0.03 °/h bias \
         per axis, coarse quanta) with a `[sensor]` that says so; tactical has the grade's \
         floors. First `converged`: the default target (0.1°) and `min_duration_s` (30 s).\n"
    );
    let mut ratio_lines: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for grade in [Grade::Navigation, Grade::Tactical] {
        let ratios = on_the_vehicle(r, grade, runs);
        ratio_lines.push((format!("vehicle, {}", grade.as_str()), ratios));
    }
    for (base, name) in [
        (Base::Still, "still, navigation"),
        (Base::Wind, "wind, navigation"),
    ] {
        let res: Vec<VehicleRun> = par_map(runs, |i| {
            vehicle_run(base, Grade::Navigation, 80_000 + i as u64)
        });
        let ratios = VEHICLE_TIMES
            .iter()
            .enumerate()
            .map(|(k, &t)| {
                let (rms_err, sigma, _) = at_time(&res, k);
                (t, sigma / rms_err)
            })
            .collect();
        ratio_lines.push((name.into(), ratios));
    }
    sigma_ratios(r, &ratio_lines);
}

/// `grade` on the vehicle: its table at 300 and 600 s, its checks and its first `converged`;
/// σ / RMS at each of [`VEHICLE_TIMES`]. Navigation's at 300 and 600 s go to section (j).
fn on_the_vehicle(r: &mut Report, grade: Grade, runs: usize) -> Vec<(f64, f64)> {
    let res: Vec<VehicleRun> = par_map(runs, |i| {
        vehicle_run(Base::Vehicle, grade, 70_000 + i as u64)
    });
    let _ = writeln!(
        r.md,
        "| grade | T s | RMS ° | mean σ ° | σ / RMS | 2σ coverage |\n|---|---|---|---|---|---|"
    );
    let mut ratios = Vec::new();
    for (k, &t) in VEHICLE_TIMES.iter().enumerate() {
        let (rms_err, sigma, cover) = at_time(&res, k);
        ratios.push((t, sigma / rms_err));
        if grade == Grade::Navigation && (t == 300.0 || t == 600.0) {
            let k = usize::from(t == 600.0);
            r.model_ratios.get_or_insert([f64::NAN; 2])[k] = sigma / rms_err;
        }
        if t != 300.0 && t != 600.0 {
            continue;
        }
        let _ = writeln!(
            r.md,
            "| {} | {t} | {rms_err:.4} | {sigma:.4} | {:.2} | {:.1} % |",
            grade.as_str(),
            sigma / rms_err,
            100.0 * cover
        );
        r.check(
            format!(
                "vehicle, {}, T = {t} s: 2σ coverage 93–97 % ({runs} runs)",
                grade.as_str()
            ),
            format!("{:.1} %", 100.0 * cover),
            (0.93..=0.97).contains(&cover),
        );
        r.check(
            format!(
                "vehicle, {}, T = {t} s: mean σ / RMS 0.85–1.3",
                grade.as_str()
            ),
            format!("{:.2}", sigma / rms_err),
            (0.85..=1.3).contains(&(sigma / rms_err)),
        );
    }
    let _ = writeln!(r.md, "{}", first_converged(grade, runs, &res));
    ratios
}

/// sigma_ratio.png and its table: σ / RMS against T for each `(name, points)` line.
fn sigma_ratios(r: &mut Report, ratio_lines: &[(String, Vec<(f64, f64)>)]) {
    let one = [
        (VEHICLE_TIMES[0], 1.0),
        (VEHICLE_TIMES[VEHICLE_TIMES.len() - 1], 1.0),
    ];
    let mut lines: Vec<Line> = ratio_lines
        .iter()
        .map(|(n, p)| (n.as_str(), p.as_slice(), false))
        .collect();
    lines.push(("", &one, true));
    plot_lines(
        "sigma_ratio.png",
        "mean σ / RMS error against averaging time",
        ("averaging time, s", "mean σ / RMS error"),
        (0.0..VEHICLE_TIMES[VEHICLE_TIMES.len() - 1] * 1.02, 0.0..2.5),
        &lines,
    );
    let _ = writeln!(
        r.md,
        "σ / RMS against T (the record's IMU on a still, windy and disturbed base, and the tactical \
         IMU on the vehicle; U-turn: section (f)):\n\n| base | {} |\n|---|{}\n{}\n![σ / RMS against T](sigma_ratio.png)\n",
        VEHICLE_TIMES.map(|t| format!("{t} s")).join(" | "),
        "---|".repeat(VEHICLE_TIMES.len()),
        ratio_lines
            .iter()
            .map(|(n, p)| format!(
                "| {n} | {} |",
                p.iter()
                    .map(|x| format!("{:.2}", x.1))
                    .collect::<Vec<_>>()
                    .join(" | ")
            ))
            .collect::<Vec<_>>()
            .join("\n")
    );
}

/// Section (g)'s line on the first `converged` of a grade's runs.
fn first_converged(grade: Grade, runs: usize, res: &[VehicleRun]) -> String {
    let firsts: Vec<_> = res.iter().filter_map(|v| v.first_converged).collect();
    let f = Firsts::of(&firsts);
    format!(
        "\n{}: first `converged` in {} of {runs} runs within {} s, median {} s ({} by the floor); \
         RMS error then {:.3}°, within 2σ in {} of them.\n",
        grade.as_str(),
        f.count,
        VEHICLE_TIMES[VEHICLE_TIMES.len() - 1],
        f.median_s,
        f.by_floor,
        f.rms_deg,
        f.within_2_sigma
    )
}
