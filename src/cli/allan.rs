//! `gyrolat allan`: the overlapping Allan deviation of every gyro and accelerometer axis of a
//! capture, read through the config's decoder and calibration in one pass
//! ([`crate::allan::AllanStream`]: memory does not grow with the capture).

use super::error::{CliError, Stdout, note};
use super::plot::{Curve, Panel};
use crate::Record;
use crate::allan::{AllanPoint, AllanStream, NoiseTerms, Term};
use crate::config::Config;
use crate::source::replay::ReplayReader;
use clap::Args;
use serde::Serialize;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// `gyrolat allan`.
#[derive(Args, Debug)]
pub(crate) struct AllanArgs {
    /// The config and the capture.
    #[command(flatten)]
    pub capture: super::args::CaptureArgs,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Print a `[sensor]` section for gyrolatd's config, from the fits.
    #[arg(long, conflicts_with = "json")]
    pub toml: bool,
    /// Also write a log–log PNG here: each axis's Allan deviation with its 1σ bars and fitted
    /// curve (needs DejaVu Sans, Debian's fonts-dejavu-core).
    #[arg(long, value_name = "PNG")]
    pub plot: Option<PathBuf>,
}

/// A fitted term in the unit its name says, with its 1σ relative uncertainty and the τ it was
/// read at.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Fitted {
    /// The coefficient.
    pub value: f64,
    /// Its 1σ relative uncertainty.
    pub relative_error: f64,
    /// Where the term dominates the curve, seconds.
    pub tau_s: f64,
}

/// One gyro axis's terms (IEEE 952 Annex C), or `null` where the record does not show one.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct GyroFit {
    /// Angle quantisation, arcseconds (″).
    pub quantization_arcsec: Option<Fitted>,
    /// Angle random walk, °/√h.
    pub arw_deg_rt_h: Option<Fitted>,
    /// Bias instability, °/h: the peak of its Allan deviation over 0.664.
    pub bias_instability_deg_h: Option<Fitted>,
    /// The correlation time of the bias instability where it is a Markov bump, seconds
    /// (`null`: a flat floor, flicker).
    pub bias_correlation_s: Option<f64>,
    /// Rate random walk, °/h/√h.
    pub rrw_deg_h_rt_h: Option<Fitted>,
}

/// One accelerometer axis's terms, or `null` where the record does not show one.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct AccelFit {
    /// Velocity quantisation, m/s.
    pub quantization_m_s: Option<Fitted>,
    /// Velocity random walk, m/s/√h.
    pub vrw_m_s_rt_h: Option<Fitted>,
    /// Bias instability, m/s²: the peak of its Allan deviation over 0.664.
    pub bias_instability_m_s2: Option<Fitted>,
    /// As the gyro's, seconds.
    pub bias_correlation_s: Option<f64>,
    /// Acceleration random walk, m/s²/√h.
    pub arw_m_s2_rt_h: Option<Fitted>,
}

fn scaled(t: Option<Term>, factor: f64) -> Option<Fitted> {
    t.map(|t| Fitted {
        value: t.value * factor,
        relative_error: t.relative_error,
        tau_s: t.tau_s,
    })
}

impl GyroFit {
    /// From terms fitted to rates in °/h and τ in s: `Q` in (°/h)·s is arcseconds, `N/60` is
    /// °/√h, `60 K` is °/h/√h.
    fn new(t: &NoiseTerms) -> GyroFit {
        GyroFit {
            quantization_arcsec: scaled(t.quantization, 1.0),
            arw_deg_rt_h: scaled(t.random_walk, 1.0 / 60.0),
            bias_instability_deg_h: scaled(t.bias_instability, 1.0),
            bias_correlation_s: t.bias_correlation_s,
            rrw_deg_h_rt_h: scaled(t.rate_random_walk, 60.0),
        }
    }
}

