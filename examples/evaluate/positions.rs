//! Section (f): turn-on biases, and what turning buys: one, two and four still positions of a
//! KVH-class FOG, at one site and against latitude.

use crate::common::{Floors, Report, attitude, config, mean, par_map, rms, session};
use crate::plot::{COLORS, Frame, plot};
use gyrolat::estimator::EstimatorConfig;
use gyrolat::physics::{self, EARTH_RATE_RAD_S};
use gyrolat::sim::{Grade, ImuSpec, Scenario, Vehicle};
use plotters::prelude::*;
use std::fmt::Write as _;

/// One layout of still positions for [`positions`]: a name, the headings, and the peak
/// tangential acceleration of the turns between them (0: turned in place).
struct Layout {
    name: &'static str,
    headings: &'static [f64],
    drive_m_s2: f64,
}

const LAYOUTS: [Layout; 4] = [
    Layout {
        name: "one position",
        headings: &[0.0],
        drive_m_s2: 0.0,
    },
    Layout {
        name: "two, 180° apart, turned in place",
        headings: &[0.0, 180.0],
        drive_m_s2: 0.0,
    },
    Layout {
        name: "four, 90° apart, turned in place",
        headings: &[0.0, 90.0, 180.0, 270.0],
        drive_m_s2: 0.0,
    },
    Layout {
        name: "two, a U-turn driven at ≤ 2 m/s², engine running",
        headings: &[0.0, 180.0],
        drive_m_s2: 1.2,
    },
];

/// One multi-position run's end: latitude error and σ, heading error, and the observed gyro
/// bias components as (estimate − truth) / σ.
struct PositionsRun {
    err: f64,
    sigma: f64,
    heading_err: f64,
    bias_z: Vec<f64>,
}

/// A KVH-class FOG with a power-up's turn-on biases (N(0, 1 °/h) per gyro, N(0, 1 mg) per
/// accelerometer), 300 s at each position of `layout` at `lat`, the daemon's default
/// `[sensor]` turn-on figures.
fn positions_run(layout: &Layout, lat: f64, seed: u64) -> Option<PositionsRun> {
    let grade = Grade::Tactical;
    let dwell = 300.0;
    let (ro, pi, he) = attitude(seed);
    let (ro, pi) = (ro / 3.0, pi / 3.0);
    let driven = layout.drive_m_s2 > 0.0;
    let turn_s = if driven { 20.0 } else { 10.0 };
    let mut sc = Scenario::still(lat, ro, pi, he).positions(
        layout.headings,
        dwell,
        turn_s,
        layout.drive_m_s2,
    );
    if driven {
        sc.vehicle = Some(Vehicle::VIBRATION);
    }
    let spec = ImuSpec::grade(grade).with_turn_on(
        physics::deg_h_to_rad_s(1.0),
        1e-3 * physics::STANDARD_GRAVITY,
        seed,
    );
    let defaults = EstimatorConfig::default();
    let cfg = EstimatorConfig {
        gyro_turn_on_bias: defaults.gyro_turn_on_bias,
        accel_turn_on_bias: defaults.accel_turn_on_bias,
        ..config(grade, Floors::WithBias)
    };
    let n = layout.headings.len() as f64;
    let duration = n * dwell + (n - 1.0) * turn_s;
    let mut last = None;
    session(spec, sc, seed, cfg, duration, |_, e| last = Some(*e));
    let e = last?;
    let truth = (he + layout.headings[layout.headings.len() - 1]).rem_euclid(360.0);
    let bias_z = (0..3)
        .filter_map(|i| {
            let b = e.gyro_bias_deg_h[i]?;
            Some((b - physics::rad_s_to_deg_h(spec.gyro.bias[i])) / e.gyro_bias_sigma_deg_h[i]?)
        })
        .collect();
    Some(PositionsRun {
        err: e.lat_deg? - lat,
        sigma: e.sigma_deg?,
        heading_err: (e.heading_deg? - truth + 180.0).rem_euclid(360.0) - 180.0,
        bias_z,
    })
}

