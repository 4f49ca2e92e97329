//! Section (h): the shipped `config/gyrolatd.toml` with only `[source]` changed to the
//! simulator: when the first `converged` comes on a still base, and whether σ then covers the
//! error.

use crate::common::{FirstConverged, Firsts, Report, attitude, par_map, site_latitude};
use gyrolat::estimator::Estimator;
use gyrolat::physics;
use gyrolat::sim::{Scenario, Simulator};
use std::fmt::Write as _;
use std::path::Path;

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
pub(crate) fn shipped_defaults(r: &mut Report, runs: usize) {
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
        let res: Vec<Option<FirstConverged>> =
            par_map(runs, |i| shipped_run(90_000 + i as u64, turn_on));
        let firsts: Vec<FirstConverged> = res.iter().flatten().copied().collect();
        let f = Firsts::of(&firsts);
        let within = f.within_2_sigma as f64 / runs as f64;
        let _ = writeln!(
            r.md,
            "| {turn_on} °/h | {} / {runs} | {} | {} | {:.1} % | {:.3} | {:.3} |",
            f.count,
            f.median_s,
            f.by_floor,
            100.0 * within,
            f.rms_deg,
            f.mean_sigma_deg,
        );
        r.check(
            format!("shipped defaults, simulated turn-on {turn_on} °/h: converged within 15 min, error within 2σ in ≥ 93 % ({runs} seeds)"),
            format!("{} converged, {:.1} % within 2σ", f.count, 100.0 * within),
            f.count == runs && within >= 0.93,
        );
    }
    let _ = writeln!(r.md);
}

/// One seed of section (h) with a simulated turn-on bias of `turn_on` °/h: the daemon's config
/// layer, calibration and estimator, up to 15 minutes, and its first `converged`, if any.
fn shipped_run(seed: u64, turn_on: f64) -> Option<FirstConverged> {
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
}
