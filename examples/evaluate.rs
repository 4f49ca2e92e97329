//! The accuracy evaluation: many seeded simulations through the real path (the IMU model's
//! samples encoded as KVH 1750 frames, decoded, calibrated, averaged) and what comes out,
//! against the physics. Writes `docs/accuracy/results.md` and PNG plots, and exits non-zero if
//! an acceptance figure fails.
//!
//!     cargo run --release --example evaluate            # the full evaluation (a few minutes)
//!     cargo run --release --example evaluate -- --quick # a tenth of the runs, to try changes
//!     cargo run --release --example evaluate -- --only g  # one section (a, b, d, e, sway, f, g, h, i, j: the real record)
//!
//! The same seeds give the same table, bit for bit: every run is seeded by its index, and
//! results are gathered in index order whatever the threads did.

use bytes::BytesMut;
use gyrolat::estimator::{ConvergedBy, Estimate, Estimator, EstimatorConfig, Status};
use gyrolat::frame::kvh::{self, KvhFormat, KvhSettings};
use gyrolat::frame::{SerialCodec, SerialProtocol};
use gyrolat::physics::{self, EARTH_RATE_RAD_S};
use gyrolat::sim::{Grade, ImuSpec, Scenario, Simulator, Sway, Turn, Vehicle};
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::Path;

#[path = "../tests/common/record.rs"]
mod record;
// Section (j), in a room of its own (this file is the evaluation's dumping ground).
#[path = "evaluation/real_record.rs"]
mod real_record;
use real_record::real_record;

/// Sample rate of the simulated IMU. White-noise statistics of the window means do not depend
/// on it; a low rate keeps the evaluation short.
const RATE_HZ: f64 = 20.0;
const OUT: &str = "docs/accuracy";

/// The datasheet floors under a run's σ.
#[derive(Clone, Copy, PartialEq)]
enum Floors {
    /// The white noise only: for white-noise IMUs.
    White,
    /// The white noise and the bias instability.
    WithBias,
}

/// The estimator settings of a deployed daemon for a grade: the datasheet figures as floors
/// (`with_bias_floor` adds the bias instability), a window since the last reset.
fn config(grade: Grade, floors: Floors) -> EstimatorConfig {
    let sheet = grade.datasheet();
    // The model's IMUs have no turn-on bias unless a section gives them one.
    let c = EstimatorConfig {
        window_s: 0.0,
        ..EstimatorConfig::for_calibrated_imu().with_datasheet(sheet)
    };
    if floors == Floors::WithBias {
        c
    } else {
        EstimatorConfig {
            gyro_bias_instability: 0.0,
            accel_bias_instability: 0.0,
            ..c
        }
    }
}

/// One simulated session through encode → decode → calibrate → estimate; `observe` sees the
/// estimate after every second of data.
fn session(
    spec: ImuSpec,
    scenario: Scenario,
    seed: u64,
    est: EstimatorConfig,
    duration_s: f64,
    observe: impl FnMut(f64, &Estimate),
) {
    session_at(RATE_HZ, spec, scenario, seed, est, duration_s, observe);
}

/// [`session`] at `rate_hz`.
fn session_at(
    rate_hz: f64,
    spec: ImuSpec,
    scenario: Scenario,
    seed: u64,
    est: EstimatorConfig,
    duration_s: f64,
    mut observe: impl FnMut(f64, &Estimate),
) {
    let settings = KvhSettings {
        rate_hz,
        ..KvhSettings::default()
    };
    let mut sim = Simulator::new(spec, scenario, rate_hz, seed);
    let mut codec = SerialCodec::new(&SerialProtocol::Kvh1750(settings.clone()));
    let mut estimator = Estimator::new(est);
    let mut bytes = Vec::new();
    let mut buf = BytesMut::new();
    let per_second = rate_hz as usize;
    let mut k = 0u64;
    for second in 1..=(duration_s as usize) {
        bytes.clear();
        for _ in 0..per_second {
            encode_next(&mut sim, &settings, k, &mut bytes);
            k += 1;
        }
        buf.extend_from_slice(&bytes);
        estimator.feed(codec.records(&mut buf));
        observe(second as f64, &estimator.estimate());
    }
    assert_eq!(
        codec.counts().bad(),
        0,
        "the codec rejected simulated frames"
    );
}

/// The simulator's next sample as the `k`-th KVH 1750 Format A frame, onto `bytes`.
fn encode_next(sim: &mut Simulator, settings: &KvhSettings, k: u64, bytes: &mut Vec<u8>) {
    kvh::encode(
        &sim.next_sample(),
        settings,
        KvhFormat::A,
        (k % 128) as u8,
        bytes,
    );
}

