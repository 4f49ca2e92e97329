use can_dbc::Dbc;
use nalgebra::Vector3;
use proptest::prelude::*;

use super::decoder::*;
use super::mapping::Quantity;
use super::mapping::*;
use super::signal::{Field, Kind, Order};
use crate::frame::can::{CANFD_LENGTHS, CanFrame, CanKind};
use crate::frame::units::{DEG, STANDARD_GRAVITY_M_S2};
use crate::sample::Sample;

/// A test DBC: a standard-id gyro message with Intel, Motorola-crossing-bytes and offset
/// signals in °/s; an extended-id CAN FD accelerometer message with float signals; a 4-bit
/// counter in both; a 10 ms cycle time.
const TEST_DBC: &str = r#"VERSION ""

NS_ :

BS_:

BU_: IMU

BO_ 256 GYRO: 8 IMU
 SG_ GX : 0|16@1- (0.001,0) [-32.768|32.767] "deg/s" Vector__XXX
 SG_ GY : 23|16@0- (0.001,0) [-32.768|32.767] "deg/s" Vector__XXX
 SG_ GZ : 32|16@1+ (0.001,-32) [-32|33.535] "deg/s" Vector__XXX
 SG_ CNT : 48|4@1+ (1,0) [0|15] "" Vector__XXX

BO_ 2147483904 ACCEL: 16 IMU
 SG_ AX : 0|32@1- (1,0) [-100|100] "m/s2" Vector__XXX
 SG_ AY : 32|32@1- (1,0) [-100|100] "m/s2" Vector__XXX
 SG_ AZ : 64|32@1- (1,0) [-10|10] "g" Vector__XXX
 SG_ CNT : 96|4@1+ (1,0) [0|15] "" Vector__XXX
 SG_ ST : 104|8@1+ (1,0) [0|255] "" Vector__XXX

BO_ 512 OTHER: 8 IMU
 SG_ M : 11|12@0+ (1,0) [0|4095] "" Vector__XXX
 SG_ I : 8|12@1+ (1,0) [0|4095] "" Vector__XXX
 SG_ S : 7|8@0- (1,0) [-128|127] "" Vector__XXX
 SG_ F : 39|32@0- (1,0) [0|0] "deg/s" Vector__XXX
 SG_ BAD : 0|8@1+ (1,0) [0|0] "furlong/fortnight" Vector__XXX

BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;
BA_DEF_DEF_ "GenMsgCycleTime" 0;
BA_ "GenMsgCycleTime" BO_ 256 10;
BA_ "GenMsgCycleTime" BO_ 2147483904 10;

SIG_VALTYPE_ 2147483904 AX : 1;
SIG_VALTYPE_ 2147483904 AY : 1;
SIG_VALTYPE_ 2147483904 AZ : 1;
SIG_VALTYPE_ 512 F : 1;
"#;

fn test_signals(counter: bool) -> CanSignals {
    CanSignals {
        gyro_x: "GYRO.GX".into(),
        gyro_y: "GYRO.GY".into(),
        gyro_z: "GYRO.GZ".into(),
        accel_x: "ACCEL.AX".into(),
        accel_y: "ACCEL.AY".into(),
        accel_z: "ACCEL.AZ".into(),
        counter: counter.then(|| "GYRO.CNT".into()),
        ..CanSignals::default()
    }
}

fn field_as(msg: &str, sig: &str, q: Quantity) -> Field {
    let dbc = Dbc::try_from(TEST_DBC).unwrap();
    let m = dbc.messages.iter().find(|m| m.name == msg).unwrap();
    let s = m.signals.iter().find(|s| s.name == sig).unwrap();
    Field::new("test", q, &dbc, m, s, 0.01).unwrap()
}

fn field(msg: &str, sig: &str) -> Field {
    field_as(msg, sig, Quantity::Counter)
}

#[test]
fn intel_signal_hand_computed() {
    // I : 8|12@1+ — bits 8..19: all of byte 1, low nibble of byte 2. 0x234 = 564.
    let f = field("OTHER", "I");
    let data = [0xFF, 0x34, 0xF2, 0, 0, 0, 0, 0];
    assert_eq!(f.raw(&data), 0x234);
    assert_eq!(f.physical(&data), 564.0);
}

