//! The parked-vehicle model against the real record it stands for: a ring-laser-gyro IMU
//! ([`ImuSpec::real_record`]) on a parked, disturbed vehicle ([`Vehicle::REAL_RECORD`]), 100 Hz,
//! 30 minutes. The spreads of the samples and of their block means, the tilt and the heading it
//! wanders through, whole quanta, and the Earth rate still there under it all.

use gyrolat::Sample;
use gyrolat::physics::{self, EARTH_RATE_DEG_H, rad_s_to_deg_h};
use gyrolat::sim::{Grade, ImuSpec, Scenario, Simulator, Vehicle};
use nalgebra::{Rotation3, Vector3};
use std::sync::OnceLock;

const RATE_HZ: f64 = 100.0;
const SPAN_S: f64 = 1800.0;
const LATITUDE_DEG: f64 = 45.0;
/// The record most tests read. Its tilt ranges are near the real record's; the block spreads are
/// checked over [`SEEDS`], not on it alone.
const SEED: u64 = 3;
/// Seeds for the figures that vary from record to record: a few steps make the 100 s spreads.
const SEEDS: std::ops::RangeInclusive<u64> = 1..=8;

/// Level, heading north: the record's x, y figures are about north and east.
fn scenario(vehicle: Vehicle) -> Scenario {
    Scenario {
        vehicle: Some(vehicle),
        ..Scenario::still(LATITUDE_DEG, 0.0, 0.0, 0.0)
    }
}

struct Record {
    /// Unstepped: its attitude is the truth.
    sim: Simulator,
    samples: Vec<Sample>,
}

fn make(spec: ImuSpec, vehicle: Vehicle, seed: u64, span_s: f64) -> Record {
    let sim = Simulator::new(spec, scenario(vehicle), RATE_HZ, seed);
    let samples = sim.clone().take((span_s * RATE_HZ) as usize).collect();
    Record { sim, samples }
}

/// The record, made once for every test that reads it.
fn record() -> &'static Record {
    static RECORD: OnceLock<Record> = OnceLock::new();
    RECORD.get_or_init(|| {
        make(
            ImuSpec::real_record(SEED),
            Vehicle::REAL_RECORD,
            SEED,
            SPAN_S,
        )
    })
}

fn sd(xs: &[f64]) -> f64 {
    let mean = xs.iter().sum::<f64>() / xs.len() as f64;
    (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (xs.len() - 1) as f64).sqrt()
}

/// Means of `f` over consecutive blocks of `seconds`.
fn block_means(samples: &[Sample], seconds: f64, f: impl Fn(&Sample) -> f64) -> Vec<f64> {
    let n = (seconds * RATE_HZ).round() as usize;
    samples
        .chunks_exact(n)
        .map(|b| b.iter().map(&f).sum::<f64>() / n as f64)
        .collect()
}

fn gyro_deg_h(axis: usize) -> impl Fn(&Sample) -> f64 {
    move |s| rad_s_to_deg_h(s.gyro[axis])
}

fn accel(axis: usize) -> impl Fn(&Sample) -> f64 {
    move |s| s.accel[axis]
}

/// Asserts each axis's figure within ±30 % of what is wanted (the record's, mostly).
fn assert_within_30_percent(what: &str, got: [f64; 3], want: [f64; 3]) {
    eprintln!("{what}: {got:.4?} (wanted: {want:?})");
    for (axis, (got, want)) in got.iter().zip(want).enumerate() {
        assert!(
            (got / want - 1.0).abs() <= 0.3,
            "{what}, axis {axis}: {got:.4} against {want}"
        );
    }
}

fn per_axis(f: impl Fn(usize) -> f64) -> [f64; 3] {
    [f(0), f(1), f(2)]
}

#[test]
fn per_sample_spreads_are_the_record_s() {
    let s = &record().samples;
    let all = |f: &dyn Fn(&Sample) -> f64| s.iter().map(f).collect::<Vec<_>>();
    assert_within_30_percent(
        "gyro per sample, °/h",
        per_axis(|i| sd(&all(&gyro_deg_h(i)))),
        [80.0, 165.0, 70.0],
    );
    assert_within_30_percent(
        "accel per sample, m/s²",
        per_axis(|i| sd(&all(&accel(i)))),
        [0.14, 0.18, 0.12],
    );
}

/// Roll and pitch, degrees, of a mean specific force (NED body axes: level is (0, 0, -g)).
fn tilt_deg(f: &Vector3<f64>) -> (f64, f64) {
    (
        (-f.y).atan2(-f.z).to_degrees(),
        f.x.atan2(f.y.hypot(f.z)).to_degrees(),
    )
}