impl AccelFit {
    /// From terms fitted to m/s² and τ in s: `60 N` is m/s/√h, `60 K` is m/s²/√h.
    fn new(t: &NoiseTerms) -> AccelFit {
        AccelFit {
            quantization_m_s: scaled(t.quantization, 1.0),
            vrw_m_s_rt_h: scaled(t.random_walk, 60.0),
            bias_instability_m_s2: scaled(t.bias_instability, 1.0),
            bias_correlation_s: t.bias_correlation_s,
            arw_m_s2_rt_h: scaled(t.rate_random_walk, 60.0),
        }
    }
}

/// What `--json` prints.
#[derive(Debug, Serialize)]
pub struct AllanReport {
    /// Samples read.
    pub samples: u64,
    /// The sample interval, seconds.
    pub tau0_s: f64,
    /// τ of each row, seconds (octaves: τ0, 2τ0, 4τ0, …).
    pub tau_s: Vec<f64>,
    /// The overlapping Allan deviation of the rate, °/h, `[x, y, z]` per τ.
    pub gyro_adev_deg_h: Vec<[f64; 3]>,
    /// The overlapping Allan deviation of the specific force, m/s², `[x, y, z]` per τ.
    pub accel_adev_m_s2: Vec<[f64; 3]>,
    /// Each row's 1σ relative uncertainty, from its number of clusters.
    pub relative_error: Vec<f64>,
    /// Non-overlapping clusters of τ in the capture, per τ.
    pub clusters: Vec<u64>,
    /// The fitted terms of each gyro axis, `[x, y, z]`.
    pub gyro_fit: [GyroFit; 3],
    /// The fitted terms of each accelerometer axis, `[x, y, z]`.
    pub accel_fit: [AccelFit; 3],
    /// The terms of the gyro triad: the fit of its three axes' mean Allan variance, what a
    /// `[sensor]` key describes (`--toml` prints these).
    pub gyro_triad_fit: GyroFit,
    /// The accelerometer triad's, likewise.
    pub accel_triad_fit: AccelFit,
    /// The fits in the samples' units (gyros °/h, then accelerometers m/s²), for the plot.
    #[serde(skip)]
    pub terms: [NoiseTerms; 6],
}

impl AllanReport {
    fn new(samples: u64, tau0_s: f64, points: &[AllanPoint<6>]) -> AllanReport {
        let triad = |p: &AllanPoint<6>, k: usize| [p.adev[k], p.adev[k + 1], p.adev[k + 2]];
        let terms: [NoiseTerms; 6] = std::array::from_fn(|c| NoiseTerms::fit(points, &[c]));
        AllanReport {
            samples,
            tau0_s,
            tau_s: points.iter().map(|p| p.tau_s).collect(),
            gyro_adev_deg_h: points.iter().map(|p| triad(p, 0)).collect(),
            accel_adev_m_s2: points.iter().map(|p| triad(p, 3)).collect(),
            relative_error: points.iter().map(AllanPoint::relative_error).collect(),
            clusters: points.iter().map(|p| p.clusters).collect(),
            gyro_fit: std::array::from_fn(|i| GyroFit::new(&terms[i])),
            accel_fit: std::array::from_fn(|i| AccelFit::new(&terms[3 + i])),
            gyro_triad_fit: GyroFit::new(&NoiseTerms::fit(points, &[0, 1, 2])),
            accel_triad_fit: AccelFit::new(&NoiseTerms::fit(points, &[3, 4, 5])),
            terms,
        }
    }
}

