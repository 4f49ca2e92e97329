use bytes::BytesMut;
use nalgebra::Vector3;
use proptest::prelude::*;

use super::settings::*;
use super::wire::*;
use super::*;
use crate::sample::{DeviceStatus, Record, Sample};

/// The real Format A frame from PROTOCOLS.md, "A real frame" (TRECVT/ros_kvh1750 `test/utest.cpp`,
/// case "basic"): delta angles in rad at a high rate.
const REAL_A: [u8; 36] = [
    0xFE, 0x81, 0xFF, 0x55, // header, Format A
    0xB3, 0xD0, 0xBB, 0xE7, // rotation X, f32 -9.71993e-08
    0x32, 0x19, 0x3E, 0xF4, // rotation Y,  8.92009e-09
    0x30, 0xAC, 0x19, 0xA5, // rotation Z,  1.25219e-09
    0xBA, 0x8F, 0x78, 0xD6, // acceleration X, -0.00109460 g
    0x3A, 0x29, 0x05, 0x94, // acceleration Y,  0.000644767 g
    0x3F, 0x7E, 0xCB, 0xD4, // acceleration Z,  0.995298 g
    0x77, // status: all six channels valid
    0x68, // sequence 104
    0x00, 0x1D, // temperature 29 °C
    0xAD, 0xC5, 0xF6, 0x51, // CRC-32/MPEG-2 over bytes 0..32
];

/// Same driver, case "early": gyros not yet valid (status 0x70), sequence 31.
const REAL_EARLY: [u8; 36] = [
    0xFE, 0x81, 0xFF, 0x55, 0x3B, 0x04, 0x1F, 0x78, 0xB9, 0xB9, 0x66, 0x13, 0xBA, 0x23, 0x4B, 0x38,
    0xBB, 0x7C, 0x04, 0x10, 0xB8, 0xDE, 0xF4, 0x80, 0x3F, 0x7F, 0x4B, 0x7B, 0x70, 0x1F, 0x00, 0x1D,
    0xF1, 0x2F, 0xB6, 0xEE,
];

/// Same driver, case "bad_crc": a frame whose CRC does not match.
const REAL_BAD_CRC: [u8; 36] = [
    0xFE, 0x81, 0xFF, 0x55, 0xB4, 0x6B, 0x86, 0xC6, 0xB4, 0x4F, 0x5B, 0x83, 0xB4, 0x10, 0x6D, 0x09,
    0xBB, 0x71, 0x3C, 0xB7, 0xBB, 0xAB, 0xD9, 0x14, 0x3F, 0x7E, 0x31, 0x9A, 0x77, 0x69, 0x00, 0x1D,
    0x95, 0xBB, 0xDB, 0x4F,
];

/// The manual's normal extended BIT message (1775 manual, "Extended BIT Status
/// Information"): six 0x7F bytes, checksum 0x23.
const BIT_NORMAL: [u8; 11] = [
    0xFE, 0x81, 0x00, 0xAA, 0x7F, 0x7F, 0x7F, 0x7F, 0x7F, 0x7F, 0x23,
];

/// The manual's sample BIT,2 output (56-0298 §5.3.2): byte 6 = 0x37, magnetometer offset and
/// GCB Y voltage failed; checksum 0xDA.
const BIT2_SAMPLE: [u8; 13] = [
    0xFE, 0x81, 0x00, 0xAB, 0x7F, 0x7F, 0x7F, 0x7F, 0x7F, 0x7F, 0x37, 0x7F, 0xDA,
];

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs().max(1e-300)
}

fn decode_all(codec: &mut KvhCodec, bytes: &[u8]) -> Vec<Record> {
    let mut buf = BytesMut::from(bytes);
    let mut out = Vec::new();
    while let Some(r) = codec.decode_eof(&mut buf) {
        out.push(r);
    }
    assert!(buf.is_empty());
    out
}

fn samples(records: &[Record]) -> Vec<Sample> {
    records
        .iter()
        .filter_map(|r| match r {
            Record::Sample(s) => Some(*s),
            Record::SelfTest { .. } => None,
        })
        .collect()
}

