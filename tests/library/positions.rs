//! Multi-position estimation (a vehicle that turns between positions): a KVH-class FOG (0.012 °/√h, 0.05 °/h)
//! with a turn-on bias of N(0, 1 °/h) per gyro and N(0, 1 mg) per accelerometer, at 50° in a
//! random attitude, 200 seeds, through the estimator. One position cannot see the bias and σ
//! says so; a turn of 180° cancels the horizontal part, and the known Earth rate the vertical.
//!
//! The bound of two positions 180° apart (METHOD.md §10): each horizontal component of the
//! bias-free Earth rate is the half difference of the two means, of variance
//! `(N²/T + q) / 2` with `N²/T` the white noise of a mean over `T` and `q = (0.664 B)²` the
//! flicker change between windows; the vertical part holds the unobserved bias, so the latitude
//! comes from `h = Ω cos φ`: `σ_φ = √((N²/T + q) / 2) / (Ω sin φ)`. Heading:
//! `√((N²/T + q) / 2) / (Ω cos φ)`. Four positions 90° apart: the same with the mean of four.

use gyrolat::estimator::{Estimate, Estimator, EstimatorConfig};
use gyrolat::physics::{self, EARTH_RATE_RAD_S};
use gyrolat::sim::{Grade, ImuSpec, Scenario, Simulator, Vehicle};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const RATE_HZ: f64 = 20.0;
const LAT: f64 = 50.0;
const DWELL_S: f64 = 300.0;
const TURN_S: f64 = 10.0;
const SEEDS: u64 = 200;

/// A KVH-class daemon's settings: the datasheet figures and the default turn-on biases.
fn config() -> EstimatorConfig {
    EstimatorConfig {
        window_s: 0.0,
        ..EstimatorConfig::default().with_datasheet(Grade::Tactical.datasheet())
    }
}

/// The IMU of `seed`: tactical noise, turn-on biases N(0, 1 °/h) and N(0, 1 mg) per axis.
fn imu(seed: u64) -> ImuSpec {
    ImuSpec::grade(Grade::Tactical).with_turn_on(
        physics::deg_h_to_rad_s(1.0),
        1e-3 * physics::STANDARD_GRAVITY,
        seed,
    )
}

/// A random attitude of `seed`: roll and pitch within ±10°, any heading.
fn attitude(seed: u64) -> (f64, f64, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xa77);
    (
        rng.random_range(-10.0..10.0),
        rng.random_range(-10.0..10.0),
        rng.random_range(0.0..360.0),
    )
}

/// How the vehicle gets from one position to the next.
#[derive(Clone, Copy)]
enum Moves {
    /// Turned in place over `TURN_S`.
    InPlace,
    /// A U-turn driven over 20 s, at up to 2 m/s², with the engine running throughout.
    Driven,
}

/// One run's end.
struct Run {
    e: Estimate,
    heading_error_deg: f64,
    /// Observed bias components: (estimate − truth) / σ.
    bias_z: Vec<f64>,
}

/// Positions at `headings`, `DWELL_S` each.
fn run(headings: &[f64], moves: Moves, seed: u64, c: EstimatorConfig) -> Run {
    let (roll, pitch, heading) = attitude(seed);
    let (turn_s, driven) = match moves {
        Moves::InPlace => (TURN_S, 0.0),
        Moves::Driven => (20.0, 1.2),
    };
    let mut scenario =
        Scenario::still(LAT, roll, pitch, heading).positions(headings, DWELL_S, turn_s, driven);
    if let Moves::Driven = moves {
        scenario.vehicle = Some(Vehicle::VIBRATION);
    }
    let spec = imu(seed);
    let n = headings.len() as f64;
    let seconds = n * DWELL_S + (n - 1.0) * turn_s;
    let mut est = Estimator::new(c);
    let sim = Simulator::new(spec, scenario, RATE_HZ, seed);
    est.extend(sim.take((seconds * RATE_HZ) as usize));
    let e = est.estimate();
    let truth = (heading + headings[headings.len() - 1]).rem_euclid(360.0);
    let heading_error_deg =
        (e.heading_deg.expect("a heading") - truth + 180.0).rem_euclid(360.0) - 180.0;
    let bias_z = (0..3)
        .filter_map(|i| {
            let b = e.gyro_bias_deg_h[i]?;
            let s = e.gyro_bias_sigma_deg_h[i]?;
            Some((b - physics::rad_s_to_deg_h(spec.gyro.bias[i])) / s)
        })
        .collect();
    Run {
        e,
        heading_error_deg,
        bias_z,
    }
}