#[test]
fn motorola_signal_crossing_bytes_hand_computed() {
    // M : 11|12@0+ — MSB is bit 11 = byte 1 bit 3; then byte 1 bits 2..0 and byte 2 bits
    // 7..0. Byte 1 = 0xFA (low nibble A), byte 2 = 0xBC → 0xABC = 2748.
    let f = field("OTHER", "M");
    let data = [0x00, 0xFA, 0xBC, 0x00, 0, 0, 0, 0];
    assert_eq!(f.raw(&data), 0xABC);
    assert_eq!(f.needed, 3);
    // The encoder, bit by bit, writes the same bits back and leaves the others alone.
    let mut out = [0x00, 0xF0, 0x00, 0x00, 0, 0, 0, 0];
    f.put_raw(&mut out, 0xABC);
    assert_eq!(out[..3], [0x00, 0xFA, 0xBC]);
}

#[test]
fn signed_signals_hand_computed() {
    // GX : 0|16@1- (0.001,0): 0xFFFE = −2 → −0.002 °/s.
    let f = field("GYRO", "GX");
    assert_eq!(f.physical(&[0xFE, 0xFF, 0, 0, 0, 0, 0, 0]), -0.002);
    // S : 7|8@0-: byte 0 = 0x80 → −128.
    let s = field("OTHER", "S");
    assert_eq!(s.physical(&[0x80, 0, 0, 0, 0, 0, 0, 0]), -128.0);
    // GY : 23|16@0- (Motorola, bytes 2–3 big-endian): FE 0C = −500 → −0.5 °/s.
    let gy = field("GYRO", "GY");
    assert_eq!(gy.physical(&[0, 0, 0xFE, 0x0C, 0, 0, 0, 0]), -0.5);
    // GZ : 32|16@1+ (0.001,−32): 0x7D00 = 32000 → 0.
    let gz = field("GYRO", "GZ");
    assert_eq!(gz.physical(&[0, 0, 0, 0, 0x00, 0x7D, 0, 0]), 0.0);
}

#[test]
fn float_signals_hand_computed() {
    // AZ : 64|32@1- with SIG_VALTYPE_ 1: IEEE 754 single, little-endian: 1.0 = 00 00 80 3F.
    let f = field_as("ACCEL", "AZ", Quantity::Accel);
    let mut data = [0u8; 16];
    data[8..12].copy_from_slice(&[0x00, 0x00, 0x80, 0x3F]);
    assert_eq!(f.physical(&data), 1.0);
    // F : 39|32@0- float, Motorola, bytes 4–7 big-endian: −2.5 = C0 20 00 00.
    let f = field_as("OTHER", "F", Quantity::Rate);
    assert_eq!(f.physical(&[0, 0, 0, 0, 0xC0, 0x20, 0x00, 0x00]), -2.5);
}

/// The gyro frame and the accelerometer frame of one sample, by hand:
/// GX = 1000 → 1 °/s, GY = −500 → −0.5 °/s, GZ = 32000 − 32000 → 0, counter 5;
/// AX = AY = 0.0, AZ = 1.0 g (float), counter 5; accelerometer on extended id 0x100.
fn hand_frames(t: f64) -> (CanFrame, CanFrame) {
    let g = CanFrame::new(
        0x100,
        false,
        &[0xE8, 0x03, 0xFE, 0x0C, 0x00, 0x7D, 0x05, 0x00],
        t,
    )
    .unwrap();
    let mut a = [0u8; 16];
    a[8..12].copy_from_slice(&1.0f32.to_le_bytes());
    a[12] = 0x05;
    let a = CanFrame::new_fd(0x100, true, 5, &a, t + 1e-4).unwrap();
    (g, a)
}

#[test]
fn hand_computed_frames_decode_exactly() {
    for counter in [false, true] {
        let mut d = DbcDecoder::new(TEST_DBC, &test_signals(counter), None).unwrap();
        assert_eq!(d.mapping().period_s(), 0.01);
        let (g, a) = hand_frames(100.0);
        assert_eq!(d.push(&g), None);
        let s = d.push(&a).expect("a sample");
        let expect_g = Vector3::new(1.0 * DEG, -0.5 * DEG, 0.0);
        let expect_a = Vector3::new(0.0, 0.0, STANDARD_GRAVITY_M_S2);
        assert!((s.gyro - expect_g).norm() < 1e-15, "{:?}", s.gyro);
        assert!((s.accel - expect_a).norm() < 1e-15, "{:?}", s.accel);
        assert_eq!(s.dt_s, 0.01);
        if counter {
            assert_eq!(s.time_s, 0.0);
        } else {
            assert_eq!(s.time_s, 100.0 + 1e-4);
        }
        // The standard id 0x100 is the gyro message; the same number extended is the
        // accelerometer; an unknown id is ignored and counted.
        let unknown = CanFrame::new(0x101, false, &[0; 8], 0.0).unwrap();
        assert_eq!(d.push(&unknown), None);
        let c = d.counts();
        assert_eq!((c.good, c.unknown_id, c.dropped), (2, 1, 0));
    }
}

