use super::*;
use crate::physics::{EARTH_RATE_RAD_S, normal_gravity};
use crate::sim::{Grade, ImuSpec, Scenario, Simulator, Turn};

fn config() -> EstimatorConfig {
    EstimatorConfig {
        window_s: 0.0,
        ..EstimatorConfig::default()
    }
    .without_floors()
}

/// The default config with a grade's datasheet figures as the floors.
fn with_floors_of(grade: Grade) -> EstimatorConfig {
    EstimatorConfig::for_calibrated_imu().with_datasheet(grade.datasheet())
}

/// Runs a simulated IMU for `duration_s` and returns the final estimate.
fn run(
    spec: ImuSpec,
    scenario: Scenario,
    rate_hz: f64,
    seed: u64,
    config: EstimatorConfig,
    duration_s: f64,
) -> Estimate {
    let mut est = Estimator::new(config);
    let n = (duration_s * rate_hz).round() as usize;
    for s in Simulator::new(spec, scenario, rate_hz, seed).take(n) {
        est.push(&s);
    }
    est.estimate()
}

/// A random attitude from a seed, so that each run sees the IMU differently mounted.
fn attitude(seed: u64) -> (f64, f64, f64) {
    let x = (seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 11) as f64 / (1u64 << 53) as f64;
    let y = (seed.wrapping_mul(0xC2B2_AE3D_27D4_EB4F) >> 11) as f64 / (1u64 << 53) as f64;
    let z = (seed.wrapping_mul(0x1656_67B1_9E37_79F9) >> 11) as f64 / (1u64 << 53) as f64;
    (x * 360.0 - 180.0, y * 160.0 - 80.0, z * 360.0)
}

#[test]
fn white_noise_attains_the_bound_and_sigma_is_honest() {
    // 1000 seeded runs of 100 s at 10 Hz, tactical white noise only, random attitude.
    let grade = Grade::Tactical;
    let spec = ImuSpec::white_only(grade);
    let (lat, t, rate, runs) = (40.0, 100.0, 10.0, 1000);
    let mut sq = 0.0;
    let mut covered = 0;
    for seed in 0..runs {
        let (r, p, h) = attitude(seed);
        let e = run(spec, Scenario::still(lat, r, p, h), rate, seed, config(), t);
        let err = e.lat_deg.unwrap() - lat;
        sq += err * err;
        if err.abs() <= 2.0 * e.sigma_deg.unwrap() {
            covered += 1;
        }
        assert!(!e.sway, "seed {seed}: sway seen in still data");
    }
    let rms = (sq / runs as f64).sqrt();
    let g = normal_gravity(lat.to_radians(), 0.0);
    let bound = ((spec.gyro.white / EARTH_RATE_RAD_S).powi(2) / t
        + (spec.accel.white / g).powi(2) / t)
        .sqrt()
        .to_degrees();
    eprintln!(
        "rms/bound {} coverage {}",
        rms / bound,
        covered as f64 / runs as f64
    );
    assert!((rms / bound - 1.0).abs() < 0.10, "rms {rms} bound {bound}");
    let coverage = covered as f64 / runs as f64;
    assert!((0.90..=0.98).contains(&coverage), "coverage {coverage}");
}