#[test]
fn real_frame_decodes_to_the_listed_values() {
    let KvhMessage::Imu(f) = parse(&REAL_A).unwrap() else {
        panic!("not an IMU frame")
    };
    assert_eq!(f.format, KvhFormat::A);
    let rot = [-9.71993e-08, 8.92009e-09, 1.25219e-09];
    let acc = [-0.00109460, 0.000644767, 0.995298];
    for i in 0..3 {
        assert!(
            close(f64::from(f.rotation[i]), rot[i], 1e-5),
            "{:?}",
            f.rotation
        );
        assert!(close(f64::from(f.acceleration[i]), acc[i], 1e-5));
    }
    assert_eq!(f.status, 0x77);
    assert_eq!(f.sequence, 104);
    assert_eq!(f.temperature, Some(29));
    assert_eq!(f.crc, 0xADC5_F651);
    assert_eq!(crc32_of(&REAL_A[..32]), 0xADC5_F651);

    // Through the codec, in SI units: delta rad × rate, g × 9.80665.
    let settings = KvhSettings::default();
    let mut codec = KvhCodec::new(&settings);
    let out = samples(&decode_all(&mut codec, &REAL_A));
    assert_eq!(out.len(), 1);
    let s = out[0];
    assert!(close(s.gyro.x, -9.71993e-08 * 1000.0, 1e-5));
    assert!(close(s.accel.z, 0.995298 * 9.80665, 1e-5));
    assert_eq!(s.dt_s, 1e-3);
    assert!(close(s.time_s, 0.104, 1e-12));
    assert!(s.status.all_valid());
    assert_eq!(s.status.raw, 0x77);
    assert_eq!(codec.counts().good, 1);
}

fn crc32_of(b: &[u8]) -> u32 {
    super::super::crc32_mpeg2(b)
}

#[test]
fn every_one_bit_flip_fails_the_crc() {
    for byte in 0..REAL_A.len() {
        for bit in 0..8 {
            let mut f = REAL_A.to_vec();
            f[byte] ^= 1 << bit;
            // A flip in the header may make another header (0x55 → 0x57 is Format C, which
            // needs two more bytes): so judge it in a stream, followed by a good frame.
            f.extend_from_slice(&REAL_A);
            let header_broken = HEADERS.iter().all(|h| !f.starts_with(h));
            match parse(&f) {
                Err(KvhError::Crc { .. }) => assert!(!header_broken),
                Err(KvhError::NoHeader) => assert!(header_broken && byte < 4),
                other => panic!("flip {byte}.{bit} gave {other:?}"),
            }
            // The codec counts it, skips its bytes and still finds the good frame after it.
            let mut codec = KvhCodec::new(&KvhSettings::default());
            let out = samples(&decode_all(&mut codec, &f));
            assert_eq!(out.len(), 1, "flip {byte}.{bit}");
            let c = codec.counts();
            assert_eq!(c.good, 1);
            assert_eq!(c.garbage_bytes, 36);
            assert_eq!(c.crc, u64::from(!header_broken), "flip {byte}.{bit}");
        }
    }
}

#[test]
fn early_frame_has_invalid_gyros() {
    let mut codec = KvhCodec::new(&KvhSettings::default());
    let out = samples(&decode_all(&mut codec, &REAL_EARLY));
    assert_eq!(out.len(), 1);
    assert_eq!(out[0].status.gyro_valid(), [false; 3]);
    assert_eq!(out[0].status.accel_valid(), [true; 3]);
    assert!(!out[0].status.all_valid());
}

#[test]
fn the_drivers_bad_crc_frame_is_rejected() {
    assert!(matches!(parse(&REAL_BAD_CRC), Err(KvhError::Crc { .. })));
}

#[test]
fn bit_report_lists_failed_tests() {
    let report = BitReport::new(BitMessage::Bit, &[0x77, 0x7F, 0x7B, 0x7F, 0x7F, 0x7F]);
    assert!(!report.ok);
    assert_eq!(report.failed_tests().collect::<Vec<_>>(), vec![3, 18]);
    assert!(BitReport::new(BitMessage::Bit2, &[0x7F; 8]).ok);
    // A short report is padded with zeros: failed, not passed.
    assert!(!BitReport::new(BitMessage::Bit2, &[0x7F; 6]).ok);
}