/// The bounds of `count` positions equally spaced in heading, radians: latitude and heading.
/// Each horizontal component of the bias-free Earth rate is the mean of the positions' rates
/// turned back, of variance `(N²/T + q) / count` (white noise of a 300 s mean, and the flicker
/// change between windows, `q = (0.664 B)²`); the latitude leans on `h = Ω cos φ` where the
/// vertical holds the unobserved turn-on bias, and weighs in the vertical where that is better
/// (near the equator): `1/σ² = Ω² (sin²φ / var_h + cos²φ / var_v)`.
fn positions_bound(count: usize, lat: f64) -> (f64, f64) {
    let gyro = ImuSpec::grade(Grade::Tactical).gyro;
    let white = gyro.white.powi(2) / 300.0;
    let b = gyro.bias_instability;
    let q = (0.664 * b).powi(2);
    let var_h = (white + q) / count as f64;
    let var_v = physics::deg_h_to_rad_s(1.0).powi(2) + (1.0 - 0.664f64.powi(2)) * b * b + var_h;
    let (sin, cos) = lat.to_radians().sin_cos();
    let (var_h, var_v) = if count == 1 {
        (var_h + var_v, var_h + var_v)
    } else {
        (var_h, var_v)
    };
    let info = EARTH_RATE_RAD_S.powi(2) * (sin * sin / var_h + cos * cos / var_v);
    (1.0 / info.sqrt(), var_h.sqrt() / (EARTH_RATE_RAD_S * cos))
}

/// (f) Turn-on biases, and what turning buys.
pub(crate) fn positions(r: &mut Report, runs: usize) {
    let lat = 50.0;
    let _ = writeln!(
        r.md,
        "## (f) Turn-on biases and multi-position estimation\n\nA KVH-class FOG (tactical: 0.012 °/√h, \
         0.05 °/h) with a power-up's turn-on biases, N(0, 1 °/h) per gyro and N(0, 1 mg) per \
         accelerometer, the daemon's default `[sensor]` (which says so), 300 s at each position, \
         roll and pitch within ±10°, any heading; {runs} runs at {lat}°. The bound is the error \
         model's for the bias-free path (see `positions_bound`).\n\n\
         | layout | latitude RMS ° | mean σ ° | 2σ coverage | bound ° | RMS / bound | heading RMS ° | heading bound ° | bias within 3σ |\n\
         |---|---|---|---|---|---|---|---|---|"
    );
    let mut rms_of = Vec::new();
    for (k, layout) in LAYOUTS.iter().enumerate() {
        let res: Vec<PositionsRun> =
            par_map(runs, |i| positions_run(layout, lat, 60_000 + i as u64))
                .into_iter()
                .flatten()
                .collect();
        let errs: Vec<f64> = res.iter().map(|x| x.err).collect();
        let rms_lat = rms(&errs);
        let sigma = mean(&res.iter().map(|x| x.sigma).collect::<Vec<_>>());
        let coverage =
            res.iter().filter(|x| x.err.abs() <= 2.0 * x.sigma).count() as f64 / res.len() as f64;
        let heading = rms(&res.iter().map(|x| x.heading_err).collect::<Vec<_>>());
        let z: Vec<f64> = res.iter().flat_map(|x| x.bias_z.iter().copied()).collect();
        let within = z.iter().filter(|z| z.abs() <= 3.0).count() as f64 / z.len().max(1) as f64;
        let (bound, heading_bound) = positions_bound(layout.headings.len(), lat);
        let (bound, heading_bound) = (bound.to_degrees(), heading_bound.to_degrees());
        let bias = if z.is_empty() {
            "none observed".to_string()
        } else {
            format!("{within:.3} ({:.1}/run)", z.len() as f64 / res.len() as f64)
        };
        let _ = writeln!(
            r.md,
            "| {} | {rms_lat:.3} | {sigma:.3} | {coverage:.3} | {bound:.3} | {:.2} | {heading:.3} | {heading_bound:.3} | {bias} |",
            layout.name,
            rms_lat / bound
        );
        rms_of.push(rms_lat);
        match k {
            0 => r.check(
                format!(
                    "one position with 1 °/h turn-on bias: 2σ coverage 93–97 % ({} runs)",
                    res.len()
                ),
                format!("{:.1} %", coverage * 100.0),
                (0.93..=0.97).contains(&coverage),
            ),
            1 => {
                r.check(
                    "two positions 180° apart: latitude RMS ≤ 0.3° and ≤ 1.2 × the bound",
                    format!("{rms_lat:.3}° ({:.2} × {bound:.3}°)", rms_lat / bound),
                    rms_lat <= 0.3 && rms_lat <= 1.2 * bound,
                );
                r.check(
                    "two positions: heading RMS ≤ 1.2 × its bound",
                    format!(
                        "{heading:.3}° ({:.2} × {heading_bound:.3}°)",
                        heading / heading_bound
                    ),
                    heading <= 1.2 * heading_bound,
                );
                r.check(
                    "two positions: 2σ coverage 93–97 %",
                    format!("{:.1} %", coverage * 100.0),
                    (0.93..=0.97).contains(&coverage),
                );
                r.check(
                    "two positions: horizontal bias within 3σ in ≥ 99 % of components",
                    format!("{:.1} %", within * 100.0),
                    within >= 0.99 && !z.is_empty(),
                );
            }
            2 => r.check(
                "four positions 90° apart: latitude RMS ≤ 1.2 × the bound",
                format!("{rms_lat:.3}° ({:.2} × {bound:.3}°)", rms_lat / bound),
                rms_lat <= 1.2 * bound,
            ),
            _ => r.check(
                "a driven U-turn: latitude RMS ≤ 1.3 × turned in place",
                format!("{rms_lat:.3}° ({:.2} ×)", rms_lat / rms_of[1]),
                rms_lat <= 1.3 * rms_of[1],
            ),
        }
    }

    positions_against_latitude(r, runs);
}