#[test]
fn counter_pairs_and_counts_lost_partners() {
    let map = DbcMapping::new(TEST_DBC, &test_signals(true), None).unwrap();
    let mut d = DbcDecoder::from_mapping(map.clone());
    let mut n = 0;
    for c in 0..40u64 {
        let s = Sample::new(
            0.0,
            0.01,
            Vector3::new(0.01, 0.0, 0.0),
            Vector3::new(0.0, 0.0, 9.8),
        );
        let frames = map.encode(&s, c);
        assert_eq!(frames.len(), 2);
        // Sample 5 loses its accelerometer, 9 its gyro, 20 and 21 both.
        for (i, f) in frames.iter().enumerate() {
            let lost = (c == 5 && i == 1) || (c == 9 && i == 0) || c == 20 || c == 21;
            if !lost && d.push(f).is_some() {
                n += 1;
            }
        }
    }
    assert_eq!(n, 36);
    assert_eq!(d.counts().dropped, 4);
}

/// The device's status word: a flagged sample decodes flagged (the `sensor_status` fault), a
/// good one good, with fault bits or with valid bits.
#[test]
fn a_status_signal_flags_the_sample() {
    use crate::sample::DeviceStatus;
    let good = Sample::new(0.0, 0.01, Vector3::zeros(), Vector3::new(0.0, 0.0, 9.8));
    let mut bad = good;
    bad.status = DeviceStatus::new([false, true, true], [true; 3], 0x01);
    for (fault_mask, valid_mask) in [(0x77, 0), (0, 0x80)] {
        let signals = CanSignals {
            status: Some("ACCEL.ST".into()),
            status_fault_mask: fault_mask,
            status_valid_mask: valid_mask,
            ..test_signals(true)
        };
        let map = DbcMapping::new(TEST_DBC, &signals, None).unwrap();
        let mut d = DbcDecoder::from_mapping(map.clone());
        let decoded: Vec<bool> = [good, bad, good]
            .iter()
            .enumerate()
            .flat_map(|(c, s)| map.encode(s, c as u64))
            .filter_map(|f| d.push(&f))
            .map(|s| s.status.all_valid())
            .collect();
        assert_eq!(
            decoded,
            [true, false, true],
            "masks {fault_mask:#x}, {valid_mask:#x}"
        );
        // The report names every channel (the word flags the sample whole) for a second of
        // the device's time, and carries the word.
        let h = d.health().report();
        assert_eq!(h.kind, "dbc");
        assert_eq!(h.invalid.len(), 6, "{h:?}");
        assert!(h.status_word.is_some());
    }
    // In neither message: named.
    let signals = CanSignals {
        status: Some("OTHER.M".into()),
        ..test_signals(false)
    };
    let e = DbcMapping::new(TEST_DBC, &signals, None).unwrap_err();
    assert!(matches!(e, DbcError::Status { .. }), "{e}");
}

/// Frames the kernel dropped (a CAN socket's overrun) are counted by its count, once: the
/// counter gap they leave is not counted again, and the sample clock skips them.
#[test]
fn kernel_drops_are_counted_once_and_skip_the_clock() {
    let map = DbcMapping::new(TEST_DBC, &test_signals(true), None).unwrap();
    let mut d = DbcDecoder::from_mapping(map.clone());
    let s = Sample::new(0.0, 0.01, Vector3::zeros(), Vector3::new(0.0, 0.0, 9.8));
    let mut times = Vec::new();
    for c in 0..40u64 {
        // Samples 10 to 29 (40 frames) never reach the socket's reader.
        if (10..30).contains(&c) {
            continue;
        }
        if c == 30 {
            d.lost(40);
        }
        times.extend(
            map.encode(&s, c)
                .iter()
                .filter_map(|f| d.push(f))
                .map(|x| x.time_s),
        );
    }
    assert_eq!(times.len(), 20);
    assert_eq!(d.counts().overrun, 40);
    assert_eq!(
        d.counts().dropped,
        0,
        "the 4-bit counter's reading of the gap is not added"
    );
    assert_eq!(d.counts().lost(), 40);
    assert!(
        (times[10] - times[9] - 21.0 * 0.01).abs() < 1e-9,
        "{times:?}"
    );
}

