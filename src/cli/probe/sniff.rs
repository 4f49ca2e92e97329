//! What a stream of bytes is, from the bytes alone (no I/O, no clock: the reads' times come
//! with them). Every serial protocol's decoder runs over what the port gave and is scored by the
//! share of the bytes its good frames explain; the sample rate is measured from the stream (by
//! the reads' times) and from the device's own clock where its frames carry one; and the
//! settings the frames do not carry (units, increments or rates, the STIM300's range) are chosen
//! by the magnitudes a still IMU must show: the Earth's rate and gravity.

use crate::Record;
use crate::frame::kvh::{KvhAcceleration, KvhRotation, KvhSettings};
use crate::frame::stim300::{AccelOutput, AccelRange, GyroOutput, Stim300Settings};
use crate::frame::text::{AccelUnit, GyroUnit, TextSettings};
use crate::frame::{FrameCounts, MAX_RATE_HZ, SerialCodec, SerialProtocol};
use crate::physics::{EARTH_RATE_RAD_S, STANDARD_GRAVITY};
use bytes::BytesMut;
use nalgebra::Vector3;

/// What one read of the port gave, and when.
#[derive(Clone, Debug)]
pub(crate) struct Chunk {
    /// Seconds since the listening began, when the read returned.
    pub at_s: f64,
    /// The bytes.
    pub bytes: Vec<u8>,
}

/// The least share of the bytes a protocol's good frames must explain to be named.
pub(crate) const FOUND_SHARE: f64 = 0.5;
/// The least good samples a protocol must give to be named.
pub(crate) const FOUND_SAMPLES: u64 = 10;
/// A share at which no other baud rate need be tried.
pub(crate) const SURE_SHARE: f64 = 0.9;

/// Two magnitudes closer than this in `|ln(seen / expected)|` cannot tell their settings apart
/// (10 %).
const TELLS_APART: f64 = 0.1;
/// A magnitude further than this from the expected one under every setting (a factor of 3)
/// says the IMU is not still, or the stream is not what it seems.
pub(super) const PLAUSIBLE: f64 = 1.1;

/// One protocol's reading of the stream, with the settings that fit it best.
#[derive(Clone, Debug)]
pub(crate) struct Guess {
    /// The protocol, with the settings that fit.
    pub protocol: SerialProtocol,
    /// Bytes seen.
    pub bytes: u64,
    /// The decoder's counts.
    pub counts: FrameCounts,
    /// Samples decoded.
    pub samples: u64,
    /// The share of the bytes that were not garbage to this decoder, 0 … 1.
    pub good_share: f64,
    /// Samples a second by the reads' times, over the second half of the listening (the first
    /// reads may bring what the port held before).
    pub stream_rate_hz: Option<f64>,
    /// Samples a second by the device's own clock (a KVH Format B timestamp, the STIM300's
    /// counter, a text line's time), lost samples included; `None` where the frames have none.
    pub device_rate_hz: Option<f64>,
    /// The norm of the mean rate under the chosen settings, rad/s.
    pub gyro_rad_s: f64,
    /// The norm of the mean specific force under the chosen settings, m/s².
    pub accel_m_s2: f64,
    /// What the magnitudes could not settle, in sentences.
    pub doubts: Vec<String>,
}

impl Guess {
    /// Whether this reading names the stream ([`FOUND_SHARE`], [`FOUND_SAMPLES`]).
    pub(crate) fn found(&self) -> bool {
        self.good_share >= FOUND_SHARE && self.samples >= FOUND_SAMPLES
    }

    /// The rate the settings take: the device's clock where the frames have one and it agrees
    /// with the stream within 5 %, else the stream's; either only within what a config takes
    /// (`> 0 … MAX_RATE_HZ`).
    pub(crate) fn rate_hz(&self) -> Option<f64> {
        let r = match (self.device_rate_hz, self.stream_rate_hz) {
            (Some(d), Some(s)) if (d / s - 1.0).abs() <= 0.05 => Some(d),
            (_, Some(s)) => Some(s),
            (d, None) => d,
        };
        r.filter(|r| r.is_finite() && *r > 0.0 && *r <= MAX_RATE_HZ)
    }
}