/// PROTOCOLS.md's real frame with gyro Z flagged invalid (status `0x73`) at 71 °C, its CRC
/// made again.
fn gyro_z_invalid_at_71_c(sequence: u8) -> Vec<u8> {
    let mut f = REAL_A.to_vec();
    f[28] = 0x73;
    f[29] = sequence;
    f[30..32].copy_from_slice(&71i16.to_be_bytes());
    let crc = crc32_of(&f[..32]);
    f[32..].copy_from_slice(&crc.to_be_bytes());
    f
}

#[test]
fn the_device_names_an_invalid_channel_its_temperature_and_a_failed_bit() {
    let mut codec = KvhCodec::new(&KvhSettings::default());
    let mut bytes = gyro_z_invalid_at_71_c(0);
    bytes.extend_from_slice(&BIT2_SAMPLE);
    decode_all(&mut codec, &bytes);
    let d = codec.health().report();
    assert_eq!(d.kind, "kvh1750");
    assert_eq!(d.invalid, ["gyro_z"]);
    assert_eq!((d.status_word, d.temperature_c), (Some(0x73), Some(71.0)));
    assert!(d.conditions.is_empty() && d.temperatures_c.is_none());
    let bit = d.bit.unwrap();
    assert_eq!((bit.passed, bit.message.as_str()), (false, "bit2"));
    assert_eq!(bit.failed_tests, [51, 54]);

    // Valid again for over a second of the device's time (1000 frames at 1 kHz): no channel is
    // named, the temperature is the latest, and a passing BIT replaces the failed one.
    let mut bytes = Vec::new();
    for k in 1..=1100u32 {
        let mut f = REAL_A.to_vec();
        f[29] = (k % 128) as u8;
        let crc = crc32_of(&f[..32]);
        f[32..].copy_from_slice(&crc.to_be_bytes());
        bytes.extend_from_slice(&f);
    }
    bytes.extend_from_slice(&BIT_NORMAL);
    decode_all(&mut codec, &bytes);
    let d = codec.health().report();
    assert!(d.invalid.is_empty(), "{:?}", d.invalid);
    assert_eq!((d.status_word, d.temperature_c), (Some(0x77), Some(29.0)));
    assert!(d.bit.unwrap().passed);
}

#[test]
fn bit_messages_are_recognised() {
    let mut codec = KvhCodec::new(&KvhSettings::default());
    let mut bytes = BIT_NORMAL.to_vec();
    bytes.extend_from_slice(&BIT2_SAMPLE);
    let out = decode_all(&mut codec, &bytes);
    assert_eq!(
        out,
        [
            Record::SelfTest { passed: true },
            Record::SelfTest { passed: false }
        ]
    );
    let KvhMessage::Bit(a) = parse(&BIT_NORMAL).unwrap() else {
        panic!()
    };
    assert!(a.ok);
    assert_eq!(a.message, BitMessage::Bit);
    assert_eq!(a.results(), &[0x7F; 6]);
    let KvhMessage::Bit(b) = parse(&BIT2_SAMPLE).unwrap() else {
        panic!()
    };
    assert!(!b.ok);
    assert_eq!(b.message, BitMessage::Bit2);
    assert_eq!(b.failed_tests().collect::<Vec<_>>(), vec![51, 54]);
    // The encoder reproduces the manual's bytes.
    let mut enc = Vec::new();
    encode_bit(BitMessage::Bit, &[], &mut enc);
    assert_eq!(enc, BIT_NORMAL);
    enc.clear();
    encode_bit(BitMessage::Bit2, &BIT2_SAMPLE[4..12], &mut enc);
    assert_eq!(enc, BIT2_SAMPLE);
}