#[test]
fn constant_biases_shift_the_latitude_as_the_error_model_says() {
    let lat = 50.0f64;
    let (r, p, h) = (5.0, -3.0, 70.0);
    let scenario = Scenario::still(lat, r, p, h);
    let ideal =
        Simulator::new(ImuSpec::grade(Grade::Ideal), scenario.clone(), 10.0, 1).next_sample();
    let truth = crate::physics::solve(&ideal.gyro, &ideal.accel).unwrap();

    // Gyro: 0.05 °/h along each body axis in turn; the shift is b⊥ / Ω.
    for axis in 0..3 {
        let mut spec = ImuSpec::grade(Grade::Ideal);
        spec.gyro.bias[axis] = crate::physics::deg_h_to_rad_s(0.05);
        let e = run(spec, scenario.clone(), 10.0, 1, config(), 20.0);
        let want = truth.gyro_sensitive_axis().dot(&spec.gyro.bias) / EARTH_RATE_RAD_S;
        let got = (e.lat_deg.unwrap() - lat).to_radians();
        assert!(
            (got / want - 1.0).abs() < 0.02,
            "axis {axis}: {got} vs {want}"
        );
    }
    // Accelerometer: 1 mg along body north shifts by b_N / g; along east or up, by nothing.
    let g = truth.gravity;
    let east = truth.up.cross(&truth.north) * -1.0;
    for (dir, shifts) in [(truth.north, true), (east, false), (truth.up, false)] {
        let mut spec = ImuSpec::grade(Grade::Ideal);
        spec.accel.bias = dir * 0.0098;
        let e = run(spec, scenario.clone(), 10.0, 1, config(), 20.0);
        let got = (e.lat_deg.unwrap() - lat).to_radians();
        if shifts {
            assert!((got / (0.0098 / g) - 1.0).abs() < 0.02, "{got}");
        } else {
            // Second order only: a hundredth of the north shift.
            assert!(got.abs() < 0.01 * 0.0098 / g, "{got}");
        }
    }
}

#[test]
fn a_turn_drops_the_window_and_averaging_restarts_after_settling() {
    let lat = 35.0;
    let mut scenario = Scenario::still(lat, 1.0, 2.0, 40.0);
    let (turn_start, turn_s) = (100.0, 3.0);
    scenario.turns.push(Turn {
        start_s: turn_start,
        duration_s: turn_s,
        delta_deg: 30.0,
        driven_m_s2: 0.0,
    });
    let cfg = EstimatorConfig {
        window_s: 300.0,
        ..EstimatorConfig::default()
    }
    .without_floors();
    let rate = 100.0;
    let mut est = Estimator::new(cfg);
    let mut history = Vec::new();
    for s in Simulator::new(ImuSpec::white_only(Grade::Navigation), scenario, rate, 5)
        .take((250.0 * rate) as usize)
    {
        est.push(&s);
        history.push((s.time_s, est.estimate()));
    }
    let at = |t: f64| history.iter().find(|(time, _)| *time >= t).unwrap().1;
    assert_eq!(at(turn_start - 1.0).status, Status::Converged);
    assert!(at(turn_start - 1.0).window_s > 90.0);
    // Moving within half a second of the start, through the turn and the settle time.
    let first_moving = history
        .iter()
        .find(|(_, e)| e.status == Status::Moving)
        .unwrap()
        .0;
    assert!(
        first_moving > turn_start && first_moving < turn_start + 0.5,
        "{first_moving}"
    );
    let turn_end = turn_start + turn_s;
    for (t, e) in &history {
        if *t > first_moving && *t < turn_end + cfg.settle_s - 0.5 {
            assert_eq!(e.status, Status::Moving, "at {t}");
            assert_eq!(e.lat_deg, None);
        }
    }
    // Averaging restarts from nothing once still for settle_s.
    let restart = history
        .iter()
        .find(|(t, e)| *t > first_moving && e.status == Status::Converging)
        .unwrap();
    assert!(
        restart.0 >= turn_end + cfg.settle_s - 0.5 && restart.0 < turn_end + cfg.settle_s + 1.0,
        "{}",
        restart.0
    );
    assert!(restart.1.window_s < 1.0);
    // No converged fix until min_duration_s of data after the restart; then a right one.
    let reconverged = history
        .iter()
        .find(|(t, e)| *t > first_moving && e.status == Status::Converged)
        .unwrap();
    assert!(
        reconverged.0 >= restart.0 + cfg.min_duration_s,
        "{}",
        reconverged.0
    );
    let last = history.last().unwrap().1;
    assert_eq!(last.status, Status::Converged);
    assert!((last.lat_deg.unwrap() - lat).abs() < 3.0 * last.sigma_deg.unwrap());
    assert!(
        (last.heading_deg.unwrap() - 70.0).abs() < 1.0,
        "{:?}",
        last.heading_deg
    );
}