/// Every protocol's reading of `chunks`, the best first: those [found](Guess::found) before the
/// others (a decoder that skipped only comment lines explains bytes, but no sample), then the
/// largest share of the bytes explained, then the most samples.
pub(crate) fn sniff(chunks: &[Chunk]) -> Vec<Guess> {
    let mut guesses: Vec<Guess> = [
        SerialProtocol::Kvh1750(KvhSettings::default()),
        SerialProtocol::Stim300(Stim300Settings::default()),
        SerialProtocol::Text(TextSettings::default()),
    ]
    .iter()
    .map(|p| guess(p, chunks))
    .collect();
    guesses.sort_by(|a, b| {
        b.found()
            .cmp(&a.found())
            .then(b.good_share.total_cmp(&a.good_share))
            .then(b.samples.cmp(&a.samples))
    });
    guesses
}

/// One decoder's pass over the chunks.
struct Pass {
    counts: FrameCounts,
    /// Samples completed by each chunk.
    per_chunk: Vec<u64>,
    samples: u64,
    first_time_s: Option<f64>,
    last_time_s: f64,
    gyro: Vector3<f64>,
    accel: Vector3<f64>,
}

impl Pass {
    fn run(protocol: &SerialProtocol, chunks: &[Chunk]) -> Pass {
        let mut codec = SerialCodec::new(protocol);
        let mut buf = BytesMut::new();
        let mut pass = Pass {
            counts: FrameCounts::default(),
            per_chunk: Vec::with_capacity(chunks.len()),
            samples: 0,
            first_time_s: None,
            last_time_s: 0.0,
            gyro: Vector3::zeros(),
            accel: Vector3::zeros(),
        };
        for chunk in chunks {
            buf.extend_from_slice(&chunk.bytes);
            let before = pass.samples;
            for record in codec.records(&mut buf) {
                if let Record::Sample(s) = record {
                    pass.samples += 1;
                    pass.first_time_s.get_or_insert(s.time_s);
                    pass.last_time_s = s.time_s;
                    pass.gyro += s.gyro;
                    pass.accel += s.accel;
                }
            }
            pass.per_chunk.push(pass.samples - before);
        }
        pass.counts = codec.counts();
        pass
    }

    /// The norms of the mean gyro and accelerometer vectors.
    fn norms(&self) -> (f64, f64) {
        let n = self.samples.max(1) as f64;
        ((self.gyro / n).norm(), (self.accel / n).norm())
    }

    /// Samples a second by the device's clock, lost ones included.
    fn clock_rate_hz(&self) -> Option<f64> {
        let span = self.last_time_s - self.first_time_s?;
        let intervals = (self.samples + self.counts.dropped).checked_sub(1)?;
        (span > 0.0 && intervals > 0).then(|| intervals as f64 / span)
    }

    /// Samples a second by the reads' times, over the second half of the listening.
    fn stream_rate_hz(&self, chunks: &[Chunk]) -> Option<f64> {
        let (first, last) = (chunks.first()?.at_s, chunks.last()?.at_s);
        let from = chunks.iter().position(|c| c.at_s >= (first + last) / 2.0)?;
        let span = last - chunks[from].at_s;
        let samples: u64 = self.per_chunk[from + 1..].iter().sum();
        (span >= 0.2 && samples > 0).then(|| samples as f64 / span)
    }
}

fn guess(base: &SerialProtocol, chunks: &[Chunk]) -> Guess {
    let bytes: u64 = chunks.iter().map(|c| c.bytes.len() as u64).sum();
    let pass = Pass::run(base, chunks);
    let stream_rate_hz = pass.stream_rate_hz(chunks);
    let device_rate_hz = pass
        .clock_rate_hz()
        .filter(|_| has_clock(base, chunks, &pass));
    let mut guess = Guess {
        protocol: base.clone(),
        bytes,
        counts: pass.counts,
        samples: pass.samples,
        good_share: if bytes == 0 {
            0.0
        } else {
            1.0 - pass.counts.garbage_bytes as f64 / bytes as f64
        },
        stream_rate_hz,
        device_rate_hz,
        gyro_rad_s: 0.0,
        accel_m_s2: 0.0,
        doubts: Vec::new(),
    };
    if pass.samples == 0 {
        return guess;
    }
    let rate_hz = guess.rate_hz().map(nominal_rate);
    if rate_hz.is_none() && !matches!(base, SerialProtocol::Text(_)) {
        guess.doubts.push(
            "the rate could not be measured (listen longer: --seconds): the factory rate_hz is assumed"
                .to_string(),
        );
    }
    let (gyro, accel) = variants(base, rate_hz);
    let (g, gyro_rad_s) = pick(&gyro, chunks, 0, EARTH_RATE_RAD_S, &mut guess.doubts);
    let (a, accel_m_s2) = pick(&accel, chunks, 1, STANDARD_GRAVITY, &mut guess.doubts);
    guess.protocol = combine(&gyro[g].0, &accel[a].0);
    guess.gyro_rad_s = gyro_rad_s;
    guess.accel_m_s2 = accel_m_s2;
    guess
}

