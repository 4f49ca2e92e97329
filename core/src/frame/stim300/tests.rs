use bytes::BytesMut;
use nalgebra::Vector3;
use proptest::prelude::*;

use super::encode::*;
use super::settings::*;
use super::wire::*;
use super::*;
use crate::frame::units::STANDARD_GRAVITY_M_S2;
use crate::sample::{DeviceStatus, Record, Sample};

fn decode_all(codec: &mut Stim300Codec, bytes: &[u8]) -> Vec<Sample> {
    let mut buf = BytesMut::from(bytes);
    let mut out = Vec::new();
    while let Some(Record::Sample(s)) = codec.decode_eof(&mut buf) {
        out.push(s);
    }
    assert!(buf.is_empty());
    out
}

/// Builds datagram bytes straight from the datasheet layout, independently of [`encode`]:
/// ID, groups in order, counter, latency, then the CRC over all of that plus `dummies` zero
/// bytes.
fn datasheet_datagram(id: u8, groups: &[&[u8]], counter: u8, dummies: usize) -> Vec<u8> {
    let mut d = vec![id];
    for g in groups {
        d.extend_from_slice(g);
    }
    d.push(counter);
    d.extend_from_slice(&[0x01, 0x2C]); // latency 300 µs
    let mut covered = d.clone();
    covered.extend(std::iter::repeat_n(0u8, dummies));
    assert_eq!(
        covered.len() % 4,
        0,
        "covered length must be a multiple of 4"
    );
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_MPEG_2).checksum(&covered);
    d.extend_from_slice(&crc.to_be_bytes());
    d
}

// Groups, as bytes, from the datasheet's field widths.
const GYRO: [u8; 10] = [
    0x00, 0x40, 0x00, // X = 16384 LSB = 1 °/s
    0xFF, 0xC0, 0x00, // Y = −16384 LSB = −1 °/s
    0x00, 0x00, 0x01, // Z = 1 LSB
    0x00, // status OK
];
const ACCEL: [u8; 10] = [
    0x00, 0x00, 0x00, // X = 0
    0x00, 0x00, 0x00, // Y = 0
    0x08, 0x00, 0x00, // Z = 524288 LSB = 1 g at 10 g range
    0x00, // status OK
];
const INCL: [u8; 10] = [0, 0, 0, 0, 0, 0, 0x40, 0, 0, 0]; // Z = 1 g
const TEMP: [u8; 7] = [0x19, 0x00, 0x19, 0x00, 0x19, 0x00, 0x00]; // 25 °C × 3, OK
const AUX: [u8; 4] = [0, 0, 0, 0];

#[test]
fn datagrams_from_the_datasheet_layout_decode_for_every_id() {
    for id in IDS {
        let l = Layout::of(id).unwrap();
        let mut groups: Vec<&[u8]> = vec![&GYRO];
        if l.accel {
            groups.push(&ACCEL);
        }
        if l.incl {
            groups.push(&INCL);
        }
        if l.temperature {
            for _ in 0..l.groups() {
                groups.push(&TEMP);
            }
        }
        if l.aux {
            groups.push(&AUX);
        }
        let bytes = datasheet_datagram(id, &groups, 42, l.dummy_bytes);
        assert_eq!(bytes.len(), l.frame_len(), "id {id:#04x}");
        let f = parse(&bytes).unwrap_or_else(|e| panic!("id {id:#04x}: {e}"));
        assert_eq!(f.gyro.raw, [16384, -16384, 1]);
        assert_eq!(f.counter, 42);
        assert_eq!(f.latency_us, 300);
        assert_eq!(f.accel.is_some(), l.accel);
        if l.temperature {
            assert_eq!(f.temperatures.unwrap()[0].0, [0x1900; 3]);
        }
        let mut codec = Stim300Codec::new(&Stim300Settings::default());
        let out = decode_all(&mut codec, &bytes);
        assert_eq!(out.len(), 1);
        assert!((out[0].gyro.x - 1f64.to_radians()).abs() < 1e-15);
        assert!((out[0].gyro.y + 1f64.to_radians()).abs() < 1e-15);
        if l.accel {
            assert!((out[0].accel.z - STANDARD_GRAVITY_M_S2).abs() < 1e-12);
            assert!(out[0].status.all_valid());
        } else {
            assert_eq!(out[0].status.accel_valid(), [false; 3]);
        }
        // Wrong dummy count → CRC fails, for every ID.
        for wrong in 0..4 {
            if wrong != l.dummy_bytes {
                let mut covered = bytes[..bytes.len() - 4].to_vec();
                covered.extend(std::iter::repeat_n(0u8, wrong));
                let crc = crc::Crc::<u32>::new(&crc::CRC_32_MPEG_2).checksum(&covered);
                let mut b = bytes.clone();
                let n = b.len();
                b[n - 4..].copy_from_slice(&crc.to_be_bytes());
                assert!(matches!(parse(&b), Err(Stim300Error::Crc { .. })));
            }
        }
    }
}

