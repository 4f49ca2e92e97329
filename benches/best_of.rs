//! The KVH goals measured so that other jobs on a shared 2-core machine do not blur them:
//! criterion reports means, which a busy neighbour inflates; this alternates the CRC alone, the
//! decode, and the daemon's whole per-sample path (decode, calibrate, accumulate) over the same
//! 10 000 frames, many times, and keeps the fastest run of each (docs/BENCHMARKS.md).
//!
//!     cargo bench --bench best_of

mod common;

use common::{FRAMES, calibration, sample};
use std::hint::black_box;
use std::time::Instant;

use bytes::BytesMut;
use gyrolat::estimator::{Estimator, EstimatorConfig};
use gyrolat::frame::{Record, SerialCodec, SerialProtocol, crc32_mpeg2, kvh};
use gyrolat::sample::Sample;
use tokio_util::codec::Decoder;

const ROUNDS: usize = 400;
/// Samples averaged at a time, as the daemon's sources batch them.
const BATCH: usize = gyrolat::source::BATCH;

fn main() {
    let settings = kvh::KvhSettings::default();
    let mut bytes = Vec::with_capacity(FRAMES * kvh::LEN_FORMAT_A);
    for i in 0..FRAMES {
        kvh::encode(
            &sample(i),
            &settings,
            kvh::KvhFormat::A,
            (i % 128) as u8,
            &mut bytes,
        );
    }
    let protocol = SerialProtocol::Kvh1750(settings);
    let calibration = calibration();
    // The estimator as it runs for hours: a full 300 s window of blocks already held, so that
    // block closes cost what they cost in steady state, not in the first seconds.
    let warm = {
        let mut est = Estimator::new(EstimatorConfig::default()).with_calibration(calibration);
        let mut codec = SerialCodec::new(&protocol);
        for _ in 0..31 {
            let mut buf = BytesMut::from(&bytes[..]);
            loop {
                match codec.decode(&mut buf) {
                    Ok(Some(Record::Sample(ref s))) => est.push(s),
                    Ok(Some(Record::Bit(_))) => {}
                    _ => break,
                }
            }
        }
        assert!(est.blocks_held() >= 300, "{}", est.blocks_held());
        est
    };
    let (mut crc_s, mut decode_s, mut full_s) = (f64::MAX, f64::MAX, f64::MAX);
    for _ in 0..ROUNDS {
        let t = Instant::now();
        let x = bytes.chunks(kvh::LEN_FORMAT_A).fold(0u32, |x, f| {
            x ^ crc32_mpeg2(&black_box(f)[..kvh::LEN_FORMAT_A - 4])
        });
        black_box(x);
        crc_s = crc_s.min(t.elapsed().as_secs_f64());

        let mut codec = SerialCodec::new(&protocol);
        let mut buf = BytesMut::from(&bytes[..]);
        let t = Instant::now();
        let mut n = 0;
        // Borrow the record where decode left it: moving it out first costs a copy that belongs
        // to no stage.
        loop {
            match codec.decode(&mut buf) {
                Ok(Some(Record::Sample(ref s))) => {
                    black_box(s);
                }
                Ok(Some(Record::Bit(_))) => {}
                _ => break,
            }
            n += 1;
        }
        decode_s = decode_s.min(t.elapsed().as_secs_f64());
        assert_eq!(n, FRAMES);

        let mut codec = SerialCodec::new(&protocol);
        let mut buf = BytesMut::from(&bytes[..]);
        let mut est = warm.clone();
        // As the daemon does it: records decoded in batches, each batch averaged in one go.
        let mut batch: Vec<Sample> = Vec::with_capacity(BATCH);
        let t = Instant::now();
        loop {
            match codec.decode(&mut buf) {
                Ok(Some(Record::Sample(s))) => {
                    batch.push(s);
                    if batch.len() == BATCH {
                        est.extend(&batch);
                        batch.clear();
                    }
                }
                Ok(Some(Record::Bit(_))) => {}
                _ => break,
            }
        }
        est.extend(&batch);
        full_s = full_s.min(t.elapsed().as_secs_f64());
        black_box(est.estimate());
    }
    let rate = |s: f64| FRAMES as f64 / s / 1e6;
    println!("KVH Format A, {FRAMES} frames, best of {ROUNDS}:");
    println!(
        "  CRC alone                    {:7.1} µs  {:6.1} M frames/s",
        crc_s * 1e6,
        rate(crc_s)
    );
    println!(
        "  decode                       {:7.1} µs  {:6.1} M frames/s  {:.2}× the CRC's time",
        decode_s * 1e6,
        rate(decode_s),
        decode_s / crc_s
    );
    println!(
        "  decode+calibrate+accumulate  {:7.1} µs  {:6.1} M frames/s  {:.2}× the CRC's time",
        full_s * 1e6,
        rate(full_s),
        full_s / crc_s
    );
}
