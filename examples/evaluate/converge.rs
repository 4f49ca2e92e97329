//! Section (e): the time to converge per grade, against theory: to 0.1°, and to a target each
//! grade can reach.

use crate::common::{Floors, Report, attitude, config, par_map, rms, session};
use crate::plot::{Line, Points, plot_lines};
use gyrolat::estimator::{EstimatorConfig, Status};
use gyrolat::physics::{self, EARTH_RATE_RAD_S};
use gyrolat::sim::{Grade, ImuSpec, Scenario};
use std::fmt::Write as _;

/// A reachable line of section (e): its name, the fraction of runs converged by each time, and
/// theory's time.
type Cdf = (String, Points, f64);

/// (e) Time to converge per grade, against theory: to 0.1°, and to a target each grade can reach.
pub(crate) fn time_to_converge(r: &mut Report, runs: usize) {
    let lat = 50.45f64;
    let _ = writeln!(
        r.md,
        "## (e) Time to converge\n\nDatasheet floors configured (white noise and bias instability), \
         `min_duration_s` 30, window since reset, up to 1800 s; {runs} runs per line. Theory: `T* = N_g² / (Ω² (σ*² − floor²))` \
         with the floor `(B_g/Ω)² + (B_a/g)²`, at least `min_duration_s`; unreachable when the floor is at or above the target.\n\n\
         | grade | target ° | theory s | median s | 10–90 % s | converged runs | latitude RMS at convergence ° |\n|---|---|---|---|---|---|---|"
    );
    let mut cdfs: Vec<Cdf> = Vec::new();
    for (grade, target) in [
        (Grade::Navigation, 0.1f64),
        (Grade::Tactical, 0.1),
        (Grade::Tactical, 0.3),
        (Grade::Mems, 0.1),
        (Grade::Mems, 3.0),
    ] {
        let (theory, res) = converge_runs(grade, target, lat, runs);
        let mut times: Vec<f64> = res.iter().flatten().map(|x| x.0).collect();
        times.sort_by(f64::total_cmp);
        let q = |p: f64| {
            times
                .get(((times.len() as f64 - 1.0) * p).round() as usize)
                .copied()
        };
        let fmt = |x: Option<f64>| x.map_or("—".to_string(), |v| format!("{v:.0}"));
        let errs: Vec<f64> = res.iter().flatten().map(|x| x.1).collect();
        let _ = writeln!(
            r.md,
            "| {} | {target} | {} | {} | {}–{} | {}/{runs} | {} |",
            grade.as_str(),
            theory.map_or("unreachable".to_string(), |t| format!("{t:.0}")),
            fmt(q(0.5)),
            fmt(q(0.1)),
            fmt(q(0.9)),
            times.len(),
            if errs.is_empty() {
                "—".into()
            } else {
                format!("{:.4}", rms(&errs))
            }
        );
        if let Some(t) = theory {
            let cdf = times
                .iter()
                .enumerate()
                .map(|(i, &x)| (x, (i + 1) as f64 / runs as f64))
                .collect();
            cdfs.push((format!("{} to {target}°", grade.as_str()), cdf, t));
        }
        match theory {
            Some(t) => {
                let median = q(0.5).unwrap_or(f64::INFINITY);
                r.check(
                    format!(
                        "{} to {target}°: median time within 25 % of theory, every run converged",
                        grade.as_str()
                    ),
                    format!("{median:.0} s vs {t:.0} s, {}/{runs}", times.len()),
                    (median / t - 1.0).abs() <= 0.25 && times.len() == runs,
                );
            }
            None => r.check(
                format!(
                    "{} to {target}°: never converged (the floor is above the target)",
                    grade.as_str()
                ),
                format!("{} of {runs} converged", times.len()),
                times.is_empty(),
            ),
        }
    }
    let _ = writeln!(
        r.md,
        "\nThe tactical and MEMS lines at 0.1° never converge (their floors are above the target) and have no curve.\n\n\
         ![time to converge](converge.png)\n"
    );
    plot_converge(&cdfs);
}

/// Section (e)'s runs of one line: theory's time to `target` (None: unreachable) and each run's
/// first `converged` (time, latitude error), if any.
fn converge_runs(
    grade: Grade,
    target: f64,
    lat: f64,
    runs: usize,
) -> (Option<f64>, Vec<Option<(f64, f64)>>) {
    let ImuSpec { gyro, accel } = ImuSpec::grade(grade);
    let g = physics::normal_gravity(lat.to_radians(), 0.0);
    let floor =
        (gyro.bias_instability / EARTH_RATE_RAD_S).powi(2) + (accel.bias_instability / g).powi(2);
    let white = (gyro.white / EARTH_RATE_RAD_S).powi(2) + (accel.white / g).powi(2);
    let t2 = target.to_radians().powi(2);
    let theory = (floor < t2).then(|| (white / (t2 - floor)).max(30.0));
    let res = par_map(runs, |i| {
        let seed = 40_000 + i as u64;
        let (ro, pi, he) = attitude(seed);
        let mut hit = None;
        let cfg = EstimatorConfig {
            target_sigma: target.to_radians(),
            ..config(grade, Floors::WithBias)
        };
        let duration = theory.map_or(1800.0, |t| (3.0 * t).max(120.0));
        session(
            ImuSpec::grade(grade),
            Scenario::still(lat, ro, pi, he),
            seed,
            cfg,
            duration,
            |t, e| {
                if hit.is_none() && e.status == Status::Converged {
                    hit = Some((t, e.lat_deg.unwrap() - lat));
                }
            },
        );
        hit
    });
    (theory, res)
}

/// converge.png: the fraction of runs converged against time, per reachable line, with
/// theory's time dashed.
fn plot_converge(cdfs: &[Cdf]) {
    let tmax = cdfs
        .iter()
        .flat_map(|c| c.1.iter().map(|p| p.0).chain([c.2]))
        .fold(0.0, f64::max)
        * 1.2;
    let theory: Vec<Vec<(f64, f64)>> = cdfs.iter().map(|c| vec![(c.2, 0.0), (c.2, 1.0)]).collect();
    let mut series: Vec<Line> = Vec::new();
    for (c, t) in cdfs.iter().zip(&theory) {
        series.push((&c.0, &c.1, false));
        series.push(("", t, true));
    }
    plot_lines(
        "converge.png",
        "Runs converged by time t (the dashed line: theory's T*)",
        (
            "time since the first sample, s",
            "fraction of runs converged",
        ),
        (0.0..tmax, 0.0..1.02),
        &series,
    );
}
