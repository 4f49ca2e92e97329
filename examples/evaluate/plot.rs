//! The evaluation's plots: PNG files in [`OUT`], every one in the same frame (canvas, caption,
//! axes, legend), so that a section only says what it draws.

use crate::common::OUT;
use gyrolat::sim::Grade;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;
use std::path::Path;

/// The colours of a plot's lines, in turn.
pub(crate) const COLORS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];

/// The chart a [`plot`]'s drawing draws on.
pub(crate) type Chart<'a, X, Y> = ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>;

/// What frames a [`plot`]: the file in [`OUT`], the canvas in pixels, the caption and its font
/// size, and the axes' descriptions.
pub(crate) struct Frame<'a> {
    /// The file's name in [`OUT`].
    pub(crate) file: &'a str,
    /// Width and height, pixels.
    pub(crate) size: (u32, u32),
    /// The caption and its font size.
    pub(crate) caption: (&'a str, i32),
    /// The x and the y axis's descriptions.
    pub(crate) desc: (&'a str, &'a str),
    /// How the y axis's labels read, when not as plotters writes them.
    pub(crate) y_labels: Option<&'a dyn Fn(&f64) -> String>,
}

impl<'a> Frame<'a> {
    /// The frame of most plots: 900 × 560, a caption in 20 px, plotters' y labels.
    pub(crate) fn new(file: &'a str, caption: &'a str, desc: (&'a str, &'a str)) -> Frame<'a> {
        Frame {
            file,
            size: (900, 560),
            caption: (caption, 20),
            desc,
            y_labels: None,
        }
    }
}

/// Draws a plot on axes `x` and `y`: a white canvas, the frame's caption and mesh, whatever
/// `draw` draws, and the legend, the same way in every plot; then writes the file.
pub(crate) fn plot<X, Y>(
    frame: Frame,
    x: X,
    y: Y,
    draw: impl FnOnce(&mut Chart<X::CoordDescType, Y::CoordDescType>),
) where
    X: AsRangedCoord,
    X::CoordDescType: ValueFormatter<X::Value>,
    Y: AsRangedCoord<Value = f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let path = Path::new(OUT).join(frame.file);
    let root = BitMapBackend::new(&path, frame.size).into_drawing_area();
    root.fill(&WHITE).unwrap();
    let mut chart = ChartBuilder::on(&root)
        .caption(frame.caption.0, ("sans-serif", frame.caption.1))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(x, y)
        .unwrap();
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(frame.desc.0)
        .y_desc(frame.desc.1)
        .label_style(("sans-serif", 15));
    if let Some(labels) = frame.y_labels {
        mesh.y_label_formatter(labels);
    }
    mesh.draw().unwrap();
    draw(&mut chart);
    chart
        .configure_series_labels()
        .background_style(WHITE)
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()
        .unwrap();
    root.present().unwrap();
}

/// Points of a curve, (x, y).
pub(crate) type Points = Vec<(f64, f64)>;

/// A line of [`plot_lines`]: its name (empty: a companion of the line before), its points, and
/// whether it is dashed.
pub(crate) type Line<'a> = (&'a str, &'a [(f64, f64)], bool);

/// A plot of lines on linear axes, each `(name, points, dashed)`; the colour advances with
/// each named line, and a nameless line takes its predecessor's colour (a companion, such as a
/// theory mark).
pub(crate) fn plot_lines(
    file: &str,
    caption: &str,
    desc: (&str, &str),
    (xr, yr): (std::ops::Range<f64>, std::ops::Range<f64>),
    series: &[Line],
) {
    plot(Frame::new(file, caption, desc), xr, yr, |chart| {
        let mut colour = 0;
        for (i, (name, pts, dashed)) in series.iter().enumerate() {
            if i > 0 && !name.is_empty() {
                colour += 1;
            }
            let c = COLORS[colour % COLORS.len()];
            let style = c.stroke_width(if *dashed { 1 } else { 2 });
            let anno = if *dashed {
                chart.draw_series(DashedLineSeries::new(pts.iter().copied(), 6, 4, style))
            } else {
                chart.draw_series(LineSeries::new(pts.iter().copied(), style))
            }
            .unwrap();
            if !name.is_empty() {
                anno.label(*name)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            }
        }
    });
}

/// A grade's points of (T, RMS, mean σ, bound), with its colour index.
pub(crate) type Series = (Grade, usize, Vec<(f64, f64, f64, f64)>);

/// A log–log plot of (T, RMS, mean σ, bound) per grade.
pub(crate) fn plot_loglog(file: &str, caption: &str, desc: (&str, &str), series: &[Series]) {
    let all = series
        .iter()
        .flat_map(|s| s.2.iter().flat_map(|p| [p.1, p.2, p.3]));
    let (lo, hi) = all.fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    let frame = Frame {
        size: (900, 600),
        ..Frame::new(file, caption, desc)
    };
    let x = (20f64..800f64).log_scale();
    plot(frame, x, (lo / 1.5..hi * 1.5).log_scale(), |chart| {
        for (grade, i, pts) in series {
            let c = COLORS[*i];
            chart
                .draw_series(LineSeries::new(
                    pts.iter().map(|p| (p.0, p.3)),
                    c.stroke_width(2),
                ))
                .unwrap()
                .label(grade.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            chart
                .draw_series(pts.iter().map(|p| Circle::new((p.0, p.1), 4, c.filled())))
                .unwrap();
            chart
                .draw_series(DashedLineSeries::new(
                    pts.iter().map(|p| (p.0, p.2)),
                    6,
                    4,
                    c.stroke_width(1),
                ))
                .unwrap();
        }
    });
}
