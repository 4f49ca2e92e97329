//! Sections (a) and (c): the error against averaging time on white noise, per grade, with the
//! bound, and the coverage of the reported σ, on white noise and with bias instability as the
//! floor.

use crate::common::{
    Floors, Report, attitude, bound_deg, config, erf, mean, par_map, rms, session,
};
use crate::plot::{plot_lines, plot_loglog};
use gyrolat::sim::{Grade, ImuSpec, Scenario};
use std::fmt::Write as _;

/// (a) RMS error and mean σ against averaging time, per grade, with the bound; (c) coverage.
pub(crate) fn convergence_vs_time(r: &mut Report, runs: usize) {
    let times = [30.0, 60.0, 120.0, 300.0, 600.0];
    let lat = 50.45;
    let _ = writeln!(
        r.md,
        "## (a) Error against averaging time, white noise\n\n{runs} runs per grade (navigation; a quarter of that for \
         the others), latitude {lat}°, random attitude. Bound: `N_g / (Ω √T)` with the accelerometer term.\n\n\
         | grade | T s | RMS error ° | mean σ ° | bound ° | RMS / bound | 1σ | 2σ | 3σ |\n|---|---|---|---|---|---|---|---|---|"
    );
    let mut series = Vec::new();
    for (gi, grade) in [Grade::Navigation, Grade::Tactical, Grade::Mems]
        .into_iter()
        .enumerate()
    {
        let n = if grade == Grade::Navigation {
            runs
        } else {
            runs / 4
        };
        let per_run: Vec<Vec<(f64, f64)>> = par_map(n, |i| {
            let (ro, pi, he) = attitude(i as u64);
            let mut out = Vec::new();
            session(
                ImuSpec::white_only(grade),
                Scenario::still(lat, ro, pi, he),
                i as u64,
                config(grade, Floors::White),
                600.0,
                |t, e| {
                    if times.contains(&t) {
                        out.push((e.lat_deg.unwrap() - lat, e.sigma_deg.unwrap()));
                    }
                },
            );
            out
        });
        let mut pts = Vec::new();
        for (ti, &t) in times.iter().enumerate() {
            let errs: Vec<f64> = per_run.iter().map(|v| v[ti].0).collect();
            let sig: Vec<f64> = per_run.iter().map(|v| v[ti].1).collect();
            let cover = |k: f64| {
                errs.iter()
                    .zip(&sig)
                    .filter(|(e, s)| e.abs() <= k * **s)
                    .count() as f64
                    / n as f64
            };
            let (rm, b) = (rms(&errs), bound_deg(grade, t, lat));
            let _ = writeln!(
                r.md,
                "| {} | {t} | {rm:.4} | {:.4} | {b:.4} | {:.3} | {:.1} % | {:.1} % | {:.1} % |",
                grade.as_str(),
                mean(&sig),
                rm / b,
                100.0 * cover(1.0),
                100.0 * cover(2.0),
                100.0 * cover(3.0)
            );
            pts.push((t, rm, mean(&sig), b));
            if grade == Grade::Navigation && [60.0, 300.0, 600.0].contains(&t) {
                r.check(
                    format!("navigation, white noise, T = {t} s: RMS / bound ≤ 1.05 ({n} runs)"),
                    format!("{:.3}", rm / b),
                    rm / b <= 1.05,
                );
                r.check(
                    format!("navigation, white noise, T = {t} s: 2σ coverage 93–97 %"),
                    format!("{:.1} %", 100.0 * cover(2.0)),
                    (0.93..=0.97).contains(&cover(2.0)),
                );
            }
        }
        series.push((grade, gi, pts));
    }
    let _ = writeln!(r.md, "\n![error against time](convergence.png)\n");
    plot_loglog(
        "convergence.png",
        "RMS error (points), mean σ (dashed) and the bound (line)",
        ("averaging time, s", "latitude error, °"),
        &series,
    );

    coverage_with_the_bias_floor(r, runs, lat);
}

/// (c) Coverage of σ with bias instability present and configured as the floor.
fn coverage_with_the_bias_floor(r: &mut Report, runs: usize, lat: f64) {
    let n = runs;
    let grade = Grade::Navigation;
    let per_run: Vec<(f64, f64)> = par_map(n, |i| {
        let (ro, pi, he) = attitude(i as u64 + 10_000);
        let mut last = (0.0, 0.0);
        session(
            ImuSpec::grade(grade),
            Scenario::still(lat, ro, pi, he),
            i as u64 + 10_000,
            config(grade, Floors::WithBias),
            300.0,
            |_, e| {
                if let (Some(l), Some(s)) = (e.lat_deg, e.sigma_deg) {
                    last = (l - lat, s);
                }
            },
        );
        last
    });
    let cover = |k: f64| per_run.iter().filter(|(e, s)| e.abs() <= k * s).count() as f64 / n as f64;
    let _ = writeln!(
        r.md,
        "## (c) Coverage of the reported σ\n\nThe 1σ/2σ/3σ columns above are for white noise (Gaussian: 68.3 / 95.4 / 99.7 %). \
         With bias instability present (Gauss–Markov, 300 s) and configured as the floor, navigation grade, T = 300 s, \
         {n} runs: 1σ {:.1} %, 2σ {:.1} %, 3σ {:.1} %, RMS {:.4}°, mean σ {:.4}°.\n",
        100.0 * cover(1.0),
        100.0 * cover(2.0),
        100.0 * cover(3.0),
        rms(&per_run.iter().map(|x| x.0).collect::<Vec<_>>()),
        mean(&per_run.iter().map(|x| x.1).collect::<Vec<_>>())
    );
    let ks: Vec<f64> = (0..=70).map(|i| i as f64 * 0.05).collect();
    let measured: Vec<(f64, f64)> = ks.iter().map(|&k| (k, cover(k))).collect();
    let gauss: Vec<(f64, f64)> = ks.iter().map(|&k| (k, erf(k / 2f64.sqrt()))).collect();
    let _ = writeln!(r.md, "![coverage against k](coverage.png)\n");
    plot_lines(
        "coverage.png",
        "Runs within k σ: measured (bias instability as the floor) and Gaussian",
        ("k", "fraction of runs with |error| ≤ k σ"),
        (0.0..3.5, 0.0..1.02),
        &[("measured", &measured, false), ("Gaussian", &gauss, true)],
    );
    r.check(
        format!("navigation with bias instability as the floor: 2σ coverage 90–99 % ({n} runs)"),
        format!("{:.1} %", 100.0 * cover(2.0)),
        (0.90..=0.99).contains(&cover(2.0)),
    );
}