#[test]
fn lengths_and_dummy_bytes_match_the_datasheet() {
    let len = |id| Layout::of(id).unwrap().frame_len();
    assert_eq!(len(0x90), 18);
    assert_eq!(len(0x93), 38);
    assert_eq!(len(0xA7), 59);
    assert_eq!(len(0xF7), 63);
    let dummies: Vec<usize> = [0x90, 0x91, 0x92, 0x93, 0x94, 0xA5, 0xA6, 0xA7]
        .iter()
        .map(|&id| Layout::of(id).unwrap().dummy_bytes)
        .collect();
    assert_eq!(dummies, [2, 0, 0, 2, 3, 2, 2, 1]);
    for id in IDS {
        let l = Layout::of(id).unwrap();
        assert_eq!((l.frame_len() - 4 + l.dummy_bytes) % 4, 0, "{id:#04x}");
    }
    // Twins: same groups plus PPS/AUX, same dummies.
    for (twin, base) in [
        (0xF0, 0x90),
        (0xF5, 0xA5),
        (0xF7, 0xA7),
        (0x98, 0x90),
        (0x9C, 0x94),
        (0xAF, 0xA7),
    ] {
        let (t, b) = (Layout::of(twin).unwrap(), Layout::of(base).unwrap());
        assert!(t.aux && !b.aux);
        assert_eq!(
            (t.accel, t.incl, t.temperature, t.dummy_bytes),
            (b.accel, b.incl, b.temperature, b.dummy_bytes)
        );
        assert_eq!(t.frame_len(), b.frame_len() + 4);
    }
    assert_eq!(Layout::of(0x95), None);
    assert_eq!(Layout::of(0xF8), None);
    assert_eq!(Layout::of(0xAC), None);
}

#[test]
fn status_bytes_set_the_valid_flags() {
    let mut g = GYRO;
    g[9] = 0x02; // channel Y flagged
    let mut a = ACCEL;
    a[9] = 0x10; // overload: whole triad
    let bytes = datasheet_datagram(0x91, &[&g, &a], 0, 0);
    let out = decode_all(&mut Stim300Codec::new(&Stim300Settings::default()), &bytes);
    assert_eq!(out[0].status.gyro_valid(), [true, false, true]);
    assert_eq!(out[0].status.accel_valid(), [false; 3]);
    assert_eq!(out[0].status.raw, 0x1002);
}