/// The Allan deviation of the capture at `file`, decoded and calibrated as `config` says.
pub fn allan(config: &Config, file: &Path, progress: bool) -> Result<AllanReport, String> {
    let name = file.display();
    let size = std::fs::metadata(file).map(|m| m.len()).unwrap_or(0);
    let mut reader =
        ReplayReader::open(file, &config.capture()).map_err(|e| format!("{name}: {e}"))?;
    let mut stream: Option<AllanStream<6>> = None;
    // Seconds summed: the interval is their ratio to the samples, the device's rate for a
    // device protocol and the timestamps' mean step for text or candump captures (whose first
    // sample has no interval, and whose printed times may be coarse).
    let mut seconds = 0.0;
    let mut batch = Vec::with_capacity(crate::source::BATCH);
    let mut shown = Instant::now();
    loop {
        reader.next_batch(&mut batch, crate::source::BATCH);
        if batch.is_empty() {
            break;
        }
        for record in &mut batch {
            let Record::Sample(s) = record else { continue };
            // A sample with no interval (a text capture's first line) carries no weight, as
            // in the estimator.
            if !(s.dt_s.is_finite() && s.dt_s > 0.0) {
                continue;
            }
            config.calibration.apply(s);
            seconds += s.dt_s;
            // The deviations do not depend on the interval the stream is made with (the
            // phase and τ scale alike): only τ does, set from the mean interval at the end.
            let a = stream.get_or_insert_with(|| AllanStream::new(s.dt_s));
            let g = s.gyro.map(crate::physics::rad_s_to_deg_h);
            a.push(&[g.x, g.y, g.z, s.accel.x, s.accel.y, s.accel.z]);
        }
        if progress && shown.elapsed() > Duration::from_millis(250) {
            shown = Instant::now();
            let read = reader.position();
            note(format_args!(
                "\rgyrolat allan: {:3.0} %",
                100.0 * read as f64 / size.max(1) as f64
            ));
        }
    }
    if progress {
        note("\rgyrolat allan: 100 %\n");
    }
    if let Some(e) = reader.error() {
        return Err(format!("{name}: {e}"));
    }
    let stream = stream.ok_or_else(|| format!("{name}: no samples with an interval decoded"))?;
    let tau0 = seconds / stream.samples() as f64;
    let points: Vec<AllanPoint<6>> = stream
        .deviations()
        .into_iter()
        .map(|p| AllanPoint {
            tau_s: p.m as f64 * tau0,
            ..p
        })
        .collect();
    Ok(AllanReport::new(stream.samples(), tau0, &points))
}

/// The table: τ, then each axis's deviation, with units.
fn table(r: &AllanReport) -> String {
    let mut s = format!(
        "{} samples, τ0 = {} s; overlapping Allan deviation (IEEE 1139)\n{:>12} {:>8} {:>6}  {:>36}  {:>36}\n",
        r.samples, r.tau0_s, "τ s", "clusters", "±", "gyro x / y / z °/h", "accel x / y / z m/s²"
    );
    for i in 0..r.tau_s.len() {
        let [gx, gy, gz] = r.gyro_adev_deg_h[i];
        let [ax, ay, az] = r.accel_adev_m_s2[i];
        s += &format!(
            "{:>12.4} {:>8} {:>5.1}%  {gx:>11.4e} {gy:>11.4e} {gz:>11.4e}  {ax:>11.4e} {ay:>11.4e} {az:>11.4e}\n",
            r.tau_s[i],
            r.clusters[i],
            100.0 * r.relative_error[i],
        );
    }
    s
}