#[test]
fn manual_sample_bit_with_wrong_checksum_is_counted() {
    // 56-0298 §5.3.1 prints `FE 81 00 AA 77 7F 7B 7F 7F 7F 1E`, but those bytes sum to
    // 0x17: the manual's example checksum is wrong, and we must not accept it.
    let bytes = [
        0xFE, 0x81, 0x00, 0xAA, 0x77, 0x7F, 0x7B, 0x7F, 0x7F, 0x7F, 0x1E,
    ];
    assert_eq!(
        parse(&bytes),
        Err(KvhError::Checksum {
            computed: 0x17,
            found: 0x1E
        })
    );
}

#[test]
fn sequence_gap_counts_dropped_and_advances_time() {
    let settings = KvhSettings::default();
    let mut bytes = Vec::new();
    let s = Sample::new(0.0, 1e-3, Vector3::zeros(), Vector3::new(0.0, 0.0, 9.8));
    for seq in [126u8, 127, 0, 3, 4] {
        encode(&s, &settings, KvhFormat::A, seq, &mut bytes);
    }
    let mut codec = KvhCodec::new(&settings);
    let out = samples(&decode_all(&mut codec, &bytes));
    assert_eq!(out.len(), 5);
    assert_eq!(codec.counts().dropped, 2);
    let t: Vec<f64> = out.iter().map(|s| s.time_s).collect();
    assert!(close(t[3] - t[2], 3e-3, 1e-9), "{t:?}");
    assert!(close(t[2] - t[1], 1e-3, 1e-9));
}

#[test]
fn format_b_timestamp_unwraps() {
    let settings = KvhSettings::default();
    let mut bytes = Vec::new();
    let base = f64::from(u32::MAX) * 1e-6 - 0.0015;
    for (i, seq) in (0..4u8).enumerate() {
        let s = Sample::new(
            base + i as f64 * 1e-3,
            1e-3,
            Vector3::zeros(),
            Vector3::zeros(),
        );
        encode(&s, &settings, KvhFormat::B, seq, &mut bytes);
    }
    let mut codec = KvhCodec::new(&settings);
    let out = samples(&decode_all(&mut codec, &bytes));
    assert_eq!(out.len(), 4);
    for w in out.windows(2) {
        assert!(close(w[1].time_s - w[0].time_s, 1e-3, 1e-6), "{out:?}");
    }
    assert!(out[3].time_s > f64::from(u32::MAX) * 1e-6);
}

#[test]
fn units_follow_the_settings() {
    let rate = Vector3::new(1e-4, -2e-4, 7.29e-5);
    let acc = Vector3::new(0.1, -0.2, 9.81);
    let s = Sample::new(0.0, 1e-3, rate, acc);
    for rotation in [
        KvhRotation::DeltaRad,
        KvhRotation::DeltaDeg,
        KvhRotation::RateRadS,
        KvhRotation::RateDegS,
    ] {
        for acceleration in [KvhAcceleration::G, KvhAcceleration::DeltaMS] {
            let settings = KvhSettings {
                rotation,
                acceleration,
                rate_hz: 500.0,
            };
            let mut bytes = Vec::new();
            encode(&s, &settings, KvhFormat::A, 0, &mut bytes);
            // The raw field is what the device would send in that unit.
            let KvhMessage::Imu(f) = parse(&bytes).unwrap() else {
                panic!()
            };
            let expect_x = match rotation {
                KvhRotation::DeltaRad => 1e-4 / 500.0,
                KvhRotation::DeltaDeg => 1e-4f64.to_degrees() / 500.0,
                KvhRotation::RateRadS => 1e-4,
                KvhRotation::RateDegS => 1e-4f64.to_degrees(),
            };
            assert!(close(f64::from(f.rotation[0]), expect_x, 1e-6));
            let expect_z = match acceleration {
                KvhAcceleration::G => 9.81 / 9.80665,
                KvhAcceleration::DeltaMS => 9.81 / 500.0,
            };
            assert!(close(f64::from(f.acceleration[2]), expect_z, 1e-6));
            let mut codec = KvhCodec::new(&settings);
            let out = samples(&decode_all(&mut codec, &bytes));
            assert!(close(out[0].gyro.x, rate.x, 1e-6));
            assert!(close(out[0].accel.z, acc.z, 1e-6));
            assert_eq!(out[0].dt_s, 1.0 / 500.0);
        }
    }
}