#[test]
fn memory_is_bounded_by_blocks_not_samples() {
    // 600 s window, 1 s blocks, 5 kHz for 20 simulated minutes: 6 M samples.
    let cfg = EstimatorConfig {
        window_s: 600.0,
        block_s: 1.0,
        ..EstimatorConfig::default()
    };
    let mut est = Estimator::new(cfg);
    let capacity = est.blocks_capacity();
    assert!(capacity <= 610, "{capacity}");
    let sim = Simulator::new(
        ImuSpec::grade(Grade::Ideal),
        Scenario::still(45.0, 0.0, 0.0, 0.0),
        5000.0,
        1,
    );
    let mut max_held = 0;
    for s in sim.take(5000 * 1200) {
        est.push(&s);
        max_held = max_held.max(est.blocks_held());
    }
    assert!(max_held <= 601, "{max_held}");
    assert_eq!(est.blocks_capacity(), capacity, "the block store grew");
    let e = est.estimate();
    assert!((e.window_s - 600.0).abs() < 1.0, "{}", e.window_s);
    assert_eq!(e.samples, 600 * 5000);
    assert!((e.lat_deg.unwrap() - 45.0).abs() < 1e-9);
    // Estimator itself is a fixed-size value: its size does not depend on the stream.
    assert!(std::mem::size_of::<Estimator>() < 4096);
}

#[test]
fn a_gyro_scale_error_fails_the_earth_rate_check() {
    let mut spec = ImuSpec::white_only(Grade::Navigation);
    spec.gyro.matrix *= 1.1;
    let e = run(
        spec,
        Scenario::still(45.0, 0.0, 0.0, 0.0),
        10.0,
        1,
        config(),
        60.0,
    );
    assert_eq!(e.status, Status::Fault);
    assert!(e.faults.contains(Fault::EarthRate));
    assert!(!e.faults.contains(Fault::Gravity));
    // The atan2 form is immune to a common scale error; the number is still right.
    assert!((e.lat_deg.unwrap() - 45.0).abs() < 0.5);
}

#[test]
fn accelerations_in_g_read_as_m_s2_fail_the_gravity_check() {
    let mut spec = ImuSpec::white_only(Grade::Navigation);
    spec.accel.matrix /= crate::physics::STANDARD_GRAVITY;
    let e = run(
        spec,
        Scenario::still(45.0, 0.0, 0.0, 0.0),
        10.0,
        1,
        config(),
        60.0,
    );
    assert_eq!(e.status, Status::Fault);
    assert!(e.faults.contains(Fault::Gravity));
    assert!(!e.faults.contains(Fault::EarthRate));
}

#[test]
fn status_from_no_data_to_converged_and_reset() {
    let cfg = EstimatorConfig {
        window_s: 300.0,
        ..with_floors_of(Grade::Navigation)
    };
    let mut est = Estimator::new(cfg);
    assert_eq!(est.status(), Status::NoData);
    let mut sim = Simulator::new(
        ImuSpec::grade(Grade::Navigation),
        Scenario::still(50.45, 0.0, 0.0, 0.0),
        100.0,
        2,
    );
    est.push(&sim.next_sample());
    assert_eq!(est.status(), Status::Converging);
    assert_eq!(est.estimate().lat_deg, None);
    let mut etas = Vec::new();
    for k in 0..6000 {
        est.push(&sim.next_sample());
        if k % 500 == 499 && est.status() == Status::Converging {
            etas.push(est.estimate().eta_s.unwrap());
        }
    }
    assert_eq!(est.status(), Status::Converged);
    assert_eq!(est.estimate().eta_s, Some(0.0));
    // ETA counts down while converging.
    assert!(etas.windows(2).all(|w| w[1] < w[0]), "{etas:?}");
    est.reset();
    assert_eq!(est.status(), Status::NoData);
    assert_eq!(est.estimate().lat_deg, None);
    est.push(&sim.next_sample());
    assert_eq!(est.status(), Status::Converging);
}

