//! PNG plots: log–log panels of measured points and fitted curves (`gyrolat allan --plot`), and
//! the font the evaluation's plots use too. It knows nothing of what is plotted: the caller
//! hands it plain series.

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

/// A curve's colour by its place in its panel: the first red, the second green, the third
/// blue (an IMU's x, y, z), then again.
const COLOURS: [RGBColor; 3] = [
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(31, 119, 180),
];

/// One curve of a log–log panel: measured points with 1σ bars, and the line fitted to them.
#[derive(Clone, Debug)]
pub(crate) struct Curve {
    /// Its name in the legend (`x`: `x: fit`, `x: data, 1σ bars`).
    pub name: String,
    /// Each measured point: (τ, σ, the 1σ relative uncertainty of σ). A point whose σ is not
    /// positive is not drawn (a log scale has no place for it), but its τ still spans the axis.
    pub points: Vec<(f64, f64, f64)>,
    /// The fitted line, (τ, σ); the points whose σ is not positive are left out.
    pub fit: Vec<(f64, f64)>,
}

/// One panel: a caption, the axes' descriptions, and its curves.
#[derive(Clone, Debug)]
pub(crate) struct Panel {
    /// Above the chart.
    pub caption: String,
    /// Under the x axis.
    pub x_desc: String,
    /// Beside the y axis.
    pub y_desc: String,
    /// The curves, coloured by their place ([`COLOURS`]).
    pub curves: Vec<Curve>,
}

/// Writes `panels` side by side, log–log, as a PNG of `size` pixels at `path`. The x axis spans
/// the points' τ, the y axis their bars (half an octave more each way); a panel with nothing
/// to show is left blank. `Err` names the path, or the font package.
pub(crate) fn log_log(path: &Path, size: (u32, u32), panels: &[Panel]) -> Result<(), String> {
    register_font()?;
    let root = BitMapBackend::new(path, size).into_drawing_area();
    let fail = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    root.fill(&WHITE).map_err(|e| fail(&e))?;
    let areas = root.split_evenly((1, panels.len().max(1)));
    for (area, p) in areas.iter().zip(panels) {
        panel(area, p).map_err(|e| fail(&e))?;
    }
    root.present().map_err(|e| fail(&e))
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// A point's 1σ bar, kept above 5 % of its value for the log scale.
fn bar(&(_, v, e): &(f64, f64, f64)) -> (f64, f64) {
    (v * (1.0 - e).max(0.05), v * (1.0 + e))
}

fn panel(area: &Area, p: &Panel) -> Result<(), Box<dyn std::error::Error>> {
    let points = p.curves.iter().flat_map(|c| &c.points);
    let (t0, t1) = points
        .clone()
        .map(|q| q.0)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
            (lo.min(t), hi.max(t))
        });
    let (lo, hi) = points
        .map(bar)
        .filter(|(l, h)| *l > 0.0 && h.is_finite())
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), (l, h)| {
            (lo.min(l), hi.max(h))
        });
    if !(t0 > 0.0 && t1.is_finite()) || lo.is_infinite() || hi <= 0.0 {
        return Ok(());
    }
    let mut chart = ChartBuilder::on(area)
        .caption(&p.caption, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(80)
        .build_cartesian_2d(
            (t0 / 1.5..t1 * 1.5).log_scale(),
            (lo / 1.5..hi * 1.5).log_scale(),
        )?;
    chart
        .configure_mesh()
        .x_desc(&p.x_desc)
        .y_desc(&p.y_desc)
        .label_style(("sans-serif", 14))
        .draw()?;
    for (curve, c) in p.curves.iter().zip(COLOURS.iter().copied().cycle()) {
        let name = &curve.name;
        let fit = curve.fit.iter().copied().filter(|(_, v)| *v > 0.0);
        chart
            .draw_series(LineSeries::new(fit, c.stroke_width(2)))?
            .label(format!("{name}: fit"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        let shown: Vec<(f64, f64, f64, f64)> = curve
            .points
            .iter()
            .filter(|q| q.1 > 0.0)
            .map(|q| {
                let (l, h) = bar(q);
                (q.0, q.1, l, h)
            })
            .collect();
        chart.draw_series(
            shown
                .iter()
                .map(|q| PathElement::new(vec![(q.0, q.2), (q.0, q.3)], c.stroke_width(1))),
        )?;
        chart
            .draw_series(shown.iter().map(|q| Circle::new((q.0, q.1), 3, c.filled())))?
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
