//! σ on a real record (METHOD.md §4, ACCURACY.md "The real record"): the first 1200 s of a
//! ring-laser-gyro IMU on a parked vehicle, engine idling, rocking and settling, replayed in
//! windows through the daemon's pipeline with the `[sensor]` of its README. σ must say what the
//! error is: neither under it (every window's error within 3σ) nor far over it (a parked
//! vehicle that never converges), and the estimate itself must not get worse.

use crate::common::record;

use gyrolat::estimator::Status;
use record::SENSOR;

/// Windows of 300 s and 600 s at a 60 s stride: every error within 3σ, and σ on average at
/// most 1.6 times the RMS error.
#[test]
fn sigma_is_informative_on_the_real_record() {
    let lines = record::lines();
    for length in [300.0, 600.0] {
        let ws = record::windows(&lines, length, 60.0);
        let (rms, sigma) = record::rms_and_mean_sigma(&ws);
        for w in &ws {
            assert!(
                w.error_deg().abs() <= 3.0 * w.sigma_deg(),
                "{length} s from {} s: error {:.3}° over 3σ ({:.3}°)",
                w.start_s,
                w.error_deg(),
                w.sigma_deg()
            );
        }
        assert!(
            sigma <= 1.6 * rms,
            "{length} s: mean σ {sigma:.3}° over 1.6 × the RMS error {rms:.3}°"
        );
        // The sway correction keeps the estimate at the sensor's floor.
        if length == 600.0 {
            assert!(rms <= 0.15, "600 s RMS error {rms:.3}°");
        }
    }
    let whole = &record::windows(&lines, 1200.0, 1200.0)[0];
    assert!(
        whole.sigma_deg() <= 0.18,
        "1200 s: σ {:.3}°",
        whole.sigma_deg()
    );
    assert!(
        whole.error_deg().abs() <= 0.12,
        "1200 s: error {:.3}°",
        whole.error_deg()
    );
}

/// A subscriber waiting for `converged` with a target of 0.2° is not kept waiting: from the
/// record's start to 600, 900 and 1200 s.
#[test]
fn a_parked_laser_gyro_converges_at_a_target_of_0_2_degrees() {
    let lines = record::lines();
    let extra =
        format!("[averaging]\nwindow_s = 0\n[convergence]\ntarget_sigma_deg = 0.2\n{SENSOR}");
    for end in [600.0, 900.0, 1200.0] {
        let w = record::window(&lines, 0.0, end, &extra);
        assert_eq!(
            w.estimate.status,
            Status::Converged,
            "to {end} s: σ {:.3}°",
            w.sigma_deg()
        );
    }
}

/// `gyrolat allan` reads a text capture (its interval from the timestamps; the first line has
/// none) and gives the record's Allan deviations as its README measured them, to their 2
/// significant figures: τ s, then gyro x, y, z °/h and accelerometer x, y, z m/s² (z up).
#[test]
fn allan_reads_the_record_as_its_readme_says() {
    const README: [[f64; 7]; 6] = [
        [0.01, 54.0, 58.0, 35.0, 0.14, 0.22, 0.15],
        [1.28, 18.0, 65.0, 9.0, 3.2e-3, 2.0e-3, 2.3e-3],
        [10.2, 10.0, 17.0, 1.7, 3.9e-3, 2.8e-3, 2.7e-4],
        [41.0, 4.7, 7.2, 0.64, 5.7e-3, 4.6e-3, 1.0e-4],
        [164.0, 1.5, 2.2, 0.19, 5.1e-3, 5.5e-3, 1.1e-4],
        [328.0, 1.0, 0.75, 0.063, 5.5e-3, 7.0e-3, 1.3e-4],
    ];
    let lines = record::lines();
    let (_dir, config, capture) = record::capture(&lines, 0.0, record::LENGTH_S, "");
    let r =
        gyrolat::cli::tools::allan(&config, &capture, false).expect("the record's Allan deviation");
    assert!((r.tau0_s - 0.01).abs() < 1e-9, "τ0 {}", r.tau0_s);
    for row in README {
        let k = r
            .tau_s
            .iter()
            .position(|t| (t / row[0] - 1.0).abs() < 0.01)
            .unwrap_or_else(|| panic!("no τ of {} s in {:?}", row[0], r.tau_s));
        let ours = [r.gyro_adev_deg_h[k], r.accel_adev_m_s2[k]].concat();
        for (c, (want, got)) in row[1..].iter().zip(&ours).enumerate() {
            // Two significant figures: within a unit of the second.
            let unit = 10f64.powf(want.abs().log10().floor() - 1.0);
            assert!(
                (got - want).abs() <= unit,
                "τ {} s, channel {c}: {got} where the README has {want}",
                row[0]
            );
        }
    }
}
