//! A contention-proof check of the KVH decode goal (docs/BENCHMARKS.md): criterion reports
//! means, which another job on a two-core machine inflates; this alternates the CRC alone and
//! the whole decode over the same 10 000 frames 400 times and keeps the fastest run of each.
//! Ignored by default (it measures, it does not test); run it with
//!
//!     cargo test --release --test frames_throughput -- --ignored --nocapture

use std::hint::black_box;
use std::time::Instant;

use bytes::BytesMut;
use gyrolat::frame::{Record, SerialCodec, SerialProtocol, crc32_mpeg2, kvh};
use gyrolat::sample::Sample;
use nalgebra::Vector3;
use tokio_util::codec::Decoder;

const FRAMES: usize = 10_000;
const ROUNDS: usize = 400;

#[test]
#[ignore = "a measurement; run with --release --ignored --nocapture"]
fn kvh_decode_against_crc_alone() {
    let settings = kvh::KvhSettings::default();
    let mut bytes = Vec::with_capacity(FRAMES * kvh::LEN_FORMAT_A);
    for i in 0..FRAMES {
        let x = i as f64 * 1e-3;
        let s = Sample::new(
            x,
            1e-3,
            Vector3::new(7.29e-5 * x.cos(), 1e-6 * x.sin(), -3e-5),
            Vector3::new(0.01 * x.sin(), -0.02, 9.81),
        );
        kvh::encode(
            &s,
            &settings,
            kvh::KvhFormat::A,
            (i % 128) as u8,
            &mut bytes,
        );
    }
    let protocol = SerialProtocol::Kvh1750(settings);
    let (mut crc_s, mut decode_s) = (f64::MAX, f64::MAX);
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
    }
    println!(
        "KVH Format A, {FRAMES} frames, best of {ROUNDS}: CRC alone {:.1} µs ({:.1} M frames/s), \
         decode {:.1} µs ({:.1} M frames/s): decode takes {:.2}× the CRC's time",
        crc_s * 1e6,
        FRAMES as f64 / crc_s / 1e6,
        decode_s * 1e6,
        FRAMES as f64 / decode_s / 1e6,
        decode_s / crc_s
    );
}