#[test]
fn a_closed_or_silent_source_has_no_data_and_an_open_one_its_estimate() {
    let mut est = Estimator::new(config());
    let sim = Simulator::new(
        ImuSpec::grade(Grade::Navigation),
        Scenario::still(50.45, 0.0, 0.0, 0.0),
        100.0,
        3,
    );
    est.extend(sim.take(6000));
    let averaged = est.estimate();
    assert_eq!(averaged.status, Status::Converged);
    est.set_source(SourceState::Closed);
    assert_eq!(est.estimate(), Estimate::EMPTY);
    est.set_source(SourceState::Silent);
    let e = est.estimate();
    assert_eq!(e.status, Status::NoData);
    assert_eq!(e.lat_deg, None);
    assert!(e.faults.contains(Fault::Stale));
    // Told again that it is open (a replay that has ended, say): the estimate stands.
    est.set_source(SourceState::Open);
    assert_eq!(est.estimate(), averaged);
}

#[test]
fn bias_floor_can_make_the_target_unreachable() {
    // The tactical datasheet floor (0.05 °/h → 0.19°) is above a 0.1° target: no ETA, and not
    // converged while the data's noise still counts (400 s: σ 0.23°, 1.2 × the floor).
    let cfg = EstimatorConfig {
        window_s: 0.0,
        ..EstimatorConfig::default().calibrated()
    };
    let e = run(
        ImuSpec::grade(Grade::Tactical),
        Scenario::still(45.0, 0.0, 0.0, 0.0),
        10.0,
        1,
        cfg,
        400.0,
    );
    assert_eq!(e.status, Status::Converging);
    assert_eq!(e.eta_s, None);
    assert!(e.sigma_deg.unwrap() >= 0.19);
    assert!(e.sigma_deg.unwrap() > 1.05 * e.sigma_floor_deg.unwrap());
}

#[test]
fn at_the_floor_it_converges_by_the_floor_and_says_so() {
    // The default `[sensor]` (a KVH-class FOG with a 1 °/h turn-on bias, a 300 s window): in
    // one position nothing observes the bias, σ is its 3.8° within seconds, and once the
    // window is full waiting cannot lower it. "Stop waiting": converged, by the floor, with
    // the advice to turn.
    let e = run(
        ImuSpec::grade(Grade::Navigation),
        Scenario::still(45.0, 3.0, -2.0, 30.0),
        100.0,
        1,
        EstimatorConfig::default(),
        300.0,
    );
    assert_eq!(e.status, Status::Converged);
    assert_eq!(e.converged_by, Some(ConvergedBy::Floor));
    let (sigma, floor) = (e.sigma_deg.unwrap(), e.sigma_floor_deg.unwrap());
    assert!(
        sigma <= 1.05 * floor && floor > 3.0,
        "σ {sigma} floor {floor}"
    );
    assert_eq!(e.advice_turn_deg, Some(180.0));
    assert_eq!(e.eta_s, Some(0.0));
    // A target over σ (0.31° here, the tactical floors without the turn-on bias) converges by
    // the target, and says so.
    let e = run(
        ImuSpec::grade(Grade::Navigation),
        Scenario::still(45.0, 3.0, -2.0, 30.0),
        100.0,
        1,
        EstimatorConfig {
            target_sigma: 0.5_f64.to_radians(),
            ..EstimatorConfig::default().calibrated()
        },
        120.0,
    );
    assert_eq!(e.converged_by, Some(ConvergedBy::Target), "{e:?}");
}