#[test]
fn non_finite_and_bad_sequence_count_as_parse() {
    let settings = KvhSettings::default();
    let mut bytes = Vec::new();
    let nan = Sample::new(
        0.0,
        1e-3,
        Vector3::new(f64::NAN, 0.0, 0.0),
        Vector3::zeros(),
    );
    encode(&nan, &settings, KvhFormat::A, 1, &mut bytes);
    // A sequence of 200 with a valid CRC.
    let mut f = REAL_A;
    f[29] = 200;
    let crc = crc32_of(&f[..32]);
    f[32..].copy_from_slice(&crc.to_be_bytes());
    bytes.extend_from_slice(&f);
    bytes.extend_from_slice(&REAL_A);
    let mut codec = KvhCodec::new(&settings);
    let out = decode_all(&mut codec, &bytes);
    assert_eq!(out.len(), 1);
    let c = codec.counts();
    assert_eq!((c.parse, c.good, c.crc, c.garbage_bytes), (2, 1, 0, 72));
}

#[test]
fn truncated_frame_at_eof_counts_length() {
    let mut codec = KvhCodec::new(&KvhSettings::default());
    let mut bytes = REAL_A.to_vec();
    bytes.extend_from_slice(&REAL_A[..20]);
    let out = decode_all(&mut codec, &bytes);
    assert_eq!(out.len(), 1);
    let c = codec.counts();
    assert_eq!((c.length, c.garbage_bytes), (1, 20));
}

#[test]
fn split_at_every_boundary_decodes_the_same() {
    let settings = KvhSettings::default();
    let mut stream = Vec::new();
    let s = Sample::new(0.5, 1e-3, Vector3::new(1e-5, 2e-5, 3e-5), Vector3::zeros());
    encode(&s, &settings, KvhFormat::B, 7, &mut stream);
    stream.extend_from_slice(&REAL_A);
    stream.extend_from_slice(&BIT2_SAMPLE);
    encode(&s, &settings, KvhFormat::C, 9, &mut stream);
    let whole = decode_all(&mut KvhCodec::new(&settings), &stream);
    assert_eq!(whole.len(), 4);
    for cut in 0..=stream.len() {
        for cut2 in cut..=stream.len() {
            let mut codec = KvhCodec::new(&settings);
            let mut buf = BytesMut::new();
            let mut out = Vec::new();
            for part in [&stream[..cut], &stream[cut..cut2], &stream[cut2..]] {
                buf.extend_from_slice(part);
                while let Some(r) = codec.decode(&mut buf) {
                    out.push(r);
                }
            }
            while let Some(r) = codec.decode_eof(&mut buf) {
                out.push(r);
            }
            assert_eq!(out, whole, "cuts at {cut}, {cut2}");
            assert_eq!(codec.counts().garbage_bytes, 0);
        }
    }
}

#[test]
fn settings_parse_with_the_config_spellings() {
    // What --check-config prints must read back the same.
    let d = KvhSettings::default();
    assert_eq!(
        toml::from_str::<KvhSettings>(&toml::to_string(&d).unwrap()).unwrap(),
        d
    );
    let s: KvhSettings =
        toml::from_str("rotation = \"rate_deg_s\"\nacceleration = \"delta_m_s\"\nrate_hz = 200.0")
            .unwrap();
    assert_eq!(s.rotation, KvhRotation::RateDegS);
    assert_eq!(s.acceleration, KvhAcceleration::DeltaMS);
    assert_eq!(s.rate_hz, 200.0);
    let d: KvhSettings = toml::from_str("").unwrap();
    assert_eq!(d, KvhSettings::default());
    assert_eq!(d.rotation, KvhRotation::DeltaRad);
    assert!(toml::from_str::<KvhSettings>("rotaton = \"delta_rad\"").is_err());
    assert!(toml::from_str::<KvhSettings>("rotation = \"rad\"").is_err());
    assert!(
        KvhSettings {
            rate_hz: 0.0,
            ..d.clone()
        }
        .validate()
        .is_err()
    );
    assert!(d.validate().is_ok());
}

