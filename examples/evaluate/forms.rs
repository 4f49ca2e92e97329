//! Section (b): the atan2 form against the paper's form, 0–85°, on the same data.

use crate::common::{Floors, Report, attitude, config, mean, par_map, rms, session};
use crate::plot::{COLORS, Frame, plot};
use gyrolat::sim::{Grade, ImuSpec, Scenario};
use plotters::prelude::*;
use std::fmt::Write as _;

/// (b) The atan2 form against the paper's form, 0–85°, on the same data.
pub(crate) fn forms_vs_latitude(r: &mut Report, runs: usize) {
    let t = 300.0;
    let grade = Grade::Navigation;
    let lats: Vec<f64> = (0..=17).map(|k| k as f64 * 5.0).collect();
    let _ = writeln!(
        r.md,
        "## (b) The atan2 form against the paper's form\n\nNavigation grade, white noise, T = {t} s, the same runs for both \
         forms; {runs} runs at 60°, a fifth of that elsewhere. The paper's form divides by nominal 9.81 m/s² and 15.04 °/h \
         and by cos φ. Its error has two parts, shown apart: a bias from the nominal constants (the mean) and \
         noise amplified by 1/cos φ (the std, against the atan2 form's).\n\n\
         | latitude ° | atan2 RMS ° | paper RMS ° | ratio | paper mean ° | paper std ° | std ratio |\n|---|---|---|---|---|---|---|"
    );
    let mut a_pts = Vec::new();
    let mut p_pts = Vec::new();
    for &lat in &lats {
        let n = if lat == 60.0 { runs } else { runs / 5 };
        let res: Vec<(f64, Option<f64>)> = par_map(n, |i| {
            let seed = 20_000 + i as u64 + (lat as u64) * 100_000;
            let (ro, pi, he) = attitude(seed);
            let mut last = (0.0, None);
            session(
                ImuSpec::white_only(grade),
                Scenario::still(lat, ro, pi, he),
                seed,
                config(grade, Floors::White),
                t,
                |_, e| {
                    if let Some(l) = e.lat_deg {
                        last = (l - lat, e.lat_paper_deg.map(|p| p - lat));
                    }
                },
            );
            last
        });
        let a = rms(&res.iter().map(|x| x.0).collect::<Vec<_>>());
        let defined: Vec<f64> = res.iter().filter_map(|x| x.1).collect();
        let undefined = n - defined.len();
        let p = rms(&defined);
        let pm = mean(&defined);
        let psd = (defined.iter().map(|x| (x - pm).powi(2)).sum::<f64>()
            / (defined.len() - 1) as f64)
            .sqrt();
        let undefined = if undefined > 0 {
            format!(" ({undefined} undefined)")
        } else {
            String::new()
        };
        let _ = writeln!(
            r.md,
            "| {lat} | {a:.4} | {p:.4}{undefined} | {:.3} | {pm:+.4} | {psd:.4} | {:.2} |",
            a / p,
            psd / a
        );
        a_pts.push((lat, a));
        p_pts.push((lat, p));
        if lat == 60.0 {
            r.check(
                format!("at 60°, atan2 RMS ≤ 0.55 × the paper form's ({n} runs)"),
                format!("{:.3}", a / p),
                a / p <= 0.55,
            );
        }
    }
    let _ = writeln!(r.md, "\n![forms against latitude](forms.png)\n");
    plot_forms(&a_pts, &p_pts);
}

/// forms.png: the RMS error against latitude of the atan2 form (`a_pts`) and the paper's
/// (`p_pts`), degrees.
fn plot_forms(a_pts: &[(f64, f64)], p_pts: &[(f64, f64)]) {
    let ymax = p_pts.iter().chain(a_pts).map(|p| p.1).fold(0.0, f64::max) * 1.5;
    let ymin = a_pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min) / 1.5;
    let frame = Frame::new(
        "forms.png",
        "RMS latitude error: atan2 form and the paper's form (navigation, 300 s)",
        ("latitude, °", "RMS error, °"),
    );
    plot(frame, 0f64..85f64, (ymin..ymax).log_scale(), |chart| {
        for (pts, name, c) in [
            (a_pts, "atan2 (ours)", COLORS[0]),
            (p_pts, "paper's form", COLORS[1]),
        ] {
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
                .unwrap()
                .label(name)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 3, c.filled())))
                .unwrap();
        }
    });
}
