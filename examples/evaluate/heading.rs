//! Section (d): the paper's Fig. 3 experiment, simulated: still positions 30° apart about the
//! vertical, a biased IMU, and the error at each heading against the error model's.

use crate::common::{Floors, RATE_HZ, Report, config, mean, par_map, session};
use crate::plot::{COLORS, Frame, plot};
use gyrolat::estimator::{Estimate, EstimatorConfig, Status};
use gyrolat::physics::{self, EARTH_RATE_RAD_S};
use gyrolat::sim::{Grade, ImuSpec, Scenario, Simulator};
use plotters::prelude::*;
use std::fmt::Write as _;

/// (d) The paper's Fig. 3 experiment: still positions 30° apart about the vertical, a biased IMU.
pub(crate) fn heading_steps(r: &mut Report, runs: usize) {
    let (lat, dwell, turn_s) = (50.45, 300.0, 5.0);
    let grade = Grade::Navigation;
    let mut spec = ImuSpec::grade(grade);
    spec.gyro.bias = nalgebra::Vector3::new(0.03, -0.02, 0.04).map(physics::deg_h_to_rad_s);
    spec.accel.bias = nalgebra::Vector3::new(5e-4, -3e-4, 2e-4);
    let positions = 12;
    let scenario = Scenario::still(lat, 2.0, -1.0, 0.0).steps(positions, 30.0, dwell, turn_s);
    let duration = positions as f64 * dwell + (positions - 1) as f64 * turn_s;
    let results: Vec<Vec<(f64, f64, bool)>> = par_map(runs, |i| {
        let mut at_end = Vec::new();
        let mut saw_moving = 0;
        let mut last: Option<Estimate> = None;
        session(
            spec,
            scenario.clone(),
            30_000 + i as u64,
            // One position at a time, as the paper's experiment: each heading's own error.
            EstimatorConfig {
                multi_position: false,
                ..config(grade, Floors::WithBias)
            },
            duration,
            |t, e| {
                if e.status == Status::Moving && last.is_some_and(|l| l.status != Status::Moving) {
                    saw_moving += 1;
                }
                // The estimate at the end of each dwell, just before the next turn.
                let k = ((t + turn_s) / (dwell + turn_s)).round() as usize;
                let end_of_dwell = k as f64 * (dwell + turn_s) - turn_s;
                if (t - end_of_dwell).abs() < 0.5 && k >= 1 && k <= positions {
                    at_end.push((
                        e.lat_deg.unwrap_or(f64::NAN) - lat,
                        e.lat_paper_deg.unwrap_or(f64::NAN) - lat,
                        e.status == Status::Converged,
                    ));
                }
                last = Some(*e);
            },
        );
        assert_eq!(saw_moving, positions - 1, "run {i}: a turn was not seen");
        at_end
    });
    let prediction = predicted_errors(spec, &scenario, lat, positions, (dwell, turn_s));
    let _ = writeln!(
        r.md,
        "## (d) Error against heading: the paper's Fig. 3 experiment, simulated\n\nNavigation grade with constant biases \
         (gyro 0.03, −0.02, 0.04 °/h; accelerometer 0.5, −0.3, 0.2 mm/s²) and bias instability, {positions} still \
         positions 30° apart about the vertical, {dwell} s each, turned in {turn_s} s; {runs} runs. The daemon's motion \
         detection drops the window at every turn ({} of {} turns seen in every run) and averaging restarts. Errors at \
         the end of each position:\n\n| heading ° | atan2 mean error ° | ± std | predicted b⊥/Ω + b_N/g ° | paper form mean error ° | converged |\n|---|---|---|---|---|---|",
        positions - 1,
        positions - 1
    );
    let mut pts = Vec::new();
    for k in 0..positions {
        let errs: Vec<f64> = results.iter().map(|v| v[k].0).collect();
        let paper: Vec<f64> = results.iter().map(|v| v[k].1).collect();
        let conv = results.iter().filter(|v| v[k].2).count();
        let m = mean(&errs);
        let sd = (errs.iter().map(|e| (e - m).powi(2)).sum::<f64>()
            / (errs.len() - 1).max(1) as f64)
            .sqrt();
        let _ = writeln!(
            r.md,
            "| {} | {m:+.4} | {sd:.4} | {:+.4} | {:+.4} | {conv}/{runs} |",
            k * 30,
            prediction[k],
            mean(&paper)
        );
        pts.push((k as f64 * 30.0, m, sd, prediction[k], mean(&paper)));
    }
    let worst = pts
        .iter()
        .map(|p| (p.1 - p.3).abs() / (p.2 / (runs as f64).sqrt()).max(1e-9))
        .fold(0.0, f64::max);
    r.check(
        "heading steps: mean error follows the bias model (within 4 standard errors at every heading)",
        format!("worst {worst:.1} standard errors"),
        worst < 4.0,
    );
    let _ = writeln!(r.md, "\n![error against heading](heading.png)\n");
    plot_heading(&pts);
}