#[test]
fn the_device_names_flagged_channels_conditions_and_temperatures() {
    let mut g = GYRO;
    g[9] = 0x04; // channel Z flagged
    let mut a = ACCEL;
    a[9] = 0x10; // overload: the whole triad
    let mut i = INCL;
    i[9] = 0x02; // inclinometer channel Y
    // 71 °C on every gyro (71 × 256 LSB), 30 °C and 20 °C on the others.
    let hot = [0x47, 0x00, 0x47, 0x00, 0x47, 0x00, 0x00];
    let (t30, t20) = (
        [0x1E, 0, 0x1E, 0, 0x1E, 0, 0],
        [0x14, 0, 0x14, 0, 0x14, 0, 0],
    );
    let bytes = datasheet_datagram(0xA7, &[&g, &a, &i, &hot, &t30, &t20], 0, 1);
    let mut codec = Stim300Codec::new(&Stim300Settings::default());
    assert_eq!(decode_all(&mut codec, &bytes).len(), 1);
    let d = codec.health().report();
    assert_eq!(d.kind, "stim300");
    assert_eq!(d.invalid, ["gyro_z", "accel_x", "accel_y", "accel_z"]);
    assert_eq!(d.status_word, Some(0x04 | 0x10 << 8 | 0x02 << 16));
    assert_eq!(d.conditions, ["accel: overload", "incl: channel y flagged"]);
    assert_eq!(d.temperature_c, Some(71.0));
    let t = d.temperatures_c.unwrap();
    assert_eq!((t["gyro_z"], t["accel_x"], t["incl_y"]), (71.0, 30.0, 20.0));
    assert_eq!(t.len(), 9);
    assert!(d.bit.is_none());
}

#[test]
fn counter_step_is_learned_and_gaps_counted() {
    let s = Stim300Settings {
        rate_hz: 500.0,
        ..Stim300Settings::default()
    };
    let sample = Sample::new(0.0, 2e-3, Vector3::zeros(), Vector3::new(0.0, 0.0, 9.8));
    let mut bytes = Vec::new();
    // Step 4 (2000 / 500), wrapping at 256, with one datagram lost (counter 8).
    for c in [248u8, 252, 0, 4, 12, 16] {
        encode(&sample, &s, 0x93, c, LineEnd::CrLf, &mut bytes).unwrap();
    }
    let mut codec = Stim300Codec::new(&s);
    let out = decode_all(&mut codec, &bytes);
    assert_eq!(out.len(), 6);
    assert_eq!(codec.counts().dropped, 1);
    assert!((out[1].time_s - out[0].time_s - 2e-3).abs() < 1e-12);
    assert!((out[4].time_s - out[3].time_s - 4e-3).abs() < 1e-12);
    assert_eq!(out[0].dt_s, 2e-3);
    let c = codec.counts();
    assert_eq!((c.garbage_bytes, c.good), (0, 6));
}

#[test]
fn unknown_id_in_step_is_counted_once() {
    let s = Stim300Settings::default();
    let sample = Sample::new(0.0, 5e-4, Vector3::zeros(), Vector3::zeros());
    let mut bytes = Vec::new();
    encode(&sample, &s, 0x91, 0, LineEnd::Bare, &mut bytes).unwrap();
    bytes.extend_from_slice(&[0x55, 0x00, 0x13]);
    encode(&sample, &s, 0x91, 1, LineEnd::Bare, &mut bytes).unwrap();
    let mut codec = Stim300Codec::new(&s);
    assert_eq!(decode_all(&mut codec, &bytes).len(), 2);
    let c = codec.counts();
    assert_eq!((c.unknown_id, c.garbage_bytes, c.crc), (1, 3, 0));
}

#[test]
fn increments_are_divided_by_the_period() {
    let s = Stim300Settings {
        gyro_output: GyroOutput::Increment,
        accel_output: AccelOutput::Increment,
        accel_range_g: AccelRange::G80,
        rate_hz: 1000.0,
    };
    // 2^21 LSB = 1° in one 1 ms sample = 1000 °/s; 2^19 LSB = 1 m/s in 1 ms = 1000 m/s².
    let g = [0x20, 0x00, 0x00, 0, 0, 0, 0, 0, 0, 0];
    let a = [0, 0, 0, 0, 0, 0, 0x08, 0x00, 0x00, 0];
    let bytes = datasheet_datagram(0x91, &[&g, &a], 0, 0);
    let out = decode_all(&mut Stim300Codec::new(&s), &bytes);
    assert!((out[0].gyro.x - 1000f64.to_radians()).abs() < 1e-9);
    assert!((out[0].accel.z - 1000.0).abs() < 1e-9);
}