fn arb_sample() -> impl Strategy<Value = Sample> {
    let v = || -1e-2f64..1e-2;
    let a = || -30.0f64..30.0;
    (
        0.0f64..4000.0,
        (v(), v(), v()),
        (a(), a(), a()),
        any::<[bool; 6]>(),
    )
        .prop_map(|(t, g, acc, valid)| Sample {
            time_s: t,
            dt_s: 1e-3,
            gyro: Vector3::new(g.0, g.1, g.2),
            accel: Vector3::new(acc.0, acc.1, acc.2),
            status: DeviceStatus::new(
                [valid[0], valid[1], valid[2]],
                [valid[3], valid[4], valid[5]],
                0,
            ),
        })
}

fn arb_format() -> impl Strategy<Value = KvhFormat> {
    prop_oneof![Just(KvhFormat::A), Just(KvhFormat::B), Just(KvhFormat::C)]
}

proptest! {
    #[test]
    fn round_trip(sample in arb_sample(), format in arb_format(), seq in 0u8..128) {
        let settings = KvhSettings::default();
        let mut bytes = Vec::new();
        encode(&sample, &settings, format, seq, &mut bytes);
        prop_assert_eq!(bytes.len(), format.frame_len());
        let mut codec = KvhCodec::new(&settings);
        let out = samples(&decode_all(&mut codec, &bytes));
        prop_assert_eq!(out.len(), 1);
        let d = out[0];
        for i in 0..3 {
            // f32 quantisation: half an ulp, relative 2^-24.
            prop_assert!((d.gyro[i] - sample.gyro[i]).abs() <= 1e-7 * sample.gyro[i].abs() + 1e-300);
            prop_assert!((d.accel[i] - sample.accel[i]).abs() <= 1e-7 * sample.accel[i].abs() + 1e-300);
        }
        prop_assert_eq!(d.status.gyro_valid(), sample.status.gyro_valid());
        prop_assert_eq!(d.status.accel_valid(), sample.status.accel_valid());
        if format == KvhFormat::B {
            prop_assert!((d.time_s - sample.time_s).abs() <= 0.5e-6 + 1e-9);
        }
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        let mut codec = KvhCodec::new(&KvhSettings::default());
        let mut buf = BytesMut::from(&bytes[..]);
        let mut n = 0u64;
        while let Some(_r) = codec.decode_eof(&mut buf) {
            n += 1;
        }
        prop_assert!(buf.is_empty());
        prop_assert_eq!(codec.counts().good, n);
    }

    #[test]
    fn garbage_between_frames_loses_nothing(
        frames in proptest::collection::vec((arb_sample(), arb_format()), 1..20),
        garbage in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..80), 20),
        biased in proptest::collection::vec(0usize..6, 20),
    ) {
        let settings = KvhSettings::default();
        let mut stream = Vec::new();
        let mut garbage_len = 0;
        for (i, (s, f)) in frames.iter().enumerate() {
            // Garbage, sometimes ending in a header prefix or a whole header, the hard case.
            let mut g = garbage[i].clone();
            match biased[i] {
                1 => g.extend_from_slice(&HEADER_FORMAT_A[..3]),
                2 => g.extend_from_slice(&HEADER_FORMAT_B),
                3 => g.extend_from_slice(&HEADER_FORMAT_A[..1]),
                _ => {}
            }
            garbage_len += g.len();
            stream.extend_from_slice(&g);
            encode(s, &settings, *f, i as u8, &mut stream);
        }
        let mut codec = KvhCodec::new(&settings);
        let out = samples(&decode_all(&mut codec, &stream));
        prop_assert_eq!(out.len(), frames.len());
        for (d, (s, _)) in out.iter().zip(&frames) {
            prop_assert!((d.accel.z - s.accel.z).abs() <= 1e-6 * s.accel.z.abs() + 1e-12);
        }
        let c = codec.counts();
        prop_assert_eq!(c.good, frames.len() as u64);
        prop_assert_eq!(c.garbage_bytes, garbage_len as u64);
        prop_assert_eq!(c.dropped, 0);
    }
}