/// RMS, mean σ and 2σ coverage of the latitude, RMS of the heading, the observed bias
/// components within 3σ (fraction) and how many there were per run.
struct Summary {
    rms: f64,
    mean_sigma: f64,
    coverage: f64,
    heading_rms: f64,
    bias_within_3: f64,
    bias_per_run: f64,
}

fn summary(headings: &[f64], moves: Moves) -> Summary {
    let (mut sq, mut covered, mut sig, mut hsq) = (0.0, 0, 0.0, 0.0);
    let (mut within, mut bias_n) = (0, 0);
    for seed in 0..SEEDS {
        let r = run(headings, moves, seed, config());
        let err = r.e.lat_deg.expect("an estimate") - LAT;
        let s = r.e.sigma_deg.expect("a sigma");
        assert_eq!(r.e.positions as usize, headings.len(), "seed {seed}");
        sq += err * err;
        covered += usize::from(err.abs() <= 2.0 * s);
        sig += s;
        hsq += r.heading_error_deg.powi(2);
        within += r.bias_z.iter().filter(|z| z.abs() <= 3.0).count();
        bias_n += r.bias_z.len();
    }
    let n = SEEDS as f64;
    let s = Summary {
        rms: (sq / n).sqrt(),
        mean_sigma: sig / n,
        coverage: covered as f64 / n,
        heading_rms: (hsq / n).sqrt(),
        bias_within_3: within as f64 / bias_n.max(1) as f64,
        bias_per_run: bias_n as f64 / n,
    };
    eprintln!(
        "{headings:?}: latitude RMS {:.3}° mean σ {:.3}° 2σ coverage {:.3}; heading RMS {:.3}°; \
         bias components {:.1}/run, {:.3} within 3σ",
        s.rms, s.mean_sigma, s.coverage, s.heading_rms, s.bias_per_run, s.bias_within_3
    );
    s
}

/// The bounds of `positions` equally spaced positions, degrees: latitude and heading.
fn bounds(positions: f64) -> (f64, f64) {
    let gyro = ImuSpec::grade(Grade::Tactical).gyro;
    let white = gyro.white.powi(2) / DWELL_S;
    let q = (0.664 * gyro.bias_instability).powi(2);
    // Each horizontal component of W is the mean of the positions' rates turned back.
    let h = ((white + q) / positions).sqrt();
    let lat = LAT.to_radians();
    (
        (h / (EARTH_RATE_RAD_S * lat.sin())).to_degrees(),
        (h / (EARTH_RATE_RAD_S * lat.cos())).to_degrees(),
    )
}

#[test]
fn one_position_says_it_cannot_see_the_bias() {
    let s = summary(&[0.0], Moves::InPlace);
    // 1 °/h over Ω: 3.8°, which σ holds. (200 draws of the bias: the RMS itself is known to
    // about 5 %, the coverage to 1.5 %.)
    assert!(
        (0.9..=0.98).contains(&s.coverage),
        "coverage {}",
        s.coverage
    );
    assert!(
        (s.rms / s.mean_sigma - 1.0).abs() < 0.15,
        "RMS {:.2}° against σ {:.2}°",
        s.rms,
        s.mean_sigma
    );
    assert!(
        s.mean_sigma > 3.5,
        "σ {:.2}° ignores a 1 °/h bias",
        s.mean_sigma
    );
}

#[test]
fn a_turn_of_180_degrees_cancels_the_bias() {
    let s = summary(&[0.0, 180.0], Moves::InPlace);
    let (lat_bound, heading_bound) = bounds(2.0);
    eprintln!("bounds: latitude {lat_bound:.3}°, heading {heading_bound:.3}°");
    assert!(s.rms <= 0.3, "RMS {:.3}°", s.rms);
    assert!(
        s.rms <= 1.2 * lat_bound,
        "RMS {:.3}° over 1.2 × {lat_bound:.3}°",
        s.rms
    );
    assert!(
        s.heading_rms <= 1.2 * heading_bound,
        "heading RMS {:.3}°",
        s.heading_rms
    );
    // The model's Gauss–Markov instability changes less between windows (Allan 0.58 B at
    // 300 s) than the flicker the estimator assumes (0.664 B): σ is some 12 % high here.
    assert!(
        (0.93..=0.995).contains(&s.coverage),
        "coverage {}",
        s.coverage
    );
    assert!(s.bias_per_run >= 1.0, "no bias component observed");
    assert!(
        s.bias_within_3 >= 0.99,
        "bias within 3σ: {}",
        s.bias_within_3
    );
}