#[test]
fn accel_ranges_scale() {
    for (range, lsb_per_g) in [(5u32, 1 << 20), (10, 1 << 19), (30, 1 << 18), (80, 1 << 16)] {
        let s = Stim300Settings {
            accel_range_g: AccelRange::try_from(range).unwrap(),
            ..Stim300Settings::default()
        };
        let raw: i32 = lsb_per_g;
        let mut a = [0u8; 10];
        a[6..9].copy_from_slice(&raw.to_be_bytes()[1..]);
        let bytes = datasheet_datagram(0x91, &[&GYRO, &a], 0, 0);
        let out = decode_all(&mut Stim300Codec::new(&s), &bytes);
        assert!(
            (out[0].accel.z - STANDARD_GRAVITY_M_S2).abs() < 1e-12,
            "{range} g"
        );
    }
}

#[test]
fn settings_parse_with_the_config_spellings() {
    // What --check-config prints must read back the same.
    let d = Stim300Settings::default();
    assert_eq!(
        toml::from_str::<Stim300Settings>(&toml::to_string(&d).unwrap()).unwrap(),
        d
    );
    let s: Stim300Settings = toml::from_str(
        "gyro_output = \"increment\"\naccel_output = \"increment\"\naccel_range_g = 80\nrate_hz = 250.0",
    )
    .unwrap();
    assert_eq!(s.accel_range_g, AccelRange::G80);
    assert_eq!(s.gyro_output, GyroOutput::Increment);
    let d: Stim300Settings = toml::from_str("").unwrap();
    assert_eq!(d, Stim300Settings::default());
    assert_eq!(u32::from(d.accel_range_g), 10);
    assert_eq!(d.rate_hz, 2000.0);
    let e = toml::from_str::<Stim300Settings>("accel_range_g = 20").unwrap_err();
    assert!(e.to_string().contains("5, 10, 30 or 80"), "{e}");
    assert!(toml::from_str::<Stim300Settings>("gyro = \"rate\"").is_err());
}

#[test]
fn split_at_every_boundary_decodes_the_same() {
    let s = Stim300Settings::default();
    let sample = Sample::new(
        0.0,
        5e-4,
        Vector3::new(0.01, -0.02, 0.03),
        Vector3::new(0.1, 0.2, 9.8),
    );
    let mut stream = Vec::new();
    encode(&sample, &s, 0x90, 0, LineEnd::CrLf, &mut stream).unwrap();
    encode(&sample, &s, 0xA7, 1, LineEnd::Bare, &mut stream).unwrap();
    encode(&sample, &s, 0xF3, 2, LineEnd::CrLf, &mut stream).unwrap();
    let whole = decode_all(&mut Stim300Codec::new(&s), &stream);
    assert_eq!(whole.len(), 3);
    for cut in 0..=stream.len() {
        for cut2 in (cut..=stream.len()).step_by(3) {
            let mut codec = Stim300Codec::new(&s);
            let mut buf = BytesMut::new();
            let mut out = Vec::new();
            for part in [&stream[..cut], &stream[cut..cut2], &stream[cut2..]] {
                buf.extend_from_slice(part);
                while let Some(Record::Sample(r)) = codec.decode(&mut buf) {
                    out.push(r);
                }
            }
            while let Some(Record::Sample(r)) = codec.decode_eof(&mut buf) {
                out.push(r);
            }
            assert_eq!(out, whole, "cuts at {cut}, {cut2}");
            assert_eq!(codec.counts().garbage_bytes, 0);
        }
    }
}

fn arb_settings() -> impl Strategy<Value = Stim300Settings> {
    (
        prop_oneof![Just(GyroOutput::Rate), Just(GyroOutput::Increment)],
        prop_oneof![
            Just(AccelOutput::Acceleration),
            Just(AccelOutput::Increment)
        ],
        prop_oneof![
            Just(AccelRange::G5),
            Just(AccelRange::G10),
            Just(AccelRange::G30),
            Just(AccelRange::G80)
        ],
        prop_oneof![Just(125.0), Just(500.0), Just(2000.0)],
    )
        .prop_map(
            |(gyro_output, accel_output, accel_range_g, rate_hz)| Stim300Settings {
                gyro_output,
                accel_output,
                accel_range_g,
                rate_hz,
            },
        )
}

