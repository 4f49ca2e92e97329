//! σ against the error on a disturbed base: `cargo run --release --example vehicle_sigma --
//! KIND [SEEDS]` prints, for windows of 300 s and 600 s since the reset, the RMS latitude error,
//! the mean σ, their ratio and the 2σ coverage over SEEDS runs (default 40) of the IMU model at
//! 100 Hz, both hemispheres, roll and pitch within ±5°, any heading (`V=1` prints each run).
//!
//! KIND: `vehicle` (`Vehicle::REAL_RECORD` with `ImuSpec::real_record` and a laser gyro's
//! `[sensor]` with its 0.03 °/h turn-on bias), `vehicle-tactical` (the same base, a tactical
//! IMU), `yaw` (the heading wander alone), `sway` (wind, white-noise navigation IMU), `still`.

use gyrolat::estimator::{Estimator, EstimatorConfig};
use gyrolat::physics;
use gyrolat::sim::{Grade, ImuSpec, Scenario, Simulator, Sway, Vehicle};

const RATE_HZ: f64 = 100.0;

/// The grade's datasheet figures as `[sensor]`, with a gyro turn-on bias of `turn_on` °/h.
fn config(grade: Grade, turn_on: f64) -> EstimatorConfig {
    let [arw, bi, vrw, abi] = grade.figures();
    EstimatorConfig {
        window_s: 0.0,
        gyro_arw: physics::arw_deg_rt_h_to_rad_rt_s(arw),
        accel_vrw: physics::vrw_m_s_rt_h_to_m_s_rt_s(vrw),
        gyro_bias_instability: physics::deg_h_to_rad_s(bi),
        accel_bias_instability: abi,
        gyro_turn_on_bias: physics::deg_h_to_rad_s(turn_on),
        accel_turn_on_bias: 0.0,
        ..EstimatorConfig::default()
    }
}

/// The IMU, its `[sensor]` and the scenario of a run.
fn setup(kind: &str, seed: u64, site: Scenario) -> (ImuSpec, EstimatorConfig, Scenario) {
    let vehicle = |v: Vehicle| Scenario {
        vehicle: Some(v),
        ..site.clone()
    };
    let yaw_only = Vehicle {
        yaw_wander: Vehicle::REAL_RECORD.yaw_wander,
        ..Vehicle::NONE
    };
    match kind {
        "vehicle" => (
            ImuSpec::real_record(seed),
            config(Grade::Navigation, 0.03),
            vehicle(Vehicle::REAL_RECORD),
        ),
        "vehicle-tactical" => (
            ImuSpec::grade(Grade::Tactical),
            config(Grade::Tactical, 0.0),
            vehicle(Vehicle::REAL_RECORD),
        ),
        "yaw" => (
            ImuSpec::grade(Grade::Navigation),
            config(Grade::Navigation, 0.0),
            vehicle(yaw_only),
        ),
        "sway" => (
            ImuSpec::white_only(Grade::Navigation),
            EstimatorConfig {
                gyro_bias_instability: 0.0,
                accel_bias_instability: 0.0,
                ..config(Grade::Navigation, 0.0)
            },
            Scenario {
                sway: Some(Sway::WIND),
                ..site.clone()
            },
        ),
        "still-tactical" => (
            ImuSpec::grade(Grade::Tactical),
            config(Grade::Tactical, 0.0),
            site.clone(),
        ),
        "yaw-tactical" => (
            ImuSpec::grade(Grade::Tactical),
            config(Grade::Tactical, 0.0),
            vehicle(yaw_only),
        ),
        "still" => (
            ImuSpec::grade(Grade::Navigation),
            config(Grade::Navigation, 0.0),
            site.clone(),
        ),
        _ => panic!("unknown kind {kind:?}: vehicle, vehicle-tactical, yaw, sway, still"),
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let kind = args.get(1).map_or("vehicle", String::as_str);
    let seeds: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(40);
    let verbose = std::env::var_os("V").is_some();
    let times: Vec<f64> = std::env::var("T").map_or(vec![300.0, 600.0], |t| {
        t.split(',').filter_map(|x| x.parse().ok()).collect()
    });
    for seconds in times {
        let (mut sq, mut sigma_sum, mut covered, mut sway) = (0.0, 0.0, 0, 0);
        for seed in 0..seeds {
            let lat =
                if seed.is_multiple_of(2) { 50.0 } else { -35.0 } + (seed as f64 * 0.37) % 10.0;
            let heading = (seed as f64 * 47.0) % 360.0;
            let roll = (seed as f64 * 1.7) % 10.0 - 5.0;
            let pitch = (seed as f64 * 2.3) % 10.0 - 5.0;
            let site = Scenario::still(lat, roll, pitch, heading);
            let (spec, cfg, scenario) = setup(kind, seed, site);
            let mut est = Estimator::new(cfg);
            let sim = Simulator::new(spec, scenario, RATE_HZ, seed);
            for s in sim.take((seconds * RATE_HZ) as usize) {
                est.push(&s);
            }
            let e = est.estimate();
            let (err, sigma) = (e.lat_deg.unwrap() - lat, e.sigma_deg.unwrap());
            if verbose {
                println!(
                    "  seed {seed}: error {err:+.4}° σ {sigma:.4}° sway {}",
                    e.sway
                );
            }
            sq += err * err;
            sigma_sum += sigma;
            covered += usize::from(err.abs() <= 2.0 * sigma);
            sway += usize::from(e.sway);
        }
        let n = seeds as f64;
        let (rms, mean_sigma) = ((sq / n).sqrt(), sigma_sum / n);
        println!(
            "{kind}, T = {seconds} s: RMS {rms:.4}°, mean σ {mean_sigma:.4}°, σ/RMS {:.2}, \
             2σ coverage {:.1} %, sway-corrected {sway}/{seeds}",
            mean_sigma / rms,
            100.0 * covered as f64 / n
        );
    }
}
