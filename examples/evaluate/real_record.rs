//! Section (j) of the evaluation: the real record in `tests/data`, its windows replayed as
//! `tests/library/real_record.rs` replays them, beside the model of it (section (g)).

use crate::common::Report;
use crate::record;
use gyrolat::estimator::Status;
use std::fmt::Write as _;

/// Section (j): the real record (`tests/data`), its windows replayed as `tests/library/real_record.rs`
/// replays them, beside the model of it (section (g)).
pub(crate) fn real_record(r: &mut Report, _runs: usize) {
    let lines = record::lines();
    let _ = writeln!(
        r.md,
        "## (j) The real record\n\n\
         The first 1200 s of a ring-laser-gyro IMU on a parked vehicle (PSINS `lasergyro.imu`, \
         100 Hz, {}° N; `tests/data/README.md`) as text, each window replayed as a capture of its own \
         through `gyrolat replay` with `window_s = 0` and the README's `[sensor]` (ARW 0.005 °/√h, \
         bias instability 0.01 °/h, turn-on biases 0.03 °/h and 0.001 m/s²). Max |error| / σ is the \
         worst window's.\n\n\
         | windows | count | RMS error ° | mean σ ° | σ / RMS | max abs(error) / σ | model σ / RMS |\n\
         |---|---|---|---|---|---|---|",
        record::LATITUDE_DEG
    );
    for (length, stride, k) in [
        (300.0, 60.0, Some(0)),
        (600.0, 60.0, Some(1)),
        (1200.0, 1200.0, None),
    ] {
        let ws = record::windows(&lines, length, stride);
        let (rms, sigma) = record::rms_and_mean_sigma(&ws);
        let worst = ws
            .iter()
            .map(|w| w.error_deg().abs() / w.sigma_deg())
            .fold(0.0, f64::max);
        let model = k.and_then(|k| r.model_ratios.map(|m| m[k]));
        let _ = writeln!(
            r.md,
            "| {length} s, {stride} s stride | {} | {rms:.3} | {sigma:.3} | {:.2} | {worst:.2} | {} |",
            ws.len(),
            sigma / rms,
            model.map_or("–".into(), |m| format!("{m:.2}"))
        );
        r.check(
            format!("real record, {length} s windows: every error within 3σ"),
            format!("{worst:.2} σ at worst"),
            worst <= 3.0,
        );
        if length == 1200.0 {
            r.check(
                "real record, the 1200 s: σ ≤ 0.18°, error ≤ 0.12°",
                format!("σ {sigma:.3}°, error {rms:.3}°"),
                sigma <= 0.18 && rms <= 0.12,
            );
            continue;
        }
        r.check(
            format!("real record, {length} s windows: mean σ ≤ 1.6 × RMS"),
            format!("{:.2}", sigma / rms),
            sigma <= 1.6 * rms,
        );
        if let Some(m) = model {
            let off = m / (sigma / rms);
            r.check(
                format!("the record's model, {length} s: σ / RMS within 25 % of the record's"),
                format!("{m:.2} against {:.2}", sigma / rms),
                (0.75..=1.25).contains(&off),
            );
        }
    }
    let extra = format!(
        "[averaging]\nwindow_s = 0\n[convergence]\ntarget_sigma_deg = 0.2\n{}",
        record::SENSOR
    );
    let (statuses, ends): (Vec<Status>, Vec<String>) = [600.0, 900.0, 1200.0]
        .iter()
        .map(|&end| {
            let w = record::window(&lines, 0.0, end, &extra);
            let status = w.estimate.status;
            let said = format!("{end} s: {} (σ {:.3}°)", status.as_str(), w.sigma_deg());
            (status, said)
        })
        .unzip();
    let all = statuses.iter().all(|s| *s == Status::Converged);
    let _ = writeln!(
        r.md,
        "\nWith `target_sigma_deg = 0.2`, from the start: {}.\n",
        ends.join("; ")
    );
    r.check(
        "real record, target 0.2°: converged at 600, 900 and 1200 s",
        ends.join("; "),
        all,
    );
}
