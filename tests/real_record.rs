//! A real record (tests/data): the first 1200 s of a ring-laser-gyro IMU on a parked vehicle,
//! engine idling, rocking and settling.

#[path = "common/record.rs"]
mod record;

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
        gyrolat::cli::allan::allan(&config, &capture, false).expect("the record's Allan deviation");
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
