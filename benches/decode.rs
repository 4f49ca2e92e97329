//! Decode throughput for the serial protocols, with the CRC alone over the same bytes as the
//! yardstick (docs/BENCHMARKS.md, "Decoding").
//!
//!     cargo bench --bench decode
//!
//! Each protocol gets a group with the same stream of frames, built once:
//!
//! - `crc_alone`: CRC-32/MPEG-2 of each frame's covered bytes (the least any checked decoder
//!   must do), summed so nothing is optimised away;
//! - `decode`: [`SerialCodec::records`] over a `BytesMut`, every record kept alive;
//! - `decode_estimate`: the same records fed to an [`Estimator`] with a full (non-identity)
//!   calibration and a warm 300 s window: the one path from bytes to estimate, which the
//!   daemon, `gyrolat replay` and the evaluation all take;
//! - `estimate_alone`: the estimator over the same records, already decoded.

mod common;

use common::{FRAMES, calibration, kvh_bytes, sample};
use std::hint::black_box;
use std::time::Duration;

use bytes::BytesMut;
use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use gyrolat::Record;
use gyrolat::estimator::{Estimator, EstimatorConfig};
use gyrolat::frame::{SerialCodec, SerialProtocol, kvh, stim300};

/// A protocol's benchmark input.
struct Stream {
    name: &'static str,
    protocol: SerialProtocol,
    bytes: Vec<u8>,
    /// (offset, covered length) of each frame's CRC-covered bytes.
    covered: Vec<(usize, usize)>,
}

fn kvh_stream() -> Stream {
    let settings = kvh::KvhSettings::default();
    let bytes = kvh_bytes(&settings);
    let covered = (0..FRAMES)
        .map(|i| (i * common::KVH_LEN, common::KVH_LEN - 4))
        .collect();
    Stream {
        name: "kvh_format_a",
        protocol: SerialProtocol::Kvh1750(settings),
        bytes,
        covered,
    }
}

fn stim_stream() -> Stream {
    let settings = stim300::Stim300Settings::default();
    let id = 0x93; // rate + accel + incl, the usual navigation setting: 38 bytes
    let mut bytes = Vec::with_capacity(FRAMES * 40);
    let mut covered = Vec::with_capacity(FRAMES);
    for i in 0..FRAMES {
        let at = bytes.len();
        stim300::encode(
            &sample(i),
            &settings,
            id,
            i as u8,
            stim300::LineEnd::CrLf,
            &mut bytes,
        )
        .expect("a known id");
        // All but the CRC and the CR LF.
        covered.push((at, bytes.len() - at - 4 - 2));
    }
    Stream {
        name: "stim300_0x93",
        protocol: SerialProtocol::Stim300(settings),
        bytes,
        covered,
    }
}

/// The estimator as it runs for hours: a full 300 s window of blocks already held, so that
/// block closes cost what they cost in steady state, not in the first seconds.
fn warm_estimator(stream: &Stream) -> Estimator {
    let mut estimator = Estimator::new(EstimatorConfig::default()).with_calibration(calibration());
    while estimator.estimate().window_s < 299.0 {
        let mut codec = SerialCodec::new(&stream.protocol);
        estimator.feed(codec.records(&mut BytesMut::from(&stream.bytes[..])));
    }
    estimator
}

fn bench_protocol(c: &mut Criterion, stream: &Stream) {
    let mut group = c.benchmark_group(stream.name);
    group.throughput(Throughput::Elements(FRAMES as u64));
    group.bench_function("crc_alone", |b| {
        b.iter(|| {
            let bytes = black_box(&stream.bytes[..]);
            stream.covered.iter().fold(0u32, |x, &(at, len)| {
                x ^ common::crc32_mpeg2(&bytes[at..at + len])
            })
        })
    });
    group.bench_function("decode", |b| {
        b.iter_batched_ref(
            || {
                (
                    SerialCodec::new(&stream.protocol),
                    BytesMut::from(&stream.bytes[..]),
                )
            },
            |(codec, buf)| {
                for r in codec.records(buf) {
                    black_box(&r);
                }
                assert_eq!(codec.counts().good, FRAMES as u64);
            },
            BatchSize::LargeInput,
        )
    });
    let warm = warm_estimator(stream);
    group.bench_function("decode_estimate", |b| {
        b.iter_batched_ref(
            || {
                (
                    SerialCodec::new(&stream.protocol),
                    BytesMut::from(&stream.bytes[..]),
                    warm.clone(),
                )
            },
            |(codec, buf, estimator)| {
                estimator.feed(codec.records(buf));
                assert_eq!(codec.counts().good, FRAMES as u64);
                black_box(estimator.estimate());
            },
            BatchSize::LargeInput,
        )
    });
    let decoded: Vec<Record> = {
        let mut codec = SerialCodec::new(&stream.protocol);
        codec
            .records(&mut BytesMut::from(&stream.bytes[..]))
            .collect()
    };
    group.bench_function("estimate_alone", |b| {
        b.iter_batched_ref(
            || warm.clone(),
            |estimator| {
                estimator.feed(&decoded);
                black_box(estimator.estimate());
            },
            BatchSize::LargeInput,
        )
    });
    group.finish();
}

fn decode(c: &mut Criterion) {
    bench_protocol(c, &kvh_stream());
    bench_protocol(c, &stim_stream());
}

criterion_group! {
    name = benches;
    // No plots: criterion would draw them with plotters, whose fonts the evaluation registers itself.
    config = Criterion::default().measurement_time(Duration::from_secs(5)).without_plots();
    targets = decode
}
criterion_main!(benches);
