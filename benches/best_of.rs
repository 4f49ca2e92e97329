//! The KVH goals measured so that other jobs on a shared 2-core machine do not blur them:
//! criterion reports means, which a busy neighbour inflates; this alternates every stage over
//! the same 10 000 frames, many times, and keeps the fastest run of each (docs/BENCHMARKS.md).
//!
//!     cargo bench --bench best_of
//!
//! Stages, each from a fresh decoder over the same bytes, into a copy of one warm pipeline:
//!
//! - the yardstick, the CRC alone: CRC-32/MPEG-2 of each frame's 32 covered bytes, in a plain
//!   loop (the first version passed each frame through `black_box`, which cost 3 % more);
//! - `decode`: `SerialCodec` as `tokio_util::codec::Decoder`, one record per call (the daemon's
//!   serial source, through `FramedRead`);
//! - batches: `decode` into batches of 512 records, each batch fed to the `Pipeline`
//!   (calibration in the sums, the estimator), as the daemon's source and core hand them over;
//! - `Pipeline::feed_serial`: the bytes straight into the pipeline, the KVH's steady state summed
//!   from the frames (`gyrolat replay`, the evaluation);
//! - the pipeline alone over the same records, already decoded.
//!
//! Every way in must give the same estimate, bit for bit: it is asserted on every round.

mod common;

use common::{FRAMES, calibration, kvh_bytes};
use std::hint::black_box;
use std::time::Instant;

use bytes::BytesMut;
use gyrolat::estimator::EstimatorConfig;
use gyrolat::frame::{Record, SerialCodec, SerialProtocol, crc32_mpeg2, kvh};
use gyrolat::pipeline::Pipeline;
use tokio_util::codec::Decoder;

const ROUNDS: usize = 400;
/// Samples averaged at a time, as the daemon's sources batch them.
const BATCH: usize = gyrolat::source::BATCH;
const COVERED: usize = kvh::LEN_FORMAT_A - 4;

/// The CRC of every frame.
#[inline(never)]
fn crc_loop(bytes: &[u8]) -> u32 {
    bytes
        .chunks_exact(kvh::LEN_FORMAT_A)
        .fold(0, |x, f| x ^ crc32_mpeg2(&f[..COVERED]))
}

/// Fastest run of each stage, seconds.
#[derive(Default)]
struct Best([f64; 5]);

impl Best {
    fn time(&mut self, stage: usize, f: impl FnOnce()) {
        let t = Instant::now();
        f();
        let s = t.elapsed().as_secs_f64();
        if self.0[stage] == 0.0 || s < self.0[stage] {
            self.0[stage] = s;
        }
    }
}

fn main() {
    let settings = kvh::KvhSettings::default();
    let bytes = kvh_bytes(&settings);
    let protocol = SerialProtocol::Kvh1750(settings);
    // The pipeline as it runs for hours: a full 300 s window of blocks already held, so that
    // block closes cost what they cost in steady state, not in the first seconds.
    let warm = {
        let mut p = Pipeline::new(calibration(), EstimatorConfig::default());
        for _ in 0..31 {
            let mut codec = SerialCodec::new(&protocol);
            p.feed_serial(&mut codec, &mut BytesMut::from(&bytes[..]));
        }
        assert!(p.estimate().window_s >= 299.0, "{:?}", p.estimate());
        p
    };
    let decoded: Vec<Record> = {
        let mut codec = SerialCodec::new(&protocol);
        let mut buf = BytesMut::from(&bytes[..]);
        std::iter::from_fn(|| codec.decode(&mut buf).unwrap()).collect()
    };
    let mut best = Best::default();
    for _ in 0..ROUNDS {
        best.time(0, || {
            black_box(crc_loop(black_box(&bytes)));
        });

        let mut codec = SerialCodec::new(&protocol);
        let mut buf = BytesMut::from(&bytes[..]);
        best.time(1, || {
            // Borrow the record where decode left it: moving it out first costs a copy that
            // belongs to no stage.
            while let Ok(Some(ref r)) = codec.decode(&mut buf) {
                black_box(r);
            }
        });
        assert_eq!(codec.counts().good, FRAMES as u64);

        let mut codec = SerialCodec::new(&protocol);
        let mut buf = BytesMut::from(&bytes[..]);
        let mut pipeline = warm.clone();
        let mut batch: Vec<Record> = Vec::with_capacity(BATCH);
        best.time(2, || {
            while let Ok(Some(r)) = codec.decode(&mut buf) {
                batch.push(r);
                if batch.len() == BATCH {
                    pipeline.feed(&batch);
                    batch.clear();
                }
            }
            pipeline.feed(&batch);
        });
        let batches = pipeline.estimate();

        let mut codec = SerialCodec::new(&protocol);
        let mut buf = BytesMut::from(&bytes[..]);
        let mut pipeline = warm.clone();
        best.time(3, || pipeline.feed_serial(&mut codec, &mut buf));
        assert!(buf.is_empty());
        assert_eq!(codec.counts().good, FRAMES as u64);
        // The same result, bit for bit, whichever way in.
        assert_eq!(pipeline.estimate(), batches);

        let mut pipeline = warm.clone();
        best.time(4, || pipeline.feed(&decoded));
        assert_eq!(pipeline.estimate(), batches);
    }
    let yardstick = best.0[0];
    println!("KVH Format A, {FRAMES} frames, best of {ROUNDS}:");
    let names = [
        "CRC alone",
        "decode (Decoder::decode)",
        "decode+calibrate+accumulate, batches",
        "decode+calibrate+accumulate, feed_serial",
        "calibrate+accumulate alone (decoded records)",
    ];
    for (name, s) in names.iter().zip(best.0) {
        println!(
            "  {name:46} {:7.1} µs  {:6.1} M frames/s  {:.2}× the CRC's time",
            s * 1e6,
            FRAMES as f64 / s / 1e6,
            s / yardstick
        );
    }
}
