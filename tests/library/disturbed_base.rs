//! The estimator on a disturbed base (a parked vehicle), on the IMU model of the held-out
//! record (`Vehicle::REAL_RECORD`, `ImuSpec::real_record`: engine vibration, rocking, tilt steps
//! and settling, a small heading wander; 100 Hz, coarse quanta, a 0.03 °/h gyro bias).
//!
//! The base turns during the window, so the plain mean gyro vector carries its net turn. The
//! gyro-wander test of the sway correction never fires on such data (the vibration hides the
//! wander); the accelerometers' tilt does, and the correction brings the latitude to what the
//! sensors' bias allows.

use gyrolat::estimator::{Estimate, Estimator, EstimatorConfig, Status};
use gyrolat::physics::{self, Datasheet};
use gyrolat::sim::{ImuSpec, Scenario, Simulator, Vehicle};

const RATE_HZ: f64 = 100.0;

/// `[sensor]` for a laser gyro, as a user of the record would set it.
fn config() -> EstimatorConfig {
    EstimatorConfig {
        window_s: 0.0,
        // The record's own turn-on bias, per axis.
        gyro_turn_on_bias: physics::deg_h_to_rad_s(0.03),
        ..EstimatorConfig::default().with_datasheet(Datasheet {
            gyro_arw_deg_rt_h: 0.002,
            gyro_bias_instability_deg_h: 0.003,
            accel_vrw_m_s_rt_h: 0.01,
            accel_bias_instability_m_s2: 0.0002,
        })
    }
}

/// A latitude in either hemisphere and a heading, from the seed.
fn site(seed: u64) -> (f64, f64) {
    let lat = if seed.is_multiple_of(2) { 50.0 } else { -35.0 } + (seed as f64 * 0.37) % 10.0;
    (lat, (seed as f64 * 47.0) % 360.0)
}

/// `seconds` of the vehicle `vehicle` (None: still) through the estimator: the estimate, and
/// whether the status was ever `moving`.
fn run(vehicle: Option<Vehicle>, seed: u64, seconds: f64) -> (Estimate, f64, bool) {
    let (lat, heading) = site(seed);
    let mut scenario = Scenario::vehicle(lat, 1.0, -0.5, heading);
    scenario.vehicle = vehicle;
    let mut est = Estimator::new(config());
    let mut moving = false;
    let n = (seconds * RATE_HZ) as usize;
    let sim = Simulator::new(ImuSpec::real_record(seed), scenario, RATE_HZ, seed);
    for (i, s) in sim.take(n).enumerate() {
        est.extend([s]);
        if i % 10 == 0 {
            moving |= est.status() == Status::Moving;
        }
    }
    (est.estimate(), lat, moving)
}

#[test]
fn a_settling_vibrating_vehicle_is_corrected_and_sigma_covers_the_error() {
    // Uncorrected (the gyro-wander test alone), these runs are 1.3° RMS off; corrected 0.15°
    // (the record's own figures: 0.48° and, by a plain endpoint correction, 0.18°).
    let seeds = 0..8;
    let mut sq = 0.0;
    for seed in seeds.clone() {
        let (e, lat, moving) = run(Some(Vehicle::REAL_RECORD), seed, 300.0);
        assert!(
            !moving,
            "seed {seed}: vibration or settling taken for motion"
        );
        assert!(e.sway, "seed {seed}: the base's turn not corrected: {e:?}");
        let (err, sigma) = (e.lat_deg.unwrap() - lat, e.sigma_deg.unwrap());
        assert!(err.abs() <= 3.0 * sigma, "seed {seed}: {err} vs σ {sigma}");
        assert!(sigma < 0.6, "seed {seed}: σ {sigma} says little");
        let rate = e.earth_rate_deg_h.unwrap();
        assert!((rate - 15.041).abs() < 0.3, "seed {seed}: |ω| {rate} °/h");
        // Heading from the same corrected rate: within 1° (the record's acceptance).
        let heading = site(seed).1;
        let dh = (e.heading_deg.unwrap() - heading + 540.0) % 360.0 - 180.0;
        let heading_sigma = e.heading_sigma_deg.unwrap();
        assert!(
            dh.abs() < 1.0,
            "seed {seed}: heading off by {dh}° (σ {heading_sigma})"
        );
        assert!(
            dh.abs() <= 3.0 * heading_sigma,
            "seed {seed}: {dh}° vs σ {heading_sigma}"
        );
        sq += err * err;
    }
    let rms = (sq / seeds.count() as f64).sqrt();
    assert!(rms < 0.3, "rms {rms}°");
}

#[test]
fn vibration_alone_costs_nothing_and_is_no_motion() {
    // The same sensor noise with and without the engine (each part of the model has its own
    // random stream): the errors must match within 5 %, and vibration is never `moving`.
    let (mut still, mut shaken) = (0.0, 0.0);
    for seed in 0..6 {
        let (a, lat, _) = run(None, seed, 300.0);
        let (b, _, moving) = run(Some(Vehicle::VIBRATION), seed, 300.0);
        assert!(!moving, "seed {seed}: vibration taken for motion");
        assert!(!b.sway, "seed {seed}: vibration taken for a tilting base");
        still += (a.lat_deg.unwrap() - lat).powi(2);
        shaken += (b.lat_deg.unwrap() - lat).powi(2);
    }
    let ratio = (shaken / still).sqrt();
    assert!(ratio <= 1.05, "vibration: rms {ratio} × still");
}
