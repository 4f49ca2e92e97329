//! Section (i): `gyrolat allan` on 2 h captures of the model with known noise, and the
//! `[sensor]` section it writes, fed back to the estimator on fresh runs of the same model.

use crate::common::{Report, attitude, encode_next, mean, par_map, rms, session, site_latitude};
use gyrolat::cli::tools::{AllanReport, Fitted};
use gyrolat::estimator::EstimatorConfig;
use gyrolat::frame::kvh::KvhSettings;
use gyrolat::sim::{Grade, ImuSpec, Scenario, Simulator};
use std::fmt::Write as _;
use std::path::Path;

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
fn allan_of(grade: Grade, seed: u64) -> (AllanReport, String) {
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
    let report = gyrolat::cli::tools::allan(&config, &file, false).expect("gyrolat allan");
    let _ = std::fs::remove_file(&file);
    let toml = gyrolat::cli::tools::sensor_toml(&report);
    (report, toml)
}

/// Section (i): `gyrolat allan` on 2 h captures of the model with known noise, and the
/// `[sensor]` section it writes, fed back to the estimator on fresh runs of the same model.
pub(crate) fn allan_presets(r: &mut Report, runs: usize) {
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
        ImuSpec::grade(Grade::Navigation).gyro.bias_correlation_s
    );
    for grade in [Grade::Navigation, Grade::Tactical, Grade::Mems] {
        allan_grade(r, grade, captures, runs);
    }
    let _ = writeln!(r.md);
}

/// Section (i)'s row, checks and fed-back `[sensor]` of one grade.
fn allan_grade(r: &mut Report, grade: Grade, captures: usize, runs: usize) {
    let fits = par_map(captures, |i| allan_of(grade, 7_000 + i as u64));
    let Ratios {
        arw,
        vrw,
        gbi,
        abi,
        gyro_triad,
        accel_triad,
    } = Ratios::of(grade, &fits);
    let (fed_back, truth) = fed_back(grade, &fits[0].1, runs);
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

/// A still run's (error, σ) at 300 s and at 600 s, degrees.
type Still = [(f64, f64); 2];

/// Each fitted term over the model's, per capture (the triads) or per capture and axis; `None`
/// where the fit did not show the term.
struct Ratios {
    arw: Vec<Option<f64>>,
    vrw: Vec<Option<f64>>,
    /// The gyros' bias instability.
    gbi: Vec<Option<f64>>,
    /// The accelerometers' bias instability.
    abi: Vec<Option<f64>>,
    gyro_triad: Vec<Option<f64>>,
    accel_triad: Vec<Option<f64>>,
}

impl Ratios {
    /// The ratios of `grade`'s fits against its datasheet.
    fn of(grade: Grade, fits: &[(AllanReport, String)]) -> Ratios {
        let sheet = grade.datasheet();
        let ratio = |v: Option<Fitted>, truth: f64| v.map(|f| f.value / truth);
        let (mut arw, mut vrw, mut gbi, mut abi) = (vec![], vec![], vec![], vec![]);
        let (mut gyro_triad, mut accel_triad) = (vec![], vec![]);
        for (report, _) in fits {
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
        Ratios {
            arw,
            vrw,
            gbi,
            abi,
            gyro_triad,
            accel_triad,
        }
    }
}

/// The min–max of the ratios shown, and how many of them were.
fn range(v: &[Option<f64>]) -> String {
    let shown: Vec<f64> = v.iter().flatten().copied().collect();
    let lo = shown.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = shown.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if shown.is_empty() {
        format!("– (0/{})", v.len())
    } else {
        format!("{lo:.3}–{hi:.3} ({}/{})", shown.len(), v.len())
    }
}

/// How many of the ratios are within `tol` of 1.
fn within(v: &[Option<f64>], tol: f64) -> usize {
    v.iter()
        .filter(|x| x.is_some_and(|x| (x - 1.0).abs() <= tol))
        .count()
}

/// The still runs of `grade` with `sensor` (`gyrolat allan`'s `[sensor]` section) fed back,
/// and the same runs with the model's own datasheet: what a perfect fit would give.
fn fed_back(grade: Grade, sensor: &str, runs: usize) -> (Vec<Still>, Vec<Still>) {
    let source = format!(
        "[source]\nkind = \"simulator\"\ngrade = \"{}\"\n",
        grade.as_str()
    );
    let config =
        gyrolat::config::Config::parse(&format!("{source}\n{sensor}"), Path::new("fed-back.toml"))
            .expect("gyrolat allan's [sensor] section is a valid config");
    let fed_back = still_runs(grade, config.estimator, runs);
    let own = EstimatorConfig {
        window_s: config.estimator.window_s,
        ..EstimatorConfig::for_calibrated_imu().with_datasheet(grade.datasheet())
    };
    (fed_back, still_runs(grade, own, runs))
}

/// The fraction of `res` (error, σ at 300 s and at 600 s) whose `k`-th error is within 2σ.
fn coverage(res: &[Still], k: usize) -> f64 {
    res.iter().filter(|a| a[k].0.abs() <= 2.0 * a[k].1).count() as f64 / res.len() as f64
}

/// Mean σ over RMS error at 600 s of `res`.
fn ratio_600(res: &[Still]) -> f64 {
    let errors: Vec<f64> = res.iter().map(|a| a[1].0).collect();
    let sigmas: Vec<f64> = res.iter().map(|a| a[1].1).collect();
    mean(&sigmas) / rms(&errors)
}

/// `runs` still sessions of `grade`'s model estimated with `est`: the error and σ at 300 s and
/// at 600 s.
fn still_runs(grade: Grade, est: EstimatorConfig, runs: usize) -> Vec<Still> {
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