/// The fits, a line per term and axis.
fn fits(r: &AllanReport) -> String {
    let show = |f: Option<Fitted>| {
        f.map_or(format!("{:^15}", "-"), |f| {
            format!("{:.4e} ±{:>3.0}%", f.value, 100.0 * f.relative_error)
        })
    };
    let mut s = String::from(
        "\nfits (IEEE 952; - where the record does not show the term; the triad's is the fit of \
         its axes' mean, what --toml prints):\n",
    );
    s += &format!(
        "{:>30}  {:^15}  {:^15}  {:^15}  {:^15}\n",
        "", "x", "y", "z", "triad"
    );
    let (g, a) = (&r.gyro_fit, &r.accel_fit);
    let (gt, at) = (&r.gyro_triad_fit, &r.accel_triad_fit);
    let four =
        |axes: [Option<Fitted>; 3], triad: Option<Fitted>| [axes[0], axes[1], axes[2], triad];
    let rows: [(&str, [Option<Fitted>; 4]); 8] = [
        (
            "gyro quantisation ″",
            four(g.map(|f| f.quantization_arcsec), gt.quantization_arcsec),
        ),
        (
            "gyro ARW °/√h",
            four(g.map(|f| f.arw_deg_rt_h), gt.arw_deg_rt_h),
        ),
        (
            "gyro bias instability °/h",
            four(
                g.map(|f| f.bias_instability_deg_h),
                gt.bias_instability_deg_h,
            ),
        ),
        (
            "gyro RRW °/h/√h",
            four(g.map(|f| f.rrw_deg_h_rt_h), gt.rrw_deg_h_rt_h),
        ),
        (
            "accel quantisation m/s",
            four(a.map(|f| f.quantization_m_s), at.quantization_m_s),
        ),
        (
            "accel VRW m/s/√h",
            four(a.map(|f| f.vrw_m_s_rt_h), at.vrw_m_s_rt_h),
        ),
        (
            "accel bias instability m/s²",
            four(a.map(|f| f.bias_instability_m_s2), at.bias_instability_m_s2),
        ),
        (
            "accel random walk m/s²/√h",
            four(a.map(|f| f.arw_m_s2_rt_h), at.arw_m_s2_rt_h),
        ),
    ];
    for (name, v) in rows {
        s += &format!(
            "{name:>30}  {}  {}  {}  {}\n",
            show(v[0]),
            show(v[1]),
            show(v[2]),
            show(v[3])
        );
    }
    let correlation = |axes: [Option<f64>; 3], triad: Option<f64>| {
        [axes[0], axes[1], axes[2], triad]
            .map(|t| {
                t.map_or(format!("{:^15}", "-"), |t| {
                    format!("{:^15}", format!("{t:.0} s"))
                })
            })
            .join("  ")
    };
    s += &format!(
        "{:>30}  {}\n{:>30}  {}\n",
        "gyro bias correlation time",
        correlation(g.map(|f| f.bias_correlation_s), gt.bias_correlation_s),
        "accel bias correlation time",
        correlation(a.map(|f| f.bias_correlation_s), at.bias_correlation_s),
    );
    s
}

/// A `[sensor]` section from the triads' fits ([`AllanReport::gyro_triad_fit`]), with each
/// axis's own in the comment. The estimator weighs one figure per triad, and the latitude draws
/// on all three axes: the fit of their mean Allan variance is the triad's. Neither the largest
/// axis (σ too large by the spread of the axes' fits) nor a mean of the axes that show a term
/// (those whose realisation ran high) would be.
pub fn sensor_toml(r: &AllanReport) -> String {
    let key = |name: &str, triad: Option<Fitted>, v: [Option<Fitted>; 3], what: &str| {
        let axes: Vec<String> = v
            .iter()
            .map(|f| f.map_or("-".into(), |f| format!("{:.3e}", f.value)))
            .collect();
        format!(
            "{name} = {}    # {what}: the triad's fit; x, y, z alone {}\n",
            significant(triad.map_or(0.0, |f| f.value)),
            axes.join(", ")
        )
    };
    let g = &r.gyro_fit;
    let a = &r.accel_fit;
    let mut s = format!(
        "# From `gyrolat allan`: {} samples, τ0 = {} s, overlapping Allan deviation fitted by\n\
         # quantisation, random walk, bias instability (flat or Markov) and rate random walk (IEEE 952).\n\
         [sensor]\n",
        r.samples, r.tau0_s
    );
    s += &key(
        "gyro_arw_deg_rt_h",
        r.gyro_triad_fit.arw_deg_rt_h,
        g.map(|f| f.arw_deg_rt_h),
        "angle random walk, °/√h",
    );
    s += &key(
        "gyro_bias_instability_deg_h",
        r.gyro_triad_fit.bias_instability_deg_h,
        g.map(|f| f.bias_instability_deg_h),
        "bias instability (the floor's or bump's peak / 0.664), °/h",
    );
    s += &key(
        "accel_vrw_m_s_rt_h",
        r.accel_triad_fit.vrw_m_s_rt_h,
        a.map(|f| f.vrw_m_s_rt_h),
        "velocity random walk, m/s/√h",
    );
    s += &key(
        "accel_bias_instability_m_s2",
        r.accel_triad_fit.bias_instability_m_s2,
        a.map(|f| f.bias_instability_m_s2),
        "bias instability, m/s²",
    );
    s += "gyro_turn_on_bias_deg_h = 0.0      # one record cannot tell a turn-on bias: keep 0 for a \
          calibrated IMU, else the datasheet's repeatability\n";
    s += "accel_turn_on_bias_m_s2 = 0.0      # likewise\n";
    s
}