/// `f(i)` for i in 0..n on two threads, in index order.
fn par_map<T: Send>(n: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    let threads = std::thread::available_parallelism()
        .map_or(2, |p| p.get())
        .min(8);
    let mut slots: Vec<Option<T>> = (0..n).map(|_| None).collect();
    std::thread::scope(|s| {
        let chunks: Vec<_> = slots
            .chunks_mut(n.div_ceil(threads).max(1))
            .enumerate()
            .collect();
        let size = n.div_ceil(threads).max(1);
        for (c, chunk) in chunks {
            let f = &f;
            s.spawn(move || {
                for (j, slot) in chunk.iter_mut().enumerate() {
                    *slot = Some(f(c * size + j));
                }
            });
        }
    });
    slots
        .into_iter()
        .map(|x| x.expect("every slot filled"))
        .collect()
}

/// A seeded random attitude: each run sees the IMU mounted differently.
fn attitude(seed: u64) -> (f64, f64, f64) {
    let u = |k: u64| {
        ((seed.wrapping_add(k).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 11) as f64)
            / (1u64 << 53) as f64
    };
    (u(1) * 60.0 - 30.0, u(2) * 60.0 - 30.0, u(3) * 360.0)
}

fn rms(xs: &[f64]) -> f64 {
    (xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64).sqrt()
}

fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len() as f64
}

/// The Cramér–Rao bound of METHOD.md §4 for white noise, degrees.
fn bound_deg(grade: Grade, t: f64, lat: f64) -> f64 {
    let spec = ImuSpec::white_only(grade);
    let g = physics::normal_gravity(lat.to_radians(), 0.0);
    ((spec.gyro.white / EARTH_RATE_RAD_S).powi(2) / t + (spec.accel.white / g).powi(2) / t)
        .sqrt()
        .to_degrees()
}

struct Check {
    name: String,
    value: String,
    pass: bool,
}

struct Report {
    md: String,
    checks: Vec<Check>,
    /// Section (g)'s σ / RMS of the record's model at 300 and 600 s, for section (j).
    model_ratios: Option<[f64; 2]>,
}

impl Report {
    fn check(&mut self, name: impl Into<String>, value: String, pass: bool) {
        self.checks.push(Check {
            name: name.into(),
            value,
            pass,
        });
    }
}

const COLORS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let scale = |n: usize| if quick { (n / 10).max(20) } else { n };
    gyrolat::cli::plot::register_font().expect("a font for the plots");
    std::fs::create_dir_all(OUT).expect("creating docs/accuracy");
    let started = std::time::Instant::now();
    let mut r = Report {
        md: String::new(),
        checks: Vec::new(),
        model_ratios: None,
    };
    let _ = writeln!(
        r.md,
        "# Accuracy results\n\nGenerated by `cargo run --release --example evaluate`{}. Every run is a simulated \
         IMU at {RATE_HZ} Hz whose samples are encoded as KVH 1750 Format A frames, decoded, \
         calibrated and averaged by the daemon's own pipeline (1 s blocks, a window since the last \
         reset, σ floored by the grade's datasheet figures). Seeds are the run numbers: the same \
         command gives the same tables. See `docs/ACCURACY.md` for what they mean.\n",
        if quick {
            " -- --quick (a tenth of the runs)"
        } else {
            ""
        }
    );
    // `--only LETTER` runs one section (a–j; j beside the model only after g, in a full run), to try a change; the files it writes are then
    // partial.
    let only = std::env::args().skip_while(|a| a != "--only").nth(1);
    let sections: [(&str, Section, usize); 10] = [
        ("a", convergence_vs_time, 2000),
        ("b", forms_vs_latitude, 1000),
        ("d", heading_steps, 40),
        ("e", time_to_converge, 200),
        ("sway", sway_and_turn, 2000),
        ("f", positions, 200),
        ("g", vehicle, 200),
        ("h", shipped_defaults, 200),
        ("i", allan_presets, 200),
        ("j", real_record, 1),
    ];
    for (name, section, runs) in sections {
        if only.as_deref().is_none_or(|o| o == name) {
            section(&mut r, scale(runs));
        }
    }

    let _ = writeln!(r.md, "## Acceptance\n\n| check | value | |\n|---|---|---|");
    for c in &r.checks {
        let _ = writeln!(
            r.md,
            "| {} | {} | {} |",
            c.name,
            c.value,
            if c.pass { "pass" } else { "**FAIL**" }
        );
    }
    if only.is_none() {
        std::fs::write(Path::new(OUT).join("results.md"), &r.md).expect("writing results.md");
    }
    println!("{}", r.md);
    eprintln!("evaluation took {:.0} s", started.elapsed().as_secs_f64());
    if r.checks.iter().any(|c| !c.pass) && !quick && only.is_none() {
        std::process::exit(1);
    }
}

