//! Decode throughput for the serial protocols, with the CRC alone over the same bytes as the
//! yardstick (docs/BENCHMARKS.md, "Decoding").
//!
//!     cargo bench --bench decode
//!
//! Each protocol gets a group with the same stream of frames, built once:
//!
//! - `crc_alone`: CRC-32/MPEG-2 of each frame's covered bytes (the least any checked decoder
//!   must do), summed so nothing is optimised away;
//! - `crc_whole_buffer`: one CRC over the whole stream, the crate's best case;
//! - `decode`: [`SerialCodec`] over a `BytesMut`, every sample handed to a [`Stage`].
//!
//! - `decode_calibrate_accumulate`: the same, every sample pushed into the daemon's
//!   [`Estimator`] with a full (non-identity) calibration, in batches: the daemon's whole
//!   per-sample path;
//! - `decode_calibrate_accumulate_fused`: the bytes straight into the pipeline,
//!   [`Pipeline::feed_serial`], no batch (`gyrolat replay`, the evaluation).
//!
//! Stages are the extension point: `decode` runs [`Discard`], the full path an [`Estimator`].

mod common;

use common::{FRAMES, calibration, kvh_bytes, sample};
use std::hint::black_box;
use std::time::Duration;

use bytes::BytesMut;
use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use gyrolat::estimator::{Estimator, EstimatorConfig};
use gyrolat::frame::{Record, SerialCodec, SerialProtocol, crc32_mpeg2, kvh, stim300};
use gyrolat::pipeline::Pipeline;
use gyrolat::sample::Sample;
use tokio_util::codec::Decoder;

/// What happens to each decoded sample.
trait Stage {
    fn push(&mut self, sample: &Sample);
    /// The end of the stream (inside the timed part).
    fn finish(&mut self) {}
}

/// The decode-only stage: keeps each sample alive, nothing more.
struct Discard;

impl Stage for Discard {
    #[inline]
    fn push(&mut self, sample: &Sample) {
        black_box(sample);
    }
}

/// The daemon's path: samples gathered into batches as its sources do, each batch calibrated
/// (in the sums) and accumulated in one go.
struct Averaging {
    estimator: Estimator,
    batch: Vec<Sample>,
}

impl Stage for Averaging {
    #[inline]
    fn push(&mut self, sample: &Sample) {
        self.batch.push(*sample);
        if self.batch.len() == gyrolat::source::BATCH {
            self.estimator.extend(&self.batch);
            self.batch.clear();
        }
    }

    fn finish(&mut self) {
        self.estimator.extend(&self.batch);
        self.batch.clear();
        black_box(self.estimator.estimate());
    }
}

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
        .map(|i| (i * kvh::LEN_FORMAT_A, kvh::LEN_FORMAT_A - 4))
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
    let layout = stim300::Layout::of(id).expect("a known id");
    let mut bytes = Vec::with_capacity(FRAMES * (layout.frame_len() + 2));
    let mut covered = Vec::with_capacity(FRAMES);
    for i in 0..FRAMES {
        let at = bytes.len();
        stim300::encode(&sample(i), &settings, id, i as u8, true, &mut bytes).expect("a known id");
        covered.push((at, layout.frame_len() - 4));
    }
    Stream {
        name: "stim300_0x93",
        protocol: SerialProtocol::Stim300(settings),
        bytes,
        covered,
    }
}

/// Decodes the whole stream, handing every sample to `stage`; returns the records seen.
fn pipeline<S: Stage>(codec: &mut SerialCodec, buf: &mut BytesMut, stage: &mut S) -> usize {
    let mut n = 0;
    loop {
        // Borrow the sample where decode left it: moving the record out first costs a copy
        // (and a store-forwarding stall) that belongs to no stage.
        match codec.decode(buf) {
            Ok(Some(Record::Sample(ref sample))) => stage.push(sample),
            Ok(Some(Record::Bit(_))) => {}
            _ => {
                stage.finish();
                return n;
            }
        }
        n += 1;
    }
}

fn bench_pipeline<S: Stage>(
    group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    stream: &Stream,
    mut make_stage: impl FnMut() -> S,
) {
    group.bench_function(name, |b| {
        b.iter_batched_ref(
            || {
                (
                    SerialCodec::new(&stream.protocol),
                    BytesMut::from(&stream.bytes[..]),
                    make_stage(),
                )
            },
            |(codec, buf, stage)| {
                let n = pipeline(codec, buf, stage);
                assert_eq!(n, FRAMES);
            },
            BatchSize::LargeInput,
        )
    });
}

fn bench_protocol(c: &mut Criterion, stream: &Stream) {
    let mut group = c.benchmark_group(stream.name);
    group.throughput(Throughput::Elements(FRAMES as u64));
    group.bench_function("crc_alone", |b| {
        b.iter(|| {
            let bytes = black_box(&stream.bytes[..]);
            stream
                .covered
                .iter()
                .fold(0u32, |x, &(at, len)| x ^ crc32_mpeg2(&bytes[at..at + len]))
        })
    });
    group.bench_function("crc_whole_buffer", |b| {
        b.iter(|| crc32_mpeg2(black_box(&stream.bytes[..])))
    });
    bench_pipeline(&mut group, "decode", stream, || Discard);
    bench_pipeline(&mut group, "decode_calibrate_accumulate", stream, || {
        Averaging {
            estimator: Estimator::new(EstimatorConfig::default()).with_calibration(calibration()),
            batch: Vec::with_capacity(gyrolat::source::BATCH),
        }
    });
    group.bench_function("decode_calibrate_accumulate_fused", |b| {
        b.iter_batched_ref(
            || {
                (
                    SerialCodec::new(&stream.protocol),
                    BytesMut::from(&stream.bytes[..]),
                    Pipeline::new(calibration(), EstimatorConfig::default()),
                )
            },
            |(codec, buf, pipeline)| {
                pipeline.feed_serial(codec, buf);
                assert_eq!(codec.counts().good, FRAMES as u64);
                black_box(pipeline.estimate());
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