fn range(xs: impl Iterator<Item = f64>) -> f64 {
    let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
        (lo.min(x), hi.max(x))
    });
    hi - lo
}

/// The accelerometers' roll and pitch over 1 s blocks, degrees.
fn accel_tilts(samples: &[Sample]) -> Vec<(f64, f64)> {
    samples
        .chunks_exact(RATE_HZ as usize)
        .map(|b| tilt_deg(&(b.iter().map(|s| s.accel).sum::<Vector3<f64>>() / b.len() as f64)))
        .collect()
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    (xs[(n - 1) / 2] + xs[n / 2]) / 2.0
}

#[test]
fn block_spreads_and_tilt_ranges_are_the_record_s() {
    // Per seed: the gyro's 1 s and 100 s block spreads, the accelerometers' tilt ranges.
    let per_seed: Vec<([f64; 3], [f64; 3], [f64; 2])> = SEEDS
        .map(|seed| {
            let s = make(
                ImuSpec::real_record(seed),
                Vehicle::REAL_RECORD,
                seed,
                SPAN_S,
            )
            .samples;
            let tilts = accel_tilts(&s);
            (
                per_axis(|i| sd(&block_means(&s, 1.0, gyro_deg_h(i)))),
                per_axis(|i| sd(&block_means(&s, 100.0, gyro_deg_h(i)))),
                [
                    range(tilts.iter().map(|t| t.0)),
                    range(tilts.iter().map(|t| t.1)),
                ],
            )
        })
        .collect();
    let med = |f: &dyn Fn(usize) -> f64| median((0..per_seed.len()).map(f).collect());
    let one = per_axis(|i| med(&|k| per_seed[k].0[i]));
    let hundred = per_axis(|i| med(&|k| per_seed[k].1[i]));
    assert_within_30_percent("gyro, 1 s blocks, median, °/h", one, [20.0, 60.0, 7.0]);
    assert_within_30_percent("gyro, 100 s blocks, median, °/h", hundred, [2.2, 2.7, 0.23]);
    // Faster than white rate noise (T^-0.5) would fall, about as fast as the record (T^-0.7).
    let slope = (hundred[1] / one[1]).ln() / 100f64.ln();
    assert!((-0.85..=-0.55).contains(&slope), "y falls as T^{slope:.2}");
    let ranges = [med(&|k| per_seed[k].2[0]), med(&|k| per_seed[k].2[1])];
    eprintln!(
        "accelerometer tilt ranges, 1 s means, median: {ranges:.3?}° (the record: 0.29°, 0.40°)"
    );
    for x in ranges {
        assert!((0.2..=0.6).contains(&x), "{x}°");
    }
}

#[test]
fn the_tilt_wanders_through_the_record_s_ranges() {
    let r = record();
    let tilts = accel_tilts(&r.samples);
    let roll = range(tilts.iter().map(|t| t.0));
    let pitch = range(tilts.iter().map(|t| t.1));
    eprintln!(
        "accelerometer tilt ranges, 1 s means: roll {roll:.3}°, pitch {pitch:.3}° (the record: 0.29°, 0.40°)"
    );
    for x in [roll, pitch] {
        assert!((0.2..=0.6).contains(&x), "{x}°");
    }
    // The truth moves through the same, give or take the rocking the 1 s means average.
    let truth: Vec<(f64, f64)> = (0..=SPAN_S as usize)
        .map(|t| {
            let (r, p, _) = r.sim.attitude(t as f64).euler_angles();
            (r.to_degrees(), p.to_degrees())
        })
        .collect();
    let truth_roll = range(truth.iter().map(|t| t.0));
    let truth_pitch = range(truth.iter().map(|t| t.1));
    assert!((truth_roll - roll).abs() < 0.08, "{truth_roll} vs {roll}");
    assert!(
        (truth_pitch - pitch).abs() < 0.08,
        "{truth_pitch} vs {pitch}"
    );
}

#[test]
fn the_heading_wanders_by_at_most_0_07_deg() {
    let r = record();
    let heading = range((0..=(SPAN_S * 10.0) as usize).map(|k| {
        let c = r.sim.attitude(k as f64 / 10.0);
        c[(1, 0)].atan2(c[(0, 0)]).to_degrees()
    }));
    eprintln!("heading range {heading:.4}°");
    assert!((0.005..=0.07).contains(&heading), "{heading}°");
}

#[test]
fn increments_are_whole_quanta() {
    let spec = ImuSpec::real_record(SEED);
    for s in &record().samples {
        for (rate, q) in [(s.gyro, spec.gyro.quantum), (s.accel, spec.accel.quantum)] {
            for counts in (rate * s.dt_s / q).iter() {
                assert!((counts - counts.round()).abs() < 1e-6, "{counts} quanta");
            }
        }
    }
}