#[test]
fn two_minutes_of_an_uncalibrated_gyro_are_not_converged_by_the_floor() {
    // An uncalibrated FOG (2.5 °/h of turn-on bias, over the default prior of 1 °/h), 500 Hz,
    // two minutes, the default `[sensor]`: σ is the turn-on bias's (within 1 % of the floor),
    // but the averaging still has its noise and bias instability to take down, so the
    // status stays `converging`, advising a turn (which would more than halve σ).
    for (seed, window_s) in [(2, 300.0), (5, 0.0)] {
        let spec = ImuSpec::grade(Grade::Navigation).with_turn_on(
            crate::physics::deg_h_to_rad_s(2.5),
            0.0098,
            seed,
        );
        let e = run(
            spec,
            Scenario::still(24.7, 1.0, -2.0, 40.0 * seed as f64),
            500.0,
            seed,
            EstimatorConfig {
                window_s,
                ..EstimatorConfig::default()
            },
            120.0,
        );
        let (sigma, floor) = (e.sigma_deg.unwrap(), e.sigma_floor_deg.unwrap());
        assert!(
            sigma <= 1.01 * floor && floor > 2.0,
            "σ {sigma} floor {floor}"
        );
        assert_eq!(e.status, Status::Converging, "{e:?}");
        assert_eq!(e.converged_by, None);
        assert!(e.advice_turn_deg.is_some(), "{e:?}");
        assert!(e.advice_sigma_deg.unwrap() < 0.5 * sigma, "{e:?}");
    }
}

#[test]
fn invalid_samples_raise_sensor_status_and_are_not_averaged() {
    let mut est = Estimator::new(config());
    let mut sim = Simulator::new(
        ImuSpec::grade(Grade::Ideal),
        Scenario::still(20.0, 0.0, 0.0, 0.0),
        100.0,
        1,
    );
    for _ in 0..4000 {
        est.push(&sim.next_sample());
    }
    assert_eq!(est.status(), Status::Converged);
    let mut bad = sim.next_sample();
    bad.status.set_gyro_valid(1, false);
    bad.gyro *= 1000.0;
    est.push(&bad);
    assert_eq!(est.status(), Status::Fault);
    assert!(est.estimate().faults.contains(Fault::SensorStatus));
    // A second of good data clears it; the bad sample never reached the mean.
    for _ in 0..150 {
        est.push(&sim.next_sample());
    }
    assert_eq!(est.status(), Status::Converged);
    assert!((est.estimate().lat_deg.unwrap() - 20.0).abs() < 1e-9);
    est.push_self_test(false);
    assert_eq!(est.status(), Status::Fault);
    est.push_self_test(true);
    assert_eq!(est.status(), Status::Converged);
}

#[test]
fn non_finite_samples_are_refused() {
    let mut est = Estimator::new(config());
    let mut sim = Simulator::new(
        ImuSpec::grade(Grade::Ideal),
        Scenario::still(-33.0, 0.0, 0.0, 0.0),
        100.0,
        1,
    );
    for k in 0..1000 {
        let mut s = sim.next_sample();
        if k % 10 == 0 {
            s.accel.y = f64::NAN;
        }
        if k % 10 == 1 {
            s.gyro.x = f64::INFINITY;
        }
        if k % 10 == 2 {
            s.dt_s = 0.0;
        }
        est.push(&s);
    }
    assert_eq!(est.rejected(), 300);
    assert!((est.estimate().lat_deg.unwrap() + 33.0).abs() < 1e-9);
}

#[test]
fn sliding_window_forgets_old_data() {
    // 60 s at one latitude's vectors, then 60 s at another's: a 30 s window reports the second.
    let cfg = EstimatorConfig {
        window_s: 30.0,
        ..EstimatorConfig::default()
    }
    .without_floors();
    let mut est = Estimator::new(cfg);
    let a = Simulator::new(
        ImuSpec::grade(Grade::Ideal),
        Scenario::still(10.0, 0.0, 0.0, 0.0),
        10.0,
        1,
    );
    let b = Simulator::new(
        ImuSpec::grade(Grade::Ideal),
        Scenario::still(10.3, 0.0, 0.0, 0.0),
        10.0,
        1,
    );
    for s in a.take(600).chain(b.take(600)) {
        est.push(&s);
    }
    let e = est.estimate();
    assert!((e.lat_deg.unwrap() - 10.3).abs() < 1e-9);
    assert!((e.window_s - 30.0).abs() < 1e-6, "{}", e.window_s);
    assert_eq!(e.samples, 300);
}