/// Section (f) against latitude: one, two and four positions, and positions.png.
fn positions_against_latitude(r: &mut Report, runs: usize) {
    let lats: Vec<f64> = (0..=8).map(|k| k as f64 * 10.0).chain([85.0]).collect();
    let n = (runs / 4).max(10);
    let _ = writeln!(
        r.md,
        "\nAgainst latitude ({n} runs each): RMS error (mean σ)\n\n| latitude ° | one | two | four |\n|---|---|---|---|"
    );
    let mut curves: Vec<Vec<(f64, f64, f64)>> = vec![Vec::new(); 3];
    for &la in &lats {
        let mut row = format!("| {la} |");
        for (k, layout) in LAYOUTS[..3].iter().enumerate() {
            let res: Vec<PositionsRun> = par_map(n, |i| {
                positions_run(layout, la, 70_000 + i as u64 + la as u64 * 1000)
            })
            .into_iter()
            .flatten()
            .collect();
            let e = rms(&res.iter().map(|x| x.err).collect::<Vec<_>>());
            let sg = mean(&res.iter().map(|x| x.sigma).collect::<Vec<_>>());
            row += &format!(" {e:.3} ({sg:.3}) |");
            curves[k].push((la, e, sg));
        }
        let _ = writeln!(r.md, "{row}");
    }
    let _ = writeln!(
        r.md,
        "\n![error against latitude by positions](positions.png)\n"
    );
    plot_positions(&curves);
}

/// positions.png: per layout of one, two and four positions, (latitude, RMS error, mean σ),
/// degrees.
fn plot_positions(curves: &[Vec<(f64, f64, f64)>]) {
    let all = curves.iter().flatten();
    let ymax = all.clone().map(|p| p.1.max(p.2)).fold(0.0, f64::max) * 1.5;
    let ymin = all.map(|p| p.1.min(p.2)).fold(f64::INFINITY, f64::min) / 1.5;
    let two_places = |y: &f64| format!("{y:.2}");
    let frame = Frame {
        y_labels: Some(&two_places),
        ..Frame::new(
            "positions.png",
            "KVH-class FOG, 1 °/h turn-on bias: RMS error (—) and mean σ (- -)",
            ("latitude, °", "latitude error, °"),
        )
    };
    plot(frame, 0f64..85f64, (ymin..ymax).log_scale(), |chart| {
        for (k, name) in ["one position", "two, 180° apart", "four, 90° apart"]
            .into_iter()
            .enumerate()
        {
            let c = COLORS[k];
            chart
                .draw_series(LineSeries::new(
                    curves[k].iter().map(|p| (p.0, p.1)),
                    c.stroke_width(2),
                ))
                .unwrap()
                .label(name)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            chart
                .draw_series(DashedLineSeries::new(
                    curves[k].iter().map(|p| (p.0, p.2)),
                    6,
                    4,
                    c.stroke_width(1),
                ))
                .unwrap();
        }
    });
}