#[test]
fn the_mean_gyro_less_the_base_s_turn_is_the_earth_rate() {
    let r = record();
    let mean = r
        .samples
        .iter()
        .map(|s| s.gyro * s.dt_s)
        .sum::<Vector3<f64>>()
        / SPAN_S;
    let net = (r.sim.attitude(0.0).inverse() * r.sim.attitude(SPAN_S)).scaled_axis() / SPAN_S;
    let raw = rad_s_to_deg_h(mean.norm());
    let less = rad_s_to_deg_h((mean - net).norm());
    eprintln!(
        "|ω̄| {raw:.4} °/h, less the base's net turn {less:.4} °/h ({:.3} °/h of it)",
        rad_s_to_deg_h(net.norm())
    );
    assert!((less - EARTH_RATE_DEG_H).abs() < 0.1, "{less} °/h");
}

#[test]
fn the_same_seed_gives_the_same_samples() {
    let samples = |seed| make(ImuSpec::real_record(seed), Vehicle::REAL_RECORD, seed, 20.0).samples;
    assert_eq!(samples(7), samples(7));
    assert_ne!(samples(7), samples(8));
    // The record's first 20 s are those samples, bit for bit.
    assert_eq!(samples(SEED), record().samples[..2000]);
}

#[test]
fn vibration_alone_changes_no_tilt_and_no_velocity() {
    let ideal = ImuSpec::grade(Grade::Ideal);
    let v = make(ideal, Vehicle::VIBRATION, SEED, SPAN_S);
    let still: Vec<Sample> = Simulator::new(
        ideal,
        Scenario::still(LATITUDE_DEG, 0.0, 0.0, 0.0),
        RATE_HZ,
        SEED,
    )
    .take(v.samples.len())
    .collect();
    // The attitude stays within the vibration's own peak (8.5e-4° about y) of the nominal.
    let nominal = Rotation3::identity();
    let worst = (0..v.samples.len())
        .map(|k| v.sim.attitude(k as f64 / RATE_HZ).angle_to(&nominal))
        .fold(0.0, f64::max)
        .to_degrees();
    assert!(worst < 1e-3, "{worst}°");
    // The vibration's velocity stays bounded: the specific force integrates to no drift.
    let mut velocity = Vector3::zeros();
    let mut peak = 0.0f64;
    for (s, still) in v.samples.iter().zip(&still) {
        velocity += (s.accel - still.accel) * s.dt_s;
        peak = peak.max(velocity.norm());
    }
    assert!(peak < 0.01, "{peak} m/s");
    // The engine alone gives the record's per-sample spread, less the rocking's.
    let sds = per_axis(|i| sd(&v.samples.iter().map(gyro_deg_h(i)).collect::<Vec<_>>()));
    assert_within_30_percent(
        "vibration alone, gyro per sample, °/h (the record's less the rocking)",
        sds,
        [80.0, 150.0, 70.0],
    );
}

#[test]
fn a_vehicle_that_does_nothing_is_still() {
    let spec = ImuSpec::grade(Grade::Navigation);
    let still = Scenario::still(LATITUDE_DEG, 2.0, -3.0, 40.0);
    let none = Scenario {
        vehicle: Some(Vehicle::NONE),
        ..still.clone()
    };
    let a: Vec<_> = Simulator::new(spec, still, RATE_HZ, 3).take(1000).collect();
    let b: Vec<_> = Simulator::new(spec, none, RATE_HZ, 3).take(1000).collect();
    assert_eq!(a, b);
}

#[test]
fn the_record_s_imu_has_its_bias_and_noise() {
    let spec = ImuSpec::real_record(SEED);
    let nav = ImuSpec::grade(Grade::Navigation);
    assert_eq!(spec.gyro.white, nav.gyro.white);
    assert_eq!(spec.accel.white, nav.accel.white);
    for b in spec.gyro.bias.iter() {
        assert!((rad_s_to_deg_h(b.abs()) - 0.03).abs() < 1e-12);
    }
    // The signs are drawn from the seed: not all seeds alike.
    let signs = |seed| ImuSpec::real_record(seed).gyro.bias.map(f64::signum);
    assert!((0..8).any(|seed| signs(seed) != signs(0)));
    // 0.1″ and 125 µg·s per increment: 10 °/h and 12.5 mg per count at 100 Hz.
    assert!((spec.gyro.quantum * RATE_HZ - physics::deg_h_to_rad_s(10.0)).abs() < 1e-15);
    assert!((spec.accel.quantum - 125e-6 * physics::STANDARD_GRAVITY).abs() < 1e-15);
}