#[test]
fn sway_is_compensated_and_sigma_stays_honest() {
    // ±0.05° of wind sway at 0.2–2 Hz: uncorrected, the net tilt over the window puts the
    // latitude degrees off; corrected, it stays near the white-noise bound and σ covers it.
    use crate::sim::Sway;
    let (lat, t, rate, runs) = (50.0, 120.0, 20.0, 300);
    let spec = ImuSpec::white_only(Grade::Navigation);
    let (mut sq, mut covered) = (0.0, 0);
    for seed in 0..runs {
        let (r, p, h) = attitude(seed);
        let mut scenario = Scenario::still(lat, r / 4.0, p / 4.0, h);
        scenario.sway = Some(Sway::WIND);
        let e = run(spec, scenario, rate, seed, config(), t);
        assert!(e.sway, "seed {seed}: sway not detected");
        assert_ne!(
            e.status,
            Status::Moving,
            "seed {seed}: sway taken for motion"
        );
        let err = e.lat_deg.unwrap() - lat;
        sq += err * err;
        if err.abs() <= 2.0 * e.sigma_deg.unwrap() {
            covered += 1;
        }
    }
    let rms = (sq / runs as f64).sqrt();
    let bound = (spec.gyro.white / EARTH_RATE_RAD_S / t.sqrt()).to_degrees();
    let coverage = covered as f64 / runs as f64;
    eprintln!("sway: rms/bound {} coverage {coverage}", rms / bound);
    assert!(rms < 1.6 * bound, "rms {rms} bound {bound}");
    assert!((0.90..=0.99).contains(&coverage), "coverage {coverage}");
}

#[test]
fn under_sway_the_datasheet_white_noise_does_not_inflate_sigma() {
    // A tactical IMU in the wind with its datasheet's white noise as the floor: the
    // accelerometers' noise dominates the corrected rate's Allan variance at every lag, so the
    // fitted white part scatters from 0 to several times the gyros'. Taking the larger of it
    // and the datasheet's made σ² 1.4× the error's mean square (2σ coverage 97–98 %).
    let (ratio, coverage, swaying) = sway_sigma_against_error();
    assert_eq!(swaying, 1.0, "sway not always detected");
    assert!((0.8..=1.25).contains(&ratio), "σ² / error² {ratio}");
    assert!((0.92..=0.98).contains(&coverage), "coverage {coverage}");
}

/// Over the runs that saw sway (the corrected rate's σ), mean σ² over the mean square error and
/// the 2σ coverage; and the fraction of runs that saw it; of 200 runs of a tactical IMU in the
/// wind for 300 s with its datasheet's white noise configured (white floors only).
fn sway_sigma_against_error() -> (f64, f64, f64) {
    use crate::sim::Sway;
    let (lat, t, rate, runs) = (50.0, 300.0, 10.0, 200);
    let spec = ImuSpec::white_only(Grade::Tactical);
    let c = EstimatorConfig {
        window_s: 0.0,
        gyro_bias_instability: 0.0,
        accel_bias_instability: 0.0,
        ..with_floors_of(Grade::Tactical)
    };
    let (mut sq, mut var, mut covered, mut swaying) = (0.0, 0.0, 0, 0);
    for seed in 0..runs {
        let (r, p, h) = attitude(seed);
        let mut scenario = Scenario::still(lat, r / 4.0, p / 4.0, h);
        scenario.sway = Some(Sway::WIND);
        let e = run(spec, scenario, rate, 7_000 + seed, c, t);
        if !e.sway {
            continue;
        }
        swaying += 1;
        let (err, sigma) = (e.lat_deg.unwrap() - lat, e.sigma_deg.unwrap());
        sq += err * err;
        var += sigma * sigma;
        covered += usize::from(err.abs() <= 2.0 * sigma);
    }
    let n = swaying as f64;
    let (ratio, coverage, swaying) = (var / sq, covered as f64 / n, n / runs as f64);
    eprintln!("σ² / error² {ratio}, coverage {coverage}, sway in {swaying}");
    (ratio, coverage, swaying)
}

