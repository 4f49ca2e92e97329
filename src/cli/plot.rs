//! PNG plots: `gyrolat allan --plot`, and the font the evaluation's plots use too.

use super::allan::AllanReport;
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

/// Where Debian (`fonts-dejavu-core`), Arch and Fedora put DejaVu Sans.
const FONTS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];

/// Makes DejaVu Sans plotters' `sans-serif`, once per process. `Err` says which package has it.
pub fn register_font() -> Result<(), String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            for path in FONTS {
                if let Ok(bytes) = std::fs::read(path) {
                    // plotters keeps the font for the process: leaked once, here.
                    let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                    if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
                        .is_ok()
                    {
                        return Ok(());
                    }
                }
            }
            Err(format!(
                "no DejaVu Sans for the plot's text (looked in {}): apt-get install fonts-dejavu-core",
                FONTS.join(", ")
            ))
        })
        .clone()
}

/// One axis's colour, x red, y green, z blue.
const AXES: [(&str, RGBColor); 3] = [
    ("x", RGBColor(214, 39, 40)),
    ("y", RGBColor(44, 160, 44)),
    ("z", RGBColor(31, 119, 180)),
];

/// The Allan deviation of the gyros (°/h) and the accelerometers (m/s²), log–log side by side:
/// each τ with its 1σ bar (from the clusters there), and each axis's fitted curve (the sum of
/// its IEEE 952 terms).
pub fn allan(report: &AllanReport, path: &Path) -> Result<(), String> {
    register_font()?;
    let root = BitMapBackend::new(path, (1400, 560)).into_drawing_area();
    let fail = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    root.fill(&WHITE).map_err(|e| fail(&e))?;
    let halves = root.split_evenly((1, 2));
    let panels: [(&str, &[[f64; 3]], usize); 2] = [
        ("gyro, °/h", &report.gyro_adev_deg_h, 0),
        ("accelerometer, m/s²", &report.accel_adev_m_s2, 3),
    ];
    for (area, (unit, adev, first)) in halves.iter().zip(panels) {
        panel(area, report, unit, adev, first).map_err(|e| fail(&e))?;
    }
    root.present().map_err(|e| fail(&e))
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

fn panel(
    area: &Area,
    r: &AllanReport,
    unit: &str,
    adev: &[[f64; 3]],
    first: usize,
) -> Result<(), Box<dyn std::error::Error>> {
    let taus = &r.tau_s;
    let (Some(&t0), Some(&t1)) = (taus.first(), taus.last()) else {
        return Ok(());
    };
    let bars = |k: usize, axis: usize| {
        let (v, e) = (adev[k][axis], r.relative_error[k]);
        (v * (1.0 - e).max(0.05), v * (1.0 + e))
    };
    let (lo, hi) = (0..taus.len())
        .flat_map(|k| (0..3).map(move |a| (k, a)))
        .map(|(k, a)| bars(k, a))
        .filter(|(l, h)| *l > 0.0 && h.is_finite())
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), (l, h)| {
            (lo.min(l), hi.max(h))
        });
    if lo.is_infinite() || hi <= 0.0 {
        return Ok(());
    }
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("Overlapping Allan deviation, {unit}"),
            ("sans-serif", 20),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(80)
        .build_cartesian_2d(
            (t0 / 1.5..t1 * 1.5).log_scale(),
            (lo / 1.5..hi * 1.5).log_scale(),
        )?;
    chart
        .configure_mesh()
        .x_desc("τ, s")
        .y_desc(unit)
        .label_style(("sans-serif", 14))
        .draw()?;
    for (axis, (name, colour)) in AXES.iter().enumerate() {
        let c = *colour;
        let terms = &r.terms[first + axis];
        // The fitted curve, 20 points an octave.
        let octaves = (t1 / t0).log2().max(0.0);
        let curve = (0..=(20.0 * octaves) as usize)
            .map(|i| t0 * 2f64.powf(i as f64 / 20.0))
            .map(|t| (t, terms.adev(t)))
            .filter(|(_, v)| *v > 0.0);
        chart
            .draw_series(LineSeries::new(curve, c.stroke_width(2)))?
            .label(format!("{name}: fit"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        let points: Vec<(f64, f64, f64, f64)> = (0..taus.len())
            .map(|k| {
                let (l, h) = bars(k, axis);
                (taus[k], adev[k][axis], l, h)
            })
            .filter(|p| p.1 > 0.0)
            .collect();
        chart.draw_series(
            points
                .iter()
                .map(|p| PathElement::new(vec![(p.0, p.2), (p.0, p.3)], c.stroke_width(1))),
        )?;
        chart
            .draw_series(
                points
                    .iter()
                    .map(|p| Circle::new((p.0, p.1), 3, c.filled())),
            )?
            .label(format!("{name}: data, 1σ bars"))
            .legend(move |(x, y)| Circle::new((x + 10, y), 3, c.filled()));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE)
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()?;
    Ok(())
}
