//! What the benchmarks share: the input samples, the KVH stream and the calibration.
#![allow(dead_code)]

use gyrolat::Calibration;
use gyrolat::Sample;
use gyrolat::frame::kvh;
use nalgebra::Vector3;

/// One KVH Format A frame, bytes.
pub const KVH_LEN: usize = kvh::KvhFormat::A.frame_len();

/// CRC-32/MPEG-2, as the core's decoder computes it (the `crc` crate, a 16-table slice): the
/// yardstick the decoders are measured against.
pub fn crc32_mpeg2(bytes: &[u8]) -> u32 {
    const CRC: crc::Crc<u32, crc::Table<16>> =
        crc::Crc::<u32, crc::Table<16>>::new(&crc::CRC_32_MPEG_2);
    CRC.checksum(bytes)
}

/// Frames per stream: 10 000 KVH frames are 360 kB, which stays in L2 like a serial buffer does.
pub const FRAMES: usize = 10_000;

/// Slowly varying rates and forces near the Earth-rate level, so the floats are not all alike.
pub fn sample(i: usize) -> Sample {
    let x = i as f64 * 1e-3;
    Sample::new(
        x,
        1e-3,
        Vector3::new(7.29e-5 * x.cos(), 1e-6 * x.sin(), -3e-5),
        Vector3::new(0.01 * x.sin(), -0.02, 9.81 + 1e-4 * x.cos()),
    )
}

/// The KVH input: [`FRAMES`] Format A frames of [`sample`]s with default settings, in sequence.
pub fn kvh_bytes(settings: &kvh::KvhSettings) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(FRAMES * KVH_LEN);
    for i in 0..FRAMES {
        kvh::encode(
            &sample(i),
            settings,
            kvh::KvhFormat::A,
            (i % 128) as u8,
            &mut bytes,
        );
    }
    bytes
}

/// A calibration with every term set, so that none is skipped.
pub fn calibration() -> Calibration {
    Calibration::from_config(
        [0.02, -0.01, 0.03],
        [
            [1.0002, 0.0001, -0.0002],
            [0.0, 0.9998, 0.0003],
            [0.0001, 0.0, 1.0001],
        ],
        [0.001, -0.002, 0.0005],
        [
            [0.9999, 0.0, 0.0002],
            [0.0001, 1.0003, 0.0],
            [0.0, -0.0002, 1.0],
        ],
    )
}