#[test]
fn calibration_in_the_sums_equals_calibrating_each_sample() {
    use crate::calibration::Calibration;
    let cal = Calibration::from_config(
        [0.3, -0.2, 0.1],
        [
            [1.001, 0.0002, -0.0001],
            [0.0, 0.999, 0.0003],
            [0.0001, 0.0, 1.002],
        ],
        [0.01, -0.02, 0.005],
        [
            [0.998, 0.0, 0.0004],
            [0.0002, 1.003, 0.0],
            [0.0, -0.0003, 1.0],
        ],
    );
    let sim = Simulator::new(
        ImuSpec::grade(Grade::Tactical),
        Scenario::still(41.0, 2.0, 3.0, 50.0),
        100.0,
        4,
    );
    let samples: Vec<_> = sim.take(20_000).collect();
    let mut in_sums = Estimator::new(config()).with_calibration(cal);
    let mut each = Estimator::new(config());
    for s in &samples {
        in_sums.push(s);
        let mut c = *s;
        cal.apply(&mut c);
        each.push(&c);
    }
    let (a, b) = (in_sums.estimate(), each.estimate());
    assert!(
        (a.lat_deg.unwrap() - b.lat_deg.unwrap()).abs() < 1e-9,
        "{a:?}\n{b:?}"
    );
    assert!((a.sigma_deg.unwrap() / b.sigma_deg.unwrap() - 1.0).abs() < 1e-6);
    assert_eq!(a.samples, b.samples);
}

#[test]
fn a_sliding_window_under_sway_is_the_last_window_s_of_data() {
    // The sway analysis of a sliding window makes its noise batches from the blocks it holds
    // (and their vertical turns, kept with them); it must see exactly the last `window_s`: the
    // same estimate as an unbounded window fed only those seconds.
    use crate::sim::Sway;
    let (rate, window) = (20.0, 60.0);
    let spec = ImuSpec::white_only(Grade::Navigation);
    let mut scenario = Scenario::still(50.0, 0.5, -0.3, 40.0);
    scenario.sway = Some(Sway::WIND);
    let samples: Vec<crate::sample::Sample> = Simulator::new(spec, scenario, rate, 3)
        .take((150.0 * rate) as usize)
        .collect();
    let sliding_config = EstimatorConfig {
        window_s: window,
        ..config()
    };
    let mut sliding = Estimator::new(sliding_config);
    let mut last = Estimator::new(config());
    sliding.extend(&samples);
    last.extend(&samples[((150.0 - window) * rate) as usize..]);
    let (a, b) = (sliding.estimate(), last.estimate());
    assert!(a.sway && b.sway, "{a:?} {b:?}");
    assert_eq!(a.samples, b.samples);
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-9 * y.abs().max(1e-12);
    assert!(close(a.lat_deg.unwrap(), b.lat_deg.unwrap()), "{a:?} {b:?}");
    assert!(
        close(a.sigma_deg.unwrap(), b.sigma_deg.unwrap()),
        "{a:?} {b:?}"
    );
}

#[test]
fn each_sample_weighs_its_own_interval_when_the_intervals_vary() {
    // A text source's intervals are its lines' time steps, never quite equal: each change of
    // interval ends the run of one interval, and each sample still weighs its own.
    let sim = Simulator::new(
        ImuSpec::white_only(Grade::Navigation),
        Scenario::still(48.0, 1.0, -2.0, 10.0),
        100.0,
        9,
    );
    let mut even = Estimator::new(config());
    let mut jittered = Estimator::new(config());
    let (mut t, mut total) = (0.0, 0.0);
    for (i, s) in sim.take(60_000).enumerate() {
        even.push(&s);
        let mut j = s;
        j.dt_s = [0.5e-2, 1.5e-2, 1e-2, 1e-2][i % 4];
        t += j.dt_s;
        j.time_s = t;
        jittered.push(&j);
        total += j.dt_s;
    }
    let (a, b) = (jittered.estimate(), even.estimate());
    // Whole blocks only: the last block is still filling.
    let window = a.window_s;
    assert!(
        window < total + 1e-6 && window > total - 1.05,
        "{window} of {total}"
    );
    assert_eq!(a.samples, b.samples);
    // The same rates, weighted a little differently: the same latitude.
    let (lat_a, lat_b) = (a.lat_deg.unwrap(), b.lat_deg.unwrap());
    assert!(
        (lat_a - 48.0).abs() < 0.05 && (lat_a - lat_b).abs() < 0.02,
        "{a:?}\n{b:?}"
    );
}