/// (a) RMS error and mean σ against averaging time, per grade, with the bound; (c) coverage.
fn convergence_vs_time(r: &mut Report, runs: usize) {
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
        "averaging time, s",
        "latitude error, °",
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

/// (b) The atan2 form against the paper's form, 0–85°, on the same data.
fn forms_vs_latitude(r: &mut Report, runs: usize) {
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
    let path = Path::new(OUT).join("forms.png");
    let root = BitMapBackend::new(&path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).unwrap();
    let ymax = p_pts.iter().chain(&a_pts).map(|p| p.1).fold(0.0, f64::max) * 1.5;
    let ymin = a_pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min) / 1.5;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "RMS latitude error: atan2 form and the paper's form (navigation, 300 s)",
            ("sans-serif", 20),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(0f64..85f64, (ymin..ymax).log_scale())
        .unwrap();
    chart
        .configure_mesh()
        .x_desc("latitude, °")
        .y_desc("RMS error, °")
        .label_style(("sans-serif", 15))
        .draw()
        .unwrap();
    for (pts, name, c) in [
        (&a_pts, "atan2 (ours)", COLORS[0]),
        (&p_pts, "paper's form", COLORS[1]),
    ] {
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
            .unwrap()
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 3, c.filled())))
            .unwrap();
    }
    finish(&mut chart, &root);
}

/// Draws a plot's legend, the same way in every plot, and writes the file.
fn finish<'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, CT>,
    root: &DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>,
) {
    chart
        .configure_series_labels()
        .background_style(WHITE)
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()
        .unwrap();
    root.present().unwrap();
}

/// (d) The paper's Fig. 3 experiment: still positions 30° apart about the vertical, a biased IMU.
fn heading_steps(r: &mut Report, runs: usize) {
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
    // The error model's prediction for each heading: b⊥/Ω + b_N/g.
    let sim = Simulator::new(spec, scenario.clone(), RATE_HZ, 0);
    let prediction: Vec<f64> = (0..positions)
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
        .collect();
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

/// heading.png: per heading (°), the atan2 form's mean error and std, the error model's
/// prediction and the paper form's mean error, degrees.
fn plot_heading(pts: &[(f64, f64, f64, f64, f64)]) {
    let path = Path::new(OUT).join("heading.png");
    let root = BitMapBackend::new(&path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).unwrap();
    let span = pts
        .iter()
        .flat_map(|p| [p.1.abs() + p.2, p.3.abs(), p.4.abs()])
        .fold(0.0, f64::max)
        * 1.3;
    let mut chart = ChartBuilder::on(&root)
        .caption("Latitude error against heading, biased navigation IMU (Fig. 3 of the paper, simulated)", ("sans-serif", 18))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(-10f64..340f64, -span..span)
        .unwrap();
    chart
        .configure_mesh()
        .x_desc("heading, °")
        .y_desc("latitude error, °")
        .label_style(("sans-serif", 15))
        .draw()
        .unwrap();
    chart
        .draw_series(LineSeries::new(
            pts.iter().map(|p| (p.0, p.3)),
            COLORS[2].stroke_width(2),
        ))
        .unwrap()
        .label("error model: b⊥/Ω + b_N/g")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], COLORS[2].stroke_width(2)));
    chart
        .draw_series(
            pts.iter()
                .map(|p| EmptyElement::at((p.0, p.1)) + Circle::new((0, 0), 4, COLORS[0].filled())),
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
    finish(&mut chart, &root);
}