fn arb_sample() -> impl Strategy<Value = Sample> {
    let w = || -6.0f64..6.0; // rad/s, inside ±400 °/s
    let a = || -40.0f64..40.0; // m/s², inside ±5 g
    ((w(), w(), w()), (a(), a(), a()), any::<[bool; 6]>()).prop_map(|(g, acc, v)| Sample {
        time_s: 0.0,
        dt_s: 0.0,
        gyro: Vector3::new(g.0, g.1, g.2),
        accel: Vector3::new(acc.0, acc.1, acc.2),
        status: DeviceStatus::new([v[0], v[1], v[2]], [v[3], v[4], v[5]], 0),
    })
}

proptest! {
    #[test]
    fn round_trip(settings in arb_settings(), sample in arb_sample(), id in proptest::sample::select(IDS.to_vec()), counter in any::<u8>(), crlf in any::<bool>()) {
        let mut bytes = Vec::new();
        encode(&sample, &settings, id, counter, line_end(crlf), &mut bytes).unwrap();
        let l = Layout::of(id).unwrap();
        prop_assert_eq!(bytes.len(), l.frame_len() + if crlf { 2 } else { 0 });
        let mut codec = Stim300Codec::new(&settings);
        let out = decode_all(&mut codec, &bytes);
        prop_assert_eq!(out.len(), 1);
        let d = out[0];
        let half_g = settings.gyro_scale() / 2.0 + 1e-15;
        let half_a = settings.accel_scale() / 2.0 + 1e-12;
        for i in 0..3 {
            prop_assert!((d.gyro[i] - sample.gyro[i]).abs() <= half_g);
            if l.accel {
                prop_assert!((d.accel[i] - sample.accel[i]).abs() <= half_a);
            }
        }
        prop_assert_eq!(d.status.gyro_valid(), sample.status.gyro_valid());
        if l.accel {
            prop_assert_eq!(d.status.accel_valid(), sample.status.accel_valid());
        }
        prop_assert_eq!(codec.counts().garbage_bytes, 0);
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        let mut codec = Stim300Codec::new(&Stim300Settings::default());
        let mut buf = BytesMut::from(&bytes[..]);
        while codec.decode_eof(&mut buf).is_some() {}
        prop_assert!(buf.is_empty());
    }

    #[test]
    fn garbage_between_datagrams_loses_nothing(
        frames in proptest::collection::vec((arb_sample(), proptest::sample::select(IDS.to_vec())), 1..15),
        garbage in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..80), 15),
        crlf in any::<bool>(),
    ) {
        let settings = Stim300Settings::default();
        let mut stream = Vec::new();
        let mut garbage_len = 0;
        for (i, (s, id)) in frames.iter().enumerate() {
            let mut g = garbage[i].clone();
            // A CR LF right after a datagram is taken as its terminator, not garbage.
            if g.starts_with(b"\r\n") {
                g.clear();
            }
            garbage_len += g.len();
            stream.extend_from_slice(&g);
            encode(s, &settings, *id, i as u8, line_end(crlf), &mut stream).unwrap();
        }
        let mut codec = Stim300Codec::new(&settings);
        let out = decode_all(&mut codec, &stream);
        prop_assert_eq!(out.len(), frames.len());
        for (d, (s, _)) in out.iter().zip(&frames) {
            prop_assert!((d.gyro.x - s.gyro.x).abs() <= 1e-6);
        }
        let c = codec.counts();
        prop_assert_eq!(c.garbage_bytes, garbage_len as u64);
        prop_assert_eq!(c.dropped, 0);
    }
}

fn line_end(crlf: bool) -> LineEnd {
    if crlf { LineEnd::CrLf } else { LineEnd::Bare }
}