/// Whether the samples' times are the device's own: a KVH's are its sequence times its
/// configured rate in Formats A and C, which says nothing, and its timestamp in Format B.
fn has_clock(base: &SerialProtocol, chunks: &[Chunk], pass: &Pass) -> bool {
    let SerialProtocol::Kvh1750(k) = base else {
        return true;
    };
    let other = KvhSettings {
        rate_hz: k.rate_hz * 2.0,
        ..k.clone()
    };
    let twice = Pass::run(&SerialProtocol::Kvh1750(other), chunks);
    twice.last_time_s == pass.last_time_s
}

/// The rate a device is set to, from one measured: a round figure within 2 % (devices are set
/// to 100, 125, 200, 250, … samples a second), else three significant figures.
pub(super) fn nominal_rate(measured: f64) -> f64 {
    let decade = 10f64.powf(measured.log10().floor());
    let round = [1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 7.5, 8.0, 10.0]
        .iter()
        .map(|m| m * decade)
        .min_by(|a, b| (a - measured).abs().total_cmp(&(b - measured).abs()))
        .unwrap_or(measured);
    if (round / measured - 1.0).abs() <= 0.02 {
        round
    } else {
        // Three significant figures, by a power of ten that is exact (333.3: 333, not
        // 333.00000000000006).
        let digits = 2 - measured.log10().floor() as i32;
        if digits >= 0 {
            let k = 10f64.powi(digits);
            (measured * k).round() / k
        } else {
            let k = 10f64.powi(-digits);
            (measured / k).round() * k
        }
    }
}

/// A setting to try, named as the config writes it.
type Variant = (SerialProtocol, String);

/// The protocol's gyro settings and its accelerometer settings to try, at `rate_hz` (the
/// default where the stream gave none), each list led by the factory setting so that a tie
/// keeps it.
fn variants(base: &SerialProtocol, rate_hz: Option<f64>) -> (Vec<Variant>, Vec<Variant>) {
    match base {
        SerialProtocol::Kvh1750(k) => {
            let k = KvhSettings {
                rate_hz: rate_hz.unwrap_or(k.rate_hz),
                ..k.clone()
            };
            let gyro = [
                (KvhRotation::DeltaRad, "delta_rad"),
                (KvhRotation::DeltaDeg, "delta_deg"),
                (KvhRotation::RateRadS, "rate_rad_s"),
                (KvhRotation::RateDegS, "rate_deg_s"),
            ]
            .map(|(rotation, name)| {
                let s = KvhSettings {
                    rotation,
                    ..k.clone()
                };
                (SerialProtocol::Kvh1750(s), format!("rotation = {name:?}"))
            });
            let accel = [
                (KvhAcceleration::G, "g"),
                (KvhAcceleration::DeltaMS, "delta_m_s"),
            ]
            .map(|(acceleration, name)| {
                let s = KvhSettings {
                    acceleration,
                    ..k.clone()
                };
                (
                    SerialProtocol::Kvh1750(s),
                    format!("acceleration = {name:?}"),
                )
            });
            (gyro.into(), accel.into())
        }
        SerialProtocol::Stim300(st) => {
            let st = Stim300Settings {
                rate_hz: rate_hz.unwrap_or(st.rate_hz),
                ..st.clone()
            };
            let gyro = [
                (GyroOutput::Rate, "rate"),
                (GyroOutput::Increment, "increment"),
            ]
            .map(|(gyro_output, name)| {
                let s = Stim300Settings {
                    gyro_output,
                    ..st.clone()
                };
                (
                    SerialProtocol::Stim300(s),
                    format!("gyro_output = {name:?}"),
                )
            });
            let mut accel = Vec::new();
            for (accel_output, name) in [
                (AccelOutput::Acceleration, "acceleration"),
                (AccelOutput::Increment, "increment"),
            ] {
                for range in [
                    AccelRange::G10,
                    AccelRange::G5,
                    AccelRange::G30,
                    AccelRange::G80,
                ] {
                    let s = Stim300Settings {
                        accel_output,
                        accel_range_g: range,
                        ..st.clone()
                    };
                    let g = u32::from(range);
                    let label = format!("accel_output = {name:?}, accel_range_g = {g}");
                    accel.push((SerialProtocol::Stim300(s), label));
                }
            }
            (gyro.into(), accel)
        }
        SerialProtocol::Text(t) => {
            let gyro = [
                (GyroUnit::DegH, "deg/h"),
                (GyroUnit::RadS, "rad/s"),
                (GyroUnit::DegS, "deg/s"),
            ]
            .map(|(gyro_unit, name)| {
                let s = TextSettings {
                    gyro_unit,
                    ..t.clone()
                };
                (SerialProtocol::Text(s), format!("gyro_unit = {name:?}"))
            });
            let accel =
                [(AccelUnit::MS2, "m/s2"), (AccelUnit::G, "g")].map(|(accel_unit, name)| {
                    let s = TextSettings {
                        accel_unit,
                        ..t.clone()
                    };
                    (SerialProtocol::Text(s), format!("accel_unit = {name:?}"))
                });
            (gyro.into(), accel.into())
        }
    }
}