/// (e) Time to converge per grade, against theory: to 0.1°, and to a target each grade can reach.
fn time_to_converge(r: &mut Report, runs: usize) {
    let lat = 50.45f64;
    let _ = writeln!(
        r.md,
        "## (e) Time to converge\n\nDatasheet floors configured (white noise and bias instability), \
         `min_duration_s` 30, window since reset, up to 1800 s; {runs} runs per line. Theory: `T* = N_g² / (Ω² (σ*² − floor²))` \
         with the floor `(B_g/Ω)² + (B_a/g)²`, at least `min_duration_s`; unreachable when the floor is at or above the target.\n\n\
         | grade | target ° | theory s | median s | 10–90 % s | converged runs | latitude RMS at convergence ° |\n|---|---|---|---|---|---|---|"
    );
    // Per reachable line: its name, the fraction converged by each time, theory's time.
    let mut cdfs: Vec<(String, Points, f64)> = Vec::new();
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

/// Section (e)'s runs of one line: theory's time to `target` (None: unreachable) and each run's
/// first `converged` (time, latitude error), if any.
fn converge_runs(
    grade: Grade,
    target: f64,
    lat: f64,
    runs: usize,
) -> (Option<f64>, Vec<Option<(f64, f64)>>) {
    let d = grade.datasheet();
    let g = physics::normal_gravity(lat.to_radians(), 0.0);
    let floor = (d.gyro_bias_instability() / EARTH_RATE_RAD_S).powi(2)
        + (d.accel_bias_instability_m_s2 / g).powi(2);
    let white = (d.gyro_arw() / EARTH_RATE_RAD_S).powi(2) + (d.accel_vrw() / g).powi(2);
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

/// Points of a curve, (x, y).
type Points = Vec<(f64, f64)>;

/// A line of [`plot_lines`]: its name (empty: a companion of the line before), its points, and
/// whether it is dashed.
type Line<'a> = (&'a str, &'a [(f64, f64)], bool);

/// The error function (Abramowitz and Stegun 7.1.26, |error| < 1.5e-7).
fn erf(x: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
    let y = 1.0
        - (((((1.061_405_429 * t - 1.453_152_027) * t) + 1.421_413_741) * t - 0.284_496_736) * t
            + 0.254_829_592)
            * t
            * (-x * x).exp();
    y.copysign(x)
}

/// A plot of lines on linear axes, each `(name, points, dashed)`; the colour advances with
/// each named line, and a nameless line takes its predecessor's colour (a companion, such as a
/// theory mark).
fn plot_lines(
    file: &str,
    caption: &str,
    (x_desc, y_desc): (&str, &str),
    (xr, yr): (std::ops::Range<f64>, std::ops::Range<f64>),
    series: &[Line],
) {
    let path = Path::new(OUT).join(file);
    let root = BitMapBackend::new(&path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).unwrap();
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(xr, yr)
        .unwrap();
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style(("sans-serif", 15))
        .draw()
        .unwrap();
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
    finish(&mut chart, &root);
}

/// Sway (coverage stays honest) and a turn (moving, no converged fix across it).
fn sway_and_turn(r: &mut Report, runs: usize) {
    let lat = 50.45;
    let _ = writeln!(
        r.md,
        "## Sway and turns\n\nSway: ±{}° of quasi-static tilt at {}–{} Hz about horizontal axes (wind on a parked \
         vehicle), white-noise IMU, T = 300 s.\n\n| grade | runs | compensated | RMS ° | mean σ ° | bound ° | 2σ coverage |\n|---|---|---|---|---|---|---|",
        Sway::WIND.amplitude_deg,
        Sway::WIND.min_hz,
        Sway::WIND.max_hz
    );
    for grade in [Grade::Navigation, Grade::Tactical] {
        let n = if grade == Grade::Navigation {
            runs
        } else {
            runs / 4
        };
        let res: Vec<(f64, f64, bool)> = par_map(n, |i| {
            let seed = 50_000 + i as u64;
            let (ro, pi, he) = attitude(seed);
            let mut sc = Scenario::still(lat, ro, pi, he);
            sc.sway = Some(Sway::WIND);
            let mut last = (0.0, 0.0, false);
            session(
                ImuSpec::white_only(grade),
                sc,
                seed,
                config(grade, Floors::White),
                300.0,
                |_, e| {
                    if let (Some(l), Some(s)) = (e.lat_deg, e.sigma_deg) {
                        last = (l - lat, s, e.sway);
                    }
                },
            );
            last
        });
        let cover = res.iter().filter(|x| x.0.abs() <= 2.0 * x.1).count() as f64 / n as f64;
        let comp = res.iter().filter(|x| x.2).count();
        let _ = writeln!(
            r.md,
            "| {} | {n} | {comp} | {:.4} | {:.4} | {:.4} | {:.1} % |",
            grade.as_str(),
            rms(&res.iter().map(|x| x.0).collect::<Vec<_>>()),
            mean(&res.iter().map(|x| x.1).collect::<Vec<_>>()),
            bound_deg(grade, 300.0, lat),
            100.0 * cover
        );
        r.check(
            format!("sway, {}: 2σ coverage 93–97 % ({n} runs)", grade.as_str()),
            format!("{:.1} %", 100.0 * cover),
            (0.93..=0.97).contains(&cover),
        );
    }

    // A 30° turn in the middle of a 300 s window.
    let n = runs / 10;
    let (turn_at, turn_s) = (150.0, 5.0);
    let res: Vec<(bool, f64, usize)> = par_map(n, |i| {
        let seed = 60_000 + i as u64;
        let (ro, pi, he) = attitude(seed);
        let mut sc = Scenario::still(lat, ro, pi, he);
        sc.turns.push(Turn {
            start_s: turn_at,
            duration_s: turn_s,
            delta_deg: 30.0,
            driven_m_s2: 0.0,
        });
        let mut moving = false;
        // The longest window behind a converged fix after the turn began, less the time since
        // the turn ended: positive would mean data from before the turn.
        let mut worst_mix = f64::NEG_INFINITY;
        let mut converged_during = 0;
        let cfg = EstimatorConfig {
            window_s: 300.0,
            ..config(Grade::Navigation, Floors::WithBias)
        };
        session(
            ImuSpec::grade(Grade::Navigation),
            sc,
            seed,
            cfg,
            400.0,
            |t, e| {
                moving |= e.status == Status::Moving;
                if t > turn_at && e.status == Status::Converged {
                    if t < turn_at + turn_s {
                        converged_during += 1;
                    }
                    worst_mix = worst_mix.max(e.window_s - (t - (turn_at + turn_s)));
                }
            },
        );
        (moving, worst_mix, converged_during)
    });
    let all_moving = res.iter().all(|x| x.0);
    let worst = res.iter().map(|x| x.1).fold(f64::NEG_INFINITY, f64::max);
    let during: usize = res.iter().map(|x| x.2).sum();
    let _ = writeln!(
        r.md,
        "\nTurn: 30° about the vertical at {turn_at} s over {turn_s} s in a 300 s window, {n} runs: `moving` reported in \
         {} runs; converged fixes during the turn: {during}; the oldest data behind any converged fix after the turn is \
         {:.1} s after the turn ended (negative: none from before it).\n",
        res.iter().filter(|x| x.0).count(),
        -worst
    );
    r.check(
        "turn: moving reported in every run",
        format!("{}/{n}", res.iter().filter(|x| x.0).count()),
        all_moving,
    );
    r.check(
        "turn: no converged fix mixes data from before and after it",
        format!("margin {:.1} s", -worst),
        worst <= 0.0 && during == 0,
    );
}

/// A grade's points of (T, RMS, mean σ, bound), with its colour index.
type Series = (Grade, usize, Vec<(f64, f64, f64, f64)>);

/// A log–log plot of (T, RMS, mean σ, bound) per grade.
fn plot_loglog(file: &str, caption: &str, xdesc: &str, ydesc: &str, series: &[Series]) {
    let path = Path::new(OUT).join(file);
    let root = BitMapBackend::new(&path, (900, 600)).into_drawing_area();
    root.fill(&WHITE).unwrap();
    let all = series
        .iter()
        .flat_map(|s| s.2.iter().flat_map(|p| [p.1, p.2, p.3]));
    let (lo, hi) = all.fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(
            (20f64..800f64).log_scale(),
            (lo / 1.5..hi * 1.5).log_scale(),
        )
        .unwrap();
    chart
        .configure_mesh()
        .x_desc(xdesc)
        .y_desc(ydesc)
        .label_style(("sans-serif", 15))
        .draw()
        .unwrap();
    for (grade, i, pts) in series {
        let c = COLORS[*i];
        chart
            .draw_series(LineSeries::new(
                pts.iter().map(|p| (p.0, p.3)),
                c.stroke_width(2),
            ))
            .unwrap()
            .label(grade.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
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
    finish(&mut chart, &root);
}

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
    let d = Grade::Tactical.datasheet();
    let white = d.gyro_arw().powi(2) / 300.0;
    let b = d.gyro_bias_instability();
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
fn positions(r: &mut Report, runs: usize) {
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
    let path = Path::new(OUT).join("positions.png");
    let root = BitMapBackend::new(&path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).unwrap();
    let all = curves.iter().flatten();
    let ymax = all.clone().map(|p| p.1.max(p.2)).fold(0.0, f64::max) * 1.5;
    let ymin = all.map(|p| p.1.min(p.2)).fold(f64::INFINITY, f64::min) / 1.5;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "KVH-class FOG, 1 °/h turn-on bias: RMS error (—) and mean σ (- -)",
            ("sans-serif", 20),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(0f64..85f64, (ymin..ymax).log_scale())
        .unwrap();
    chart
        .configure_mesh()
        .x_desc("latitude, °")
        .y_desc("latitude error, °")
        .y_label_formatter(&|y| format!("{y:.2}"))
        .label_style(("sans-serif", 15))
        .draw()
        .unwrap();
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
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        chart
            .draw_series(DashedLineSeries::new(
                curves[k].iter().map(|p| (p.0, p.2)),
                6,
                4,
                c.stroke_width(1),
            ))
            .unwrap();
    }
    finish(&mut chart, &root);
}

/// A section of the evaluation: it writes its tables into the report, with this many runs.
type Section = fn(&mut Report, usize);

/// A seeded latitude, 5–75° in either hemisphere (north for even seeds).
fn site_latitude(seed: u64) -> f64 {
    let u = (seed.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64;
    (5.0 + 70.0 * u) * if seed.is_multiple_of(2) { 1.0 } else { -1.0 }
}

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
    first_converged: Option<(f64, f64, f64, ConvergedBy)>,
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
        let turn_on = physics::deg_h_to_rad_s(gyrolat::sim::REAL_RECORD_GYRO_BIAS_DEG_H);
        let mut spec = ImuSpec::real_record(seed);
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
fn vehicle(r: &mut Report, runs: usize) {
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
    let mut times: Vec<f64> = firsts.iter().map(|f| f.0).collect();
    times.sort_by(f64::total_cmp);
    let by_floor = firsts.iter().filter(|f| f.3 == ConvergedBy::Floor).count();
    let within = firsts.iter().filter(|f| f.1.abs() <= 2.0 * f.2).count();
    format!(
        "\n{}: first `converged` in {} of {runs} runs within {} s, median {} s ({} by the floor); \
         RMS error then {:.3}°, within 2σ in {} of them.\n",
        grade.as_str(),
        firsts.len(),
        VEHICLE_TIMES[VEHICLE_TIMES.len() - 1],
        times
            .get(times.len() / 2)
            .map_or("—".into(), |t| format!("{t:.0}")),
        by_floor,
        rms(&firsts.iter().map(|f| f.1).collect::<Vec<_>>()),
        within
    )
}

/// The shipped `config/gyrolatd.toml` with its `[source]` a simulator: navigation grade at
/// `lat`, this attitude and seed, turn-on biases of `turn_on_deg_h` per gyro (and 1 mg per
/// accelerometer when it is not 0), 100 Hz.
fn shipped_config(
    lat: f64,
    (roll, pitch, heading): (f64, f64, f64),
    seed: u64,
    turn_on_deg_h: f64,
) -> gyrolat::config::Config {
    let shipped =
        std::fs::read_to_string("config/gyrolatd.toml").expect("reading config/gyrolatd.toml");
    let (head, rest) = shipped
        .split_once("[source]\n")
        .expect("a [source] section");
    let rest = &rest[rest.find("\n[").expect("a section after [source]") + 1..];
    let accel = if turn_on_deg_h > 0.0 {
        1e-3 * physics::STANDARD_GRAVITY
    } else {
        0.0
    };
    let text = format!(
        "{head}[source]\nkind = \"simulator\"\ngrade = \"navigation\"\nlatitude_deg = {lat}\n\
         roll_deg = {roll}\npitch_deg = {pitch}\nheading_deg = {heading}\nrate_hz = 100.0\n\
         speed = 0.0\nseed = {seed}\ngyro_turn_on_bias_deg_h = {turn_on_deg_h}\n\
         accel_turn_on_bias_m_s2 = {accel}\n{rest}"
    );
    gyrolat::config::Config::parse(&text, Path::new("config/gyrolatd.toml"))
        .expect("the shipped config with a simulator")
}

/// Section (h): the shipped defaults with only `[source]` set (the simulator at navigation
/// grade): when the first `converged` comes on a still base, and whether σ then covers the
/// error.
fn shipped_defaults(r: &mut Report, runs: usize) {
    let _ = writeln!(
        r.md,
        "## (h) The shipped defaults\n\n`config/gyrolatd.toml` as shipped, with only `[source]` \
         changed to the simulator (navigation grade, 100 Hz, a still base at latitudes 5–75° in \
         both hemispheres, roll and pitch within ±10°, any heading), the daemon's own config \
         layer, calibration and estimator; {runs} seeds per line, up to 15 minutes each. \
         Defaults: a KVH-class `[sensor]` with a 1 °/h turn-on bias, target 0.1°, a 300 s \
         sliding window.\n\n| simulated turn-on bias | converged within 15 min | median time s | by the floor | error within 2σ then | RMS error then ° | mean σ then ° |\n|---|---|---|---|---|---|---|"
    );
    for turn_on in [0.0, 1.0] {
        let res: Vec<Option<(f64, f64, f64, ConvergedBy)>> = par_map(runs, |i| {
            let seed = 90_000 + i as u64;
            let (ro, pi, he) = attitude(seed);
            let lat = site_latitude(seed);
            let config = shipped_config(lat, (ro / 3.0, pi / 3.0, he), seed, turn_on);
            let gyrolat::config::SourceConfig::Simulator(sim) = &config.source else {
                unreachable!("a simulator source")
            };
            let [roll, pitch, heading] = sim.attitude_deg;
            let scenario = Scenario::still(sim.latitude_deg, roll, pitch, heading);
            let samples = Simulator::new(sim.imu(), scenario, sim.rate_hz, sim.seed);
            let mut est = Estimator::new(config.estimator).with_calibration(config.calibration);
            let per_second = sim.rate_hz as usize;
            let mut samples = samples.take(900 * per_second);
            for second in 1..=900 {
                est.extend(samples.by_ref().take(per_second));
                let e = est.estimate();
                if let (Some(by), Some(l), Some(s)) = (e.converged_by, e.lat_deg, e.sigma_deg) {
                    return Some((second as f64, l - lat, s, by));
                }
            }
            None
        });
        let firsts: Vec<_> = res.iter().flatten().collect();
        let mut times: Vec<f64> = firsts.iter().map(|f| f.0).collect();
        times.sort_by(f64::total_cmp);
        let within = firsts.iter().filter(|f| f.1.abs() <= 2.0 * f.2).count() as f64 / runs as f64;
        let _ = writeln!(
            r.md,
            "| {turn_on} °/h | {} / {runs} | {} | {} | {:.1} % | {:.3} | {:.3} |",
            firsts.len(),
            times
                .get(times.len() / 2)
                .map_or("—".into(), |t| format!("{t:.0}")),
            firsts.iter().filter(|f| f.3 == ConvergedBy::Floor).count(),
            100.0 * within,
            rms(&firsts.iter().map(|f| f.1).collect::<Vec<_>>()),
            mean(&firsts.iter().map(|f| f.2).collect::<Vec<_>>()),
        );
        r.check(
            format!("shipped defaults, simulated turn-on {turn_on} °/h: converged within 15 min, error within 2σ in ≥ 93 % ({runs} seeds)"),
            format!("{} converged, {:.1} % within 2σ", firsts.len(), 100.0 * within),
            firsts.len() == runs && within >= 0.93,
        );
    }
    let _ = writeln!(r.md);
}

/// Section (i)'s IMU rate and capture length: 2 h at 1 kHz, as the issue's captures.
const ALLAN_RATE_HZ: f64 = 1000.0;
const ALLAN_DURATION_S: usize = 7200;

/// A still capture of `grade`'s model (white noise and a Gauss–Markov bias instability), as KVH
/// 1750 bytes in `path`.
fn allan_capture(grade: Grade, seed: u64, path: &Path) {
    use std::io::Write as _;
    let settings = KvhSettings {
        rate_hz: ALLAN_RATE_HZ,
        ..KvhSettings::default()
    };
    let scenario = Scenario::still(50.45, 0.0, 0.0, 0.0);
    let mut sim = Simulator::new(ImuSpec::grade(grade), scenario, ALLAN_RATE_HZ, seed);
    let mut out = std::io::BufWriter::new(std::fs::File::create(path).expect("a capture file"));
    let mut bytes = Vec::new();
    for k in 0..ALLAN_DURATION_S as u64 * ALLAN_RATE_HZ as u64 {
        bytes.clear();
        encode_next(&mut sim, &settings, k, &mut bytes);
        out.write_all(&bytes).expect("writing the capture");
    }
    out.flush().expect("writing the capture");
}

/// `gyrolat allan`'s report and `[sensor]` section on a fresh capture of `grade`.
fn allan_of(grade: Grade, seed: u64) -> (gyrolat::cli::allan::AllanReport, String) {
    let dir = std::env::temp_dir().join(format!("gyrolat-eval-allan-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temporary directory");
    let file = dir.join(format!("{}-{seed}.kvh1750", grade.as_str()));
    allan_capture(grade, seed, &file);
    let text = format!(
        "[source]\nkind = \"replay\"\nprotocol = \"kvh1750\"\nfile = \"{}\"\n",
        file.display()
    );
    let config =
        gyrolat::config::Config::parse(&text, Path::new("allan.toml")).expect("a replay config");
    let report = gyrolat::cli::allan::allan(&config, &file, false).expect("gyrolat allan");
    let _ = std::fs::remove_file(&file);
    let toml = gyrolat::cli::allan::sensor_toml(&report);
    (report, toml)
}

/// Section (i): `gyrolat allan` on 2 h captures of the model with known noise, and the
/// `[sensor]` section it writes, fed back to the estimator on fresh runs of the same model.
fn allan_presets(r: &mut Report, runs: usize) {
    let captures = (runs / 20).max(2);
    let _ = writeln!(
        r.md,
        "## (i) `gyrolat allan` on the model's presets\n\n{captures} captures per grade of the \
         still model, 2 h at 1 kHz as KVH 1750 bytes (white noise and a Gauss–Markov bias \
         instability of correlation time {} s), read by `gyrolat allan`'s own code. Each fitted \
         term over the model's (min–max over captures and axes; `–` where the fit did not show \
         the term; a triad's fit is that of its three axes' mean Allan variance, the figure a \
         `[sensor]` key holds), and the `[sensor]` section of the first capture fed back to the estimator \
         (the default 300 s sliding window, no turn-on bias) on {runs} fresh still runs of the \
         same model per grade (random attitudes and sites).\n\n| grade | ARW | VRW | gyro bias \
         instability (shown) | within 30 % | accel bias instability (shown) | within 30 % | \
         the gyro triad's (its `[sensor]` key), within 30 % | the accel triad's | fed back: 2σ \
         coverage at 300 s / 600 s, σ / RMS at 600 s | the model's own datasheet, the same \
         |\n|---|---|---|---|---|---|---|---|---|---|---|",
        gyrolat::sim::BIAS_CORRELATION_S
    );
    for grade in [Grade::Navigation, Grade::Tactical, Grade::Mems] {
        let sheet = grade.datasheet();
        let fits = par_map(captures, |i| allan_of(grade, 7_000 + i as u64));
        let ratio = |v: Option<gyrolat::cli::allan::Fitted>, truth: f64| v.map(|f| f.value / truth);
        let (mut arw, mut vrw, mut gbi, mut abi) = (vec![], vec![], vec![], vec![]);
        let (mut gyro_triad, mut accel_triad) = (vec![], vec![]);
        for (report, _) in &fits {
            gyro_triad.push(ratio(
                report.gyro_triad_fit.bias_instability_deg_h,
                sheet.gyro_bias_instability_deg_h,
            ));
            accel_triad.push(ratio(
                report.accel_triad_fit.bias_instability_m_s2,
                sheet.accel_bias_instability_m_s2,
            ));
            for g in &report.gyro_fit {
                arw.push(ratio(g.arw_deg_rt_h, sheet.gyro_arw_deg_rt_h));
                gbi.push(ratio(
                    g.bias_instability_deg_h,
                    sheet.gyro_bias_instability_deg_h,
                ));
            }
            for a in &report.accel_fit {
                vrw.push(ratio(a.vrw_m_s_rt_h, sheet.accel_vrw_m_s_rt_h));
                abi.push(ratio(
                    a.bias_instability_m_s2,
                    sheet.accel_bias_instability_m_s2,
                ));
            }
        }
        let range = |v: &[Option<f64>]| {
            let shown: Vec<f64> = v.iter().flatten().copied().collect();
            let lo = shown.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = shown.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            if shown.is_empty() {
                format!("– (0/{})", v.len())
            } else {
                format!("{lo:.3}–{hi:.3} ({}/{})", shown.len(), v.len())
            }
        };
        let within = |v: &[Option<f64>], tol: f64| {
            v.iter()
                .filter(|x| x.is_some_and(|x| (x - 1.0).abs() <= tol))
                .count()
        };
        // The first capture's [sensor], fed back.
        let source = format!(
            "[source]\nkind = \"simulator\"\ngrade = \"{}\"\n",
            grade.as_str()
        );
        let config = gyrolat::config::Config::parse(
            &format!("{source}\n{}", fits[0].1),
            Path::new("fed-back.toml"),
        )
        .expect("gyrolat allan's [sensor] section is a valid config");
        let fed_back = still_runs(grade, config.estimator, runs);
        // The same runs with the model's own datasheet: what a perfect fit would give.
        let own = EstimatorConfig {
            window_s: config.estimator.window_s,
            ..EstimatorConfig::for_calibrated_imu().with_datasheet(sheet)
        };
        let truth = still_runs(grade, own, runs);
        let coverage = |res: &[[(f64, f64); 2]], k: usize| {
            res.iter().filter(|a| a[k].0.abs() <= 2.0 * a[k].1).count() as f64 / runs as f64
        };
        let ratio_600 = |res: &[[(f64, f64); 2]]| {
            let errors: Vec<f64> = res.iter().map(|a| a[1].0).collect();
            let sigmas: Vec<f64> = res.iter().map(|a| a[1].1).collect();
            mean(&sigmas) / rms(&errors)
        };
        let n = arw.len();
        let _ = writeln!(
            r.md,
            "| {} | {} | {} | {} | {}/{n} | {} | {}/{n} | {}, {}/{captures} | {}, {}/{captures} | {:.1} % / {:.1} %, {:.2} | {:.1} % / {:.1} %, {:.2} |",
            grade.as_str(),
            range(&arw),
            range(&vrw),
            range(&gbi),
            within(&gbi, 0.3),
            range(&abi),
            within(&abi, 0.3),
            range(&gyro_triad),
            within(&gyro_triad, 0.3),
            range(&accel_triad),
            within(&accel_triad, 0.3),
            100.0 * coverage(&fed_back, 0),
            100.0 * coverage(&fed_back, 1),
            ratio_600(&fed_back),
            100.0 * coverage(&truth, 0),
            100.0 * coverage(&truth, 1),
            ratio_600(&truth),
        );
        r.check(
            format!(
                "allan, {}: random walks within 10 % on every axis ({captures} captures of 2 h)",
                grade.as_str()
            ),
            format!("ARW {}, VRW {}", range(&arw), range(&vrw)),
            within(&arw, 0.1) == n && within(&vrw, 0.1) == n,
        );
        r.check(
            format!(
                "allan, {}: bias instability within 30 % on every axis",
                grade.as_str()
            ),
            format!(
                "gyro {}/{n}, accel {}/{n}",
                within(&gbi, 0.3),
                within(&abi, 0.3)
            ),
            within(&gbi, 0.3) == n && within(&abi, 0.3) == n,
        );
        r.check(
            format!("allan, {}: its [sensor] fed back, 2σ coverage 93–97 % at 300 s and 600 s ({runs} runs)", grade.as_str()),
            format!(
                "{:.1} %, {:.1} % (the model's own datasheet: {:.1} %, {:.1} %)",
                100.0 * coverage(&fed_back, 0),
                100.0 * coverage(&fed_back, 1),
                100.0 * coverage(&truth, 0),
                100.0 * coverage(&truth, 1)
            ),
            (0..2).all(|k| (0.93..=0.97).contains(&coverage(&fed_back, k))),
        );
        let _ = writeln!(
            r.md,
            "\n<details><summary>{}: the [sensor] fed back</summary>\n\n```toml\n{}```\n</details>\n",
            grade.as_str(),
            fits[0].1
        );
    }
    let _ = writeln!(r.md);
}

/// `runs` still sessions of `grade`'s model estimated with `est`: the error and σ at 300 s and
/// at 600 s.
fn still_runs(grade: Grade, est: EstimatorConfig, runs: usize) -> Vec<[(f64, f64); 2]> {
    par_map(runs, |i| {
        let seed = 95_000 + i as u64;
        let (ro, pi, he) = attitude(seed);
        let lat = site_latitude(seed);
        let mut at = [(f64::NAN, f64::NAN); 2];
        session(
            ImuSpec::grade(grade),
            Scenario::still(lat, ro / 3.0, pi / 3.0, he),
            seed,
            est,
            600.0,
            |t, e| {
                let k = if t == 300.0 {
                    0
                } else if t == 600.0 {
                    1
                } else {
                    return;
                };
                if let (Some(l), Some(s)) = (e.lat_deg, e.sigma_deg) {
                    at[k] = (l - lat, s);
                }
            },
        );
        at
    })
}