#[test]
fn counter_time_increases_while_the_step_is_learned() {
    let map = DbcMapping::new(TEST_DBC, &test_signals(true), None).unwrap();
    let mut d = DbcDecoder::from_mapping(map.clone());
    let s = Sample::new(0.0, 0.01, Vector3::zeros(), Vector3::new(0.0, 0.0, 9.8));
    // A 4-bit counter stepping by 2, first seen after a gap; then counter 12 is lost.
    let mut times = Vec::new();
    for c in [4u64, 8, 10, 14, 0, 2] {
        times.extend(
            map.encode(&s, c)
                .iter()
                .filter_map(|f| d.push(f))
                .map(|x| x.time_s),
        );
    }
    assert_eq!(times.len(), 6);
    assert!(times.windows(2).all(|w| w[1] > w[0]), "{times:?}");
    assert!((times[3] - times[2] - 0.02).abs() < 1e-12, "{times:?}");
    assert_eq!(d.counts().dropped, 1);
}

#[test]
fn time_pairing_counts_lost_partners_and_does_not_shift() {
    let map = DbcMapping::new(TEST_DBC, &test_signals(false), None).unwrap();
    let mut d = DbcDecoder::from_mapping(map.clone());
    let mut out = Vec::new();
    for k in 0..20u32 {
        let t = f64::from(k) * 0.01;
        let s = Sample::new(
            t,
            0.01,
            Vector3::new(f64::from(k) * 1e-3, 0.0, 0.0),
            Vector3::new(0.0, 0.0, 9.8),
        );
        for (i, f) in map.encode(&s, 0).into_iter().enumerate() {
            if (k == 3 && i == 0) || (k == 7 && i == 1) {
                continue;
            }
            if let Some(x) = d.push(&f.with_time(t + i as f64 * 2e-4)) {
                out.push(x);
            }
        }
    }
    assert_eq!(out.len(), 18);
    assert_eq!(d.counts().dropped, 2);
    // No sample pairs halves of two different samples.
    for s in &out {
        let k = (s.time_s / 0.01).round();
        assert!((s.gyro.x - k * 1e-3).abs() < 1e-4, "{s:?}");
    }
}

#[test]
fn errors_name_the_key() {
    let mut s = test_signals(false);
    s.gyro_y = "GYRO.NOPE".into();
    assert_eq!(
        DbcMapping::new(TEST_DBC, &s, None).unwrap_err(),
        DbcError::NoSignal {
            key: "gyro_y",
            message: "GYRO".into(),
            signal: "NOPE".into()
        }
    );
    s.gyro_y = "NOPE.GY".into();
    assert!(matches!(
        DbcMapping::new(TEST_DBC, &s, None),
        Err(DbcError::NoMessage { key: "gyro_y", .. })
    ));
    s.gyro_y = "GY".into();
    assert!(matches!(
        DbcMapping::new(TEST_DBC, &s, None),
        Err(DbcError::Name { key: "gyro_y", .. })
    ));
    s.gyro_y = "OTHER.F".into();
    assert!(matches!(
        DbcMapping::new(TEST_DBC, &s, None),
        Err(DbcError::Split { key: "gyro_y", .. })
    ));
    let mut s = test_signals(false);
    s.gyro_x = "OTHER.BAD".into();
    s.gyro_y = "OTHER.BAD".into();
    s.gyro_z = "OTHER.BAD".into();
    let e = DbcMapping::new(TEST_DBC, &s, Some(100.0)).unwrap_err();
    assert!(
        e.to_string().contains("gyro_x") && e.to_string().contains("furlong"),
        "{e}"
    );
    let mut s = test_signals(false);
    s.accel_x = "GYRO.GX".into();
    s.accel_y = "GYRO.GY".into();
    s.accel_z = "GYRO.GZ".into();
    assert!(matches!(
        DbcMapping::new(TEST_DBC, &s, None),
        Err(DbcError::Unit { key: "accel_x", .. })
    ));
    let mut s = test_signals(true);
    s.counter = Some("OTHER.M".into());
    assert!(matches!(
        DbcMapping::new(TEST_DBC, &s, None),
        Err(DbcError::Counter { .. })
    ));
    s.counter = Some("GYRO.GX".into());
    assert!(matches!(
        DbcMapping::new(TEST_DBC, &s, None),
        Err(DbcError::NoSignal { key: "counter", .. })
    ));
    assert!(matches!(
        DbcMapping::new("BO_ nonsense", &s, None),
        Err(DbcError::Parse(_))
    ));
}