/// The gyro settings of `gyro` with the accelerometer settings of `accel` (two variants of the
/// same protocol).
fn combine(gyro: &SerialProtocol, accel: &SerialProtocol) -> SerialProtocol {
    match (gyro, accel) {
        (SerialProtocol::Kvh1750(g), SerialProtocol::Kvh1750(a)) => {
            SerialProtocol::Kvh1750(KvhSettings {
                acceleration: a.acceleration,
                ..g.clone()
            })
        }
        (SerialProtocol::Stim300(g), SerialProtocol::Stim300(a)) => {
            SerialProtocol::Stim300(Stim300Settings {
                accel_output: a.accel_output,
                accel_range_g: a.accel_range_g,
                ..g.clone()
            })
        }
        (SerialProtocol::Text(g), SerialProtocol::Text(a)) => SerialProtocol::Text(TextSettings {
            accel_unit: a.accel_unit,
            ..g.clone()
        }),
        _ => gyro.clone(),
    }
}

/// How far `seen` is from `expected`, as `|ln(seen / expected)|` (infinite for 0).
pub(super) fn miss(seen: f64, expected: f64) -> f64 {
    let m = (seen / expected).ln().abs();
    if m.is_finite() { m } else { f64::INFINITY }
}

/// The variant whose magnitude (`which`: 0 the gyro's, 1 the accelerometer's) is nearest
/// `expected`, and that magnitude; a close runner-up or no plausible one is a doubt.
fn pick(
    variants: &[Variant],
    chunks: &[Chunk],
    which: usize,
    expected: f64,
    doubts: &mut Vec<String>,
) -> (usize, f64) {
    let seen: Vec<f64> = variants
        .iter()
        .map(|(p, _)| {
            let norms = Pass::run(p, chunks).norms();
            if which == 0 { norms.0 } else { norms.1 }
        })
        .collect();
    let miss = |v: f64| miss(v, expected);
    let mut order: Vec<usize> = (0..seen.len()).collect();
    order.sort_by(|&a, &b| miss(seen[a]).total_cmp(&miss(seen[b])));
    let best = order[0];
    let what = if which == 0 {
        "the gyro (the Earth's rate)"
    } else {
        "the accelerometer (gravity)"
    };
    if miss(seen[best]) > PLAUSIBLE {
        doubts.push(format!(
            "{what}: no setting reads a still IMU ({:.3e} under {}): moving, or not an IMU; {} is a guess",
            seen[best], variants[best].1, variants[best].1
        ));
    } else if let Some(&next) = order.get(1)
        && miss(seen[next]) - miss(seen[best]) < TELLS_APART
    {
        doubts.push(format!(
            "{what}: {} and {} read alike at this rate; {} is assumed, check the device's setting",
            variants[best].1, variants[next].1, variants[best].1
        ));
    }
    (best, seen[best])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::kvh::{self, KvhFormat};
    use crate::sim::{Grade, ImuSpec, Scenario, Simulator};

    #[test]
    fn rates_are_rounded_to_the_figure_a_device_is_set_to() {
        assert_eq!(nominal_rate(998.7), 1000.0);
        assert_eq!(nominal_rate(2031.0), 2000.0);
        assert_eq!(nominal_rate(124.0), 125.0);
        assert_eq!(nominal_rate(199.0), 200.0);
        assert_eq!(nominal_rate(333.3), 333.0);
        assert_eq!(nominal_rate(3.3333), 3.33);
        assert_eq!(nominal_rate(13612.0), 13600.0);
    }

    /// A still IMU's KVH frames in `format` at `rate_hz` for `seconds`, read every 10 ms as
    /// they came; `clock` scales the samples' times (the Format B timestamp) against the wall.
    fn kvh(format: KvhFormat, rate_hz: f64, seconds: f64, clock: f64) -> Vec<Chunk> {
        let sim = Simulator::new(
            ImuSpec::grade(Grade::Navigation),
            Scenario::still(40.0, 1.0, 1.0, 10.0),
            rate_hz,
            5,
        );
        let settings = KvhSettings {
            rate_hz,
            ..KvhSettings::default()
        };
        let mut chunks: Vec<Chunk> = Vec::new();
        for (i, mut s) in sim.take((seconds * rate_hz) as usize).enumerate() {
            let at_s = ((i as f64 / rate_hz) / 0.01).ceil() * 0.01;
            if chunks.last().is_none_or(|c| c.at_s < at_s) {
                chunks.push(Chunk {
                    at_s,
                    bytes: Vec::new(),
                });
            }
            s.time_s *= clock;
            let out = &mut chunks.last_mut().unwrap().bytes;
            kvh::encode(&s, &settings, format, (i % 128) as u8, out);
        }
        chunks
    }

    #[test]
    fn a_format_b_timestamp_gives_the_rate_and_format_a_the_stream() {
        let b = &sniff(&kvh(KvhFormat::B, 500.0, 2.0, 1.0))[0];
        assert!(b.found(), "{b:?}");
        assert!((b.device_rate_hz.unwrap() - 500.0).abs() < 1e-6, "{b:?}");
        assert!(
            (b.stream_rate_hz.unwrap() / 500.0 - 1.0).abs() < 0.05,
            "{b:?}"
        );
        let SerialProtocol::Kvh1750(k) = &b.protocol else {
            panic!("{b:?}")
        };
        assert_eq!(k.rate_hz, 500.0);
        assert_eq!(k.rotation, KvhRotation::DeltaRad);
        assert!(b.doubts.is_empty(), "{:?}", b.doubts);
        let a = &sniff(&kvh(KvhFormat::A, 250.0, 2.0, 1.0))[0];
        assert_eq!(a.device_rate_hz, None, "{a:?}");
        assert!(matches!(&a.protocol, SerialProtocol::Kvh1750(k) if k.rate_hz == 250.0));
    }

    #[test]
    fn a_rate_not_measured_or_beyond_a_config_s_is_said_and_not_used() {
        // 0.15 s: the second half of the listening is too short for the stream's rate.
        let short = &sniff(&kvh(KvhFormat::A, 1000.0, 0.15, 1.0))[0];
        assert!(short.found() && short.stream_rate_hz.is_none(), "{short:?}");
        assert!(
            short
                .doubts
                .iter()
                .any(|d| d.contains("could not be measured"))
        );
        // A clock a thousand times the wall's: 500 kHz by the timestamps, over MAX_RATE_HZ.
        let fast = &sniff(&kvh(KvhFormat::B, 500.0, 0.15, 1e-3))[0];
        assert!(fast.device_rate_hz.unwrap() > MAX_RATE_HZ, "{fast:?}");
        assert_eq!(fast.rate_hz(), None);
        assert!(matches!(&fast.protocol, SerialProtocol::Kvh1750(k) if k.rate_hz == 1000.0));
    }

    #[test]
    fn an_empty_stream_names_nothing() {
        let guesses = sniff(&[]);
        assert_eq!(guesses.len(), 3);
        assert!(guesses.iter().all(|g| !g.found() && g.bytes == 0));
    }
}