#[test]
fn the_sums_do_not_depend_on_how_the_input_is_cut() {
    // A run of one interval is summed apart ([`EvenRun`]) and ends where its sub-block closes or
    // the interval changes, never where a batch ends: so batches of any length, with intervals
    // that change, samples refused or flagged, and resets in between, leave the estimator
    // exactly as feeding one sample at a time does.
    let mut x = 99u64;
    let mut rand = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    for dt in [1e-3, 1.0 / 1750.0, 0.01, 1e-300] {
        let rate_hz = if dt < 1e-6 { 1e3 } else { 1.0 / dt };
        let sim = Simulator::new(
            ImuSpec::grade(Grade::Tactical),
            Scenario::still(48.0, 1.0, -2.0, 10.0),
            rate_hz,
            3,
        );
        let mut samples: Vec<crate::sample::Sample> = sim.take(20_000).collect();
        for s in &mut samples {
            s.dt_s = match rand() % 1000 {
                0 | 1 => dt * 1.5,
                _ => dt,
            };
            match rand() % 1000 {
                0 => s.status.set_gyro_valid(0, false),
                1 => s.gyro.x = f64::NAN,
                _ => {}
            }
        }
        let (mut batched, mut single) = (Estimator::new(config()), Estimator::new(config()));
        let mut start = 0;
        while start < samples.len() {
            let end = (start + 1 + (rand() % 300) as usize).min(samples.len());
            let batch = &samples[start..end];
            batched.extend(batch);
            for s in batch {
                single.push(s);
            }
            assert_eq!(
                format!("{batched:?}"),
                format!("{single:?}"),
                "dt {dt}, at {end}"
            );
            if rand() % 100 == 0 {
                batched.reset();
                single.reset();
            }
            start = end;
        }
    }
}

#[test]
fn a_slow_tilt_under_the_test_is_counted_in_sigma() {
    // A settling suspension alone (0.06° over a 300 s time constant) on a navigation IMU: in
    // the first 40 s the tilt turns the gyros by about 0.5 °/h, a latitude error of a few
    // hundredths of a degree, with the accelerometers' tilt χ² still under the correction's
    // test. Counted as a bias of its size, σ covers it; a still base's σ stays the bound.
    use crate::sim::{Settling, Vehicle};
    let settling = Settling {
        step_interval_s: 0.0,
        drift_deg: 0.06,
        drift_tau_s: 300.0,
        ..Vehicle::REAL_RECORD.settling.unwrap()
    };
    let (mut covered, mut raised) = (0, 0);
    let runs = 20;
    for seed in 0..runs {
        let (r, p, h) = attitude(seed);
        let still = Scenario::still(40.0, r / 4.0, p / 4.0, h);
        let mut settling_base = still.clone();
        settling_base.vehicle = Some(Vehicle {
            settling: Some(settling),
            ..Vehicle::NONE
        });
        let cfg = with_floors_of(Grade::Navigation);
        let spec = ImuSpec::white_only(Grade::Navigation);
        let e = run(spec, settling_base, 100.0, seed, cfg, 40.0);
        let calm = run(spec, still, 100.0, seed, cfg, 40.0);
        let (err, sigma) = ((e.lat_deg.unwrap() - 40.0).abs(), e.sigma_deg.unwrap());
        covered += usize::from(err <= 2.0 * sigma);
        raised += usize::from(sigma > 1.2 * calm.sigma_deg.unwrap());
    }
    assert!(covered >= 18, "{covered} of {runs} within 2σ");
    assert!(raised >= 10, "σ raised in {raised} of {runs}");
}