#[test]
fn four_positions_90_degrees_apart() {
    let s = summary(&[0.0, 90.0, 180.0, 270.0], Moves::InPlace);
    let (lat_bound, _) = bounds(4.0);
    eprintln!("bound: latitude {lat_bound:.3}°");
    assert!(
        s.rms <= 1.2 * lat_bound,
        "RMS {:.3}° over 1.2 × {lat_bound:.3}°",
        s.rms
    );
    assert!(
        (0.93..=0.995).contains(&s.coverage),
        "coverage {}",
        s.coverage
    );
}

#[test]
fn a_driven_u_turn_is_nearly_as_good_as_one_in_place() {
    let in_place = summary(&[0.0, 180.0], Moves::InPlace);
    let driven = summary(&[0.0, 180.0], Moves::Driven);
    assert!(
        driven.rms <= 1.3 * in_place.rms,
        "driven {:.3}° against {:.3}° in place",
        driven.rms,
        in_place.rms
    );
}

#[test]
fn single_mode_starts_afresh_at_every_move() {
    let c = EstimatorConfig {
        multi_position: false,
        ..config()
    };
    let r = run(&[0.0, 180.0], Moves::InPlace, 1, c);
    assert_eq!(r.e.positions, 1);
    assert_eq!(r.e.advice_turn_deg, None);
    assert!(r.e.sigma_deg.unwrap() > 3.5);
}

#[test]
fn one_position_is_told_to_turn_and_two_are_not() {
    let one = run(&[0.0], Moves::InPlace, 3, config()).e;
    assert_eq!(one.advice_turn_deg, Some(180.0));
    assert!(one.gyro_bias_deg_h.iter().all(Option::is_none));
    let two = run(&[0.0, 180.0], Moves::InPlace, 3, config()).e;
    assert_eq!(two.advice_turn_deg, None, "σ {:?}", two.sigma_deg);
    assert!((two.heading_spread_deg.unwrap() - 180.0).abs() < 1.0);
}

#[test]
fn after_a_turn_the_residual_shows_the_whole_bias_and_in_one_position_only_the_norms() {
    // Level, so that the body z-axis is the vertical (down).
    let spec = imu(7);
    let truth = spec.gyro.bias.map(physics::rad_s_to_deg_h);
    let run_level = |headings: &[f64]| {
        let n = headings.len() as f64;
        let sc = Scenario::still(LAT, 0.0, 0.0, 30.0).positions(headings, DWELL_S, TURN_S, 0.0);
        let mut est = Estimator::new(config());
        let seconds = n * DWELL_S + (n - 1.0) * TURN_S;
        est.extend(Simulator::new(spec, sc, RATE_HZ, 7).take((seconds * RATE_HZ) as usize));
        est.estimate()
    };
    let two = run_level(&[0.0, 180.0]).gyro_residual_deg_h.unwrap();
    for i in 0..3 {
        assert!(
            (two[i] - truth[i]).abs() < 0.15,
            "axis {i}: {two:?} against {truth:?}"
        );
    }
    // One position: what is left is along ω̄ (the norm's excess), far from the bias itself.
    let one = run_level(&[0.0]).gyro_residual_deg_h.unwrap();
    let off: f64 = (0..3)
        .map(|i| (one[i] - truth[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    let bias: f64 = truth.norm();
    assert!(
        off > 0.3 * bias,
        "one position cannot show the horizontal bias: {one:?} {truth:?}"
    );
}

#[test]
fn advice_on_the_demo_s_still_base_changes_at_most_once_a_minute() {
    // The README's demo (config/demo.toml: a navigation IMU on a still base) for 10 minutes,
    // read once a second as the daemon reports: advice that came and went with every second's
    // σ (37 changes in the first 70 reports, before it was held) now changes at most once a
    // minute.
    let config = gyrolat::config::Config::load(std::path::Path::new("config/demo.toml")).unwrap();
    let gyrolat::config::SourceConfig::Simulator(sim) = &config.source else {
        panic!("the demo runs the simulator");
    };
    let [roll, pitch, heading] = sim.attitude_deg;
    let scenario = Scenario::still(sim.latitude_deg, roll, pitch, heading);
    let mut samples = Simulator::new(sim.imu(), scenario, sim.rate_hz, sim.seed);
    let mut est = Estimator::new(config.estimator).with_calibration(config.calibration);
    let per_second = sim.rate_hz as usize;
    let (mut advice, mut changes) = (None, Vec::new());
    for second in 1..=600 {
        est.extend(samples.by_ref().take(per_second));
        let now = est.estimate().advice_turn_deg;
        if now != advice {
            changes.push(second);
            advice = now;
        }
    }
    println!(
        "advice changed {} times in 10 minutes, at {changes:?} s",
        changes.len()
    );
    assert!(changes.len() <= 10, "{changes:?}");
    assert!(changes.windows(2).all(|w| w[1] - w[0] >= 60), "{changes:?}");
}