/// `v` to four significant digits, as a TOML float (0.002000, 12.35, 0.0).
fn significant(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return "0.0".into();
    }
    let decimals = (3 - v.abs().log10().floor() as i32).clamp(1, 17) as usize;
    format!("{v:.decimals$}")
}

/// The Allan deviation of the gyros (°/h) and the accelerometers (m/s²), log–log side by side,
/// 1400 × 560: each τ with its 1σ bar (from the clusters there), and each axis's fitted curve
/// (the sum of its IEEE 952 terms, 20 points an octave).
fn plot(r: &AllanReport, png: &Path) -> Result<(), String> {
    let panel = |unit: &str, adev: &[[f64; 3]], first: usize| {
        let (t0, t1) = match (r.tau_s.first(), r.tau_s.last()) {
            (Some(&t0), Some(&t1)) => (t0, t1),
            _ => (1.0, 1.0),
        };
        let octaves = (t1 / t0).log2().max(0.0);
        let curves = ["x", "y", "z"]
            .iter()
            .enumerate()
            .map(|(axis, name)| Curve {
                name: (*name).into(),
                points: (0..r.tau_s.len())
                    .map(|k| (r.tau_s[k], adev[k][axis], r.relative_error[k]))
                    .collect(),
                fit: (0..=(20.0 * octaves) as usize)
                    .map(|i| t0 * 2f64.powf(i as f64 / 20.0))
                    .map(|t| (t, r.terms[first + axis].adev(t)))
                    .collect(),
            })
            .collect();
        Panel {
            caption: format!("Overlapping Allan deviation, {unit}"),
            x_desc: "τ, s".into(),
            y_desc: unit.into(),
            curves,
        }
    };
    let panels = [
        panel("gyro, °/h", &r.gyro_adev_deg_h, 0),
        panel("accelerometer, m/s²", &r.accel_adev_m_s2, 3),
    ];
    super::plot::log_log(png, (1400, 560), &panels)
}

/// Runs the subcommand. `Err` exits 78 for an invalid config, 2 for no capture, 1 when the
/// capture cannot be read, holds no samples, or the plot cannot be written.
pub(crate) fn run(args: &AllanArgs) -> Result<(), CliError> {
    let (config, file) = args.capture.load("allan")?;
    let r = allan(&config, &file, std::io::stderr().is_terminal())
        .map_err(|e| CliError::failed("allan", e, 1))?;
    // The plot first: a plot that cannot be written fails the command before any report.
    if let Some(png) = &args.plot {
        plot(&r, png).map_err(|e| CliError::failed("allan", format!("the plot: {e}"), 1))?;
    }
    let mut out = Stdout::new("allan");
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::to_string(&r).expect("reports serialise")
        )?;
    } else if args.toml {
        write!(out, "{}", sensor_toml(&r))?;
    } else {
        write!(out, "{}{}", table(&r), fits(&r))?;
    }
    out.flush()
}