/// The error model's prediction for each of `positions` headings, `(dwell, turn_s)` apart,
/// degrees: b⊥/Ω + b_N/g, at the middle of each dwell.
fn predicted_errors(
    spec: ImuSpec,
    scenario: &Scenario,
    lat: f64,
    positions: usize,
    (dwell, turn_s): (f64, f64),
) -> Vec<f64> {
    let sim = Simulator::new(spec, scenario.clone(), RATE_HZ, 0);
    (0..positions)
        .map(|k| {
            let t = k as f64 * (dwell + turn_s) + dwell / 2.0;
            let c = sim.attitude(t);
            let w = c.inverse()
                * (EARTH_RATE_RAD_S
                    * nalgebra::Vector3::new(lat.to_radians().cos(), 0.0, -lat.to_radians().sin()));
            let f = c.inverse()
                * nalgebra::Vector3::new(0.0, 0.0, -physics::normal_gravity(lat.to_radians(), 0.0));
            let sol = physics::solve(&w, &f).unwrap();
            sol.error(&spec.gyro.bias, &spec.accel.bias).to_degrees()
        })
        .collect()
}

/// heading.png: per heading (°), the atan2 form's mean error and std, the error model's
/// prediction and the paper form's mean error, degrees.
fn plot_heading(pts: &[(f64, f64, f64, f64, f64)]) {
    let span = pts
        .iter()
        .flat_map(|p| [p.1.abs() + p.2, p.3.abs(), p.4.abs()])
        .fold(0.0, f64::max)
        * 1.3;
    let mut frame = Frame::new(
        "heading.png",
        "Latitude error against heading, biased navigation IMU (Fig. 3 of the paper, simulated)",
        ("heading, °", "latitude error, °"),
    );
    // A long caption: a smaller font than the other plots'.
    frame.caption.1 = 18;
    plot(frame, -10f64..340f64, -span..span, |chart| {
        chart
            .draw_series(LineSeries::new(
                pts.iter().map(|p| (p.0, p.3)),
                COLORS[2].stroke_width(2),
            ))
            .unwrap()
            .label("error model: b⊥/Ω + b_N/g")
            .legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], COLORS[2].stroke_width(2))
            });
        chart
            .draw_series(
                pts.iter().map(|p| {
                    EmptyElement::at((p.0, p.1)) + Circle::new((0, 0), 4, COLORS[0].filled())
                }),
            )
            .unwrap()
            .label("atan2 form: mean ± std")
            .legend(|(x, y)| Circle::new((x + 10, y), 4, COLORS[0].filled()));
        chart
            .draw_series(
                pts.iter()
                    .map(|p| Cross::new((p.0, p.4), 5, COLORS[1].stroke_width(2))),
            )
            .unwrap()
            .label("paper's form: mean")
            .legend(|(x, y)| Cross::new((x + 10, y), 5, COLORS[1].stroke_width(2)));
    });
}