#[test]
fn period_from_rate_when_the_dbc_has_none() {
    let no_cycle = TEST_DBC.replace("BA_ \"GenMsgCycleTime\"", "BA_ \"Other\"");
    let e = DbcMapping::new(&no_cycle, &test_signals(false), None).unwrap_err();
    assert!(matches!(e, DbcError::Period { .. }), "{e}");
    let m = DbcMapping::new(&no_cycle, &test_signals(false), Some(200.0)).unwrap();
    assert_eq!(m.period_s(), 0.005);
    let m = DbcMapping::new(TEST_DBC, &test_signals(false), None).unwrap();
    assert_eq!(m.period_s(), 0.01, "the DBC's cycle time without a rate");
    let m = DbcMapping::new(TEST_DBC, &test_signals(false), Some(100.0)).unwrap();
    assert_eq!(m.period_s(), 0.01, "a rate that agrees");
    let e = DbcMapping::new(TEST_DBC, &test_signals(false), Some(200.0)).unwrap_err();
    assert!(matches!(e, DbcError::RateContradicts { .. }), "{e}");
    let text = e.to_string();
    assert!(text.contains("200 Hz") && text.contains("10 ms"), "{text}");
}

#[test]
fn short_frames_and_non_finite_floats_are_counted() {
    let mut d = DbcDecoder::new(TEST_DBC, &test_signals(false), None).unwrap();
    assert_eq!(
        d.push(&CanFrame::new(0x100, false, &[0; 4], 0.0).unwrap()),
        None
    );
    let mut a = [0u8; 16];
    a[8..12].copy_from_slice(&f32::NAN.to_le_bytes());
    assert_eq!(
        d.push(&CanFrame::new_fd(0x100, true, 5, &a, 0.0).unwrap()),
        None
    );
    assert_eq!(
        d.push(&CanFrame::new_remote(0x100, false, 8, 0.0).unwrap()),
        None
    );
    let c = d.counts();
    assert_eq!((c.length, c.parse, c.good, c.unknown_id), (1, 1, 0, 0));
}

/// `config/imu.dbc`, the shipped example: loads with the default mapping, resolves Earth rate
/// (one count ≤ 0.01 °/h), carries a counter and a cycle time, and round-trips.
#[test]
fn error_frames_are_counted_as_bus_errors() {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/imu.dbc")).unwrap();
    let mut d = DbcDecoder::new(&text, &CanSignals::default(), None).unwrap();
    let err = CanFrame::new_error(0x004, &[0, 0x10, 0, 0, 0, 0, 0, 0], 1.0).unwrap();
    assert_eq!(d.push(&err), None);
    assert_eq!(d.counts().bus_errors, 1);
    assert_eq!(d.counts().bad(), 1);
    assert_eq!(d.counts().good, 0);
}

#[test]
fn shipped_example_dbc() {
    let text = include_str!("../../../../config/imu.dbc");
    let signals = CanSignals {
        counter: Some("IMU_RATE.COUNTER".into()),
        ..CanSignals::default()
    };
    let map = DbcMapping::new(text, &signals, None).unwrap();
    assert_eq!(map.period_s(), 0.005);
    assert_eq!(map.counter_bits(), Some(8));
    for f in &map.gyro {
        let deg_h_per_count = f.factor * f.to_si / (DEG / 3600.0);
        assert!(deg_h_per_count <= 0.01, "{deg_h_per_count} °/h per count");
    }
    for f in &map.accel {
        assert!(f.factor * f.to_si <= 1e-6, "accelerometer resolution");
    }
    let earth = 7.292_115e-5;
    let s = Sample::new(
        0.0,
        0.005,
        Vector3::new(earth, -earth / 2.0, 0.3),
        Vector3::new(0.01, -0.02, 9.81),
    );
    let mut d = DbcDecoder::from_mapping(map.clone());
    let frames = map.encode(&s, 7);
    assert_eq!(frames.len(), 2);
    assert!(
        frames
            .iter()
            .all(|f| matches!(f.kind(), CanKind::Fd { .. }))
    );
    let out: Vec<Sample> = frames.iter().filter_map(|f| d.push(f)).collect();
    assert_eq!(out.len(), 1);
    let max_err = 0.01 * DEG / 3600.0;
    for i in 0..3 {
        assert!((out[0].gyro[i] - s.gyro[i]).abs() <= max_err);
        assert!((out[0].accel[i] - s.accel[i]).abs() <= 1e-6);
    }
    // Default mapping (no counter) works too.
    assert!(DbcMapping::new(text, &CanSignals::default(), None).is_ok());
}

