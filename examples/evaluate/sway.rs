//! Section "sway": sway on a parked vehicle (σ's coverage stays honest) and a turn (`moving`,
//! and no converged fix across it).

use crate::common::{Floors, Report, attitude, bound_deg, config, mean, par_map, rms, session};
use gyrolat::estimator::{EstimatorConfig, Status};
use gyrolat::sim::{Grade, ImuSpec, Scenario, Sway, Turn};
use std::fmt::Write as _;

/// The site of both parts, degrees.
const LAT: f64 = 50.45;

/// Sway (coverage stays honest) and a turn (moving, no converged fix across it).
pub(crate) fn sway_and_turn(r: &mut Report, runs: usize) {
    sway(r, runs);
    turn(r, runs / 10);
}

/// Sway: quasi-static tilt about horizontal axes, navigation and tactical, white noise.
fn sway(r: &mut Report, runs: usize) {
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
            let mut sc = Scenario::still(LAT, ro, pi, he);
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
                        last = (l - LAT, s, e.sway);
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
            bound_deg(grade, 300.0, LAT),
            100.0 * cover
        );
        r.check(
            format!("sway, {}: 2σ coverage 93–97 % ({n} runs)", grade.as_str()),
            format!("{:.1} %", 100.0 * cover),
            (0.93..=0.97).contains(&cover),
        );
    }
}

/// A 30° turn in the middle of a 300 s window, on `n` runs.
fn turn(r: &mut Report, n: usize) {
    let (turn_at, turn_s) = (150.0, 5.0);
    let res: Vec<(bool, f64, usize)> = par_map(n, |i| {
        let seed = 60_000 + i as u64;
        let (ro, pi, he) = attitude(seed);
        let mut sc = Scenario::still(LAT, ro, pi, he);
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