#[test]
fn can_signals_parse_with_the_config_spellings() {
    // What --check-config prints must read back the same.
    let d = CanSignals::default();
    assert_eq!(
        toml::from_str::<CanSignals>(&toml::to_string(&d).unwrap()).unwrap(),
        d
    );
    let s: CanSignals = toml::from_str("gyro_x = \"A.B\"\ncounter = \"A.C\"").unwrap();
    assert_eq!(s.gyro_x, "A.B");
    assert_eq!(s.gyro_y, DEFAULT_GYRO_Y);
    assert_eq!(s.counter.as_deref(), Some("A.C"));
    assert_eq!(
        toml::from_str::<CanSignals>("").unwrap(),
        CanSignals::default()
    );
    assert!(toml::from_str::<CanSignals>("gyro_w = \"A.B\"").is_err());
}

fn arb_layout() -> impl Strategy<Value = (u32, u32, bool, bool)> {
    // (start, size, motorola, signed) that fit 8 bytes.
    (1u32..=64, any::<bool>(), any::<bool>()).prop_flat_map(|(size, motorola, signed)| {
        let starts: Vec<u32> = (0..64)
            .filter(|&s| {
                let last = if motorola {
                    (s / 8) * 8 + (7 - s % 8) + size - 1
                } else {
                    s + size - 1
                };
                last < 64
            })
            .collect();
        (
            proptest::sample::select(starts),
            Just(size),
            Just(motorola),
            Just(signed),
        )
    })
}

proptest! {
    /// put (bit by bit) and raw (by windows) agree for every layout, and leave other bits.
    #[test]
    fn extraction_inverts_insertion((start, size, motorola, signed) in arb_layout(), raw in any::<u64>(), noise in any::<[u8; 8]>()) {
        let f = Field {
            start, size,
            order: if motorola { Order::Motorola } else { Order::Intel },
            kind: if signed { Kind::Signed } else { Kind::Unsigned },
            factor: 1.0, offset: 0.0, to_si: 1.0,
            needed: 8,
        };
        let mask = if size == 64 { u64::MAX } else { (1 << size) - 1 };
        let mut data = noise;
        f.put_raw(&mut data, raw & mask);
        prop_assert_eq!(f.raw(&data), raw & mask);
        // Writing zero and then the value back gives the same bytes: only the signal's bits move.
        let mut again = data;
        f.put_raw(&mut again, 0);
        f.put_raw(&mut again, raw & mask);
        prop_assert_eq!(again, data);
    }

    #[test]
    fn round_trip(g in proptest::array::uniform3(-30.0f64..30.0), a in proptest::array::uniform3(-50.0f64..50.0), c in any::<u64>()) {
        let map = DbcMapping::new(TEST_DBC, &test_signals(true), None).unwrap();
        let s = Sample::new(0.0, 0.01, Vector3::from(g.map(|x| x * DEG)), Vector3::from(a));
        let mut d = DbcDecoder::from_mapping(map.clone());
        let out: Vec<Sample> = map.encode(&s, c).iter().filter_map(|f| d.push(f)).collect();
        prop_assert_eq!(out.len(), 1);
        for i in 0..3 {
            prop_assert!((out[0].gyro[i] - s.gyro[i]).abs() <= 0.0005 * DEG + 1e-15);
            prop_assert!((out[0].accel[i] - s.accel[i]).abs() <= 1e-5 * s.accel[i].abs().max(1.0));
        }
    }

    #[test]
    fn arbitrary_frames_never_panic(id in 0u32..0x800, ext in any::<bool>(), fd in any::<bool>(), data in proptest::collection::vec(any::<u8>(), 0..=64), t in -1e9f64..1e9) {
        let mut d = DbcDecoder::new(TEST_DBC, &test_signals(true), None).unwrap();
        let id = if id > 0x200 { 0x100 } else { id };
        let frame = if fd {
            let len = CANFD_LENGTHS.iter().copied().filter(|&l| l <= data.len()).max().unwrap_or(0);
            CanFrame::new_fd(id, ext, 0, &data[..len], t).unwrap()
        } else {
            CanFrame::new(id, ext, &data[..data.len().min(8)], t).unwrap()
        };
        for _ in 0..3 {
            let _ = d.push(&frame);
        }
    }
}
