use bytes::BytesMut;
use nalgebra::Vector3;
use proptest::prelude::*;

use super::*;
use crate::sample::{Record, Sample};

fn decode_all(codec: &mut TextCodec, bytes: &[u8]) -> Vec<Sample> {
    let mut buf = BytesMut::from(bytes);
    let mut out = Vec::new();
    while let Some(r) = codec.decode_eof(&mut buf) {
        let Record::Sample(s) = r else { panic!() };
        out.push(s);
    }
    assert!(buf.is_empty());
    out
}

#[test]
fn parses_separators_comments_and_units() {
    let input = b"# t gx gy gz ax ay az\n\n  \n\
        0.000 15.041 0 0, 0 0 9.81\n\
        0.001,15.041,0,0,0,0,9.81\r\n\
        0.002  ,  15.041 0 0 0 0 9.81";
    let mut codec = TextCodec::new(&TextSettings::default());
    let out = decode_all(&mut codec, input);
    assert_eq!(out.len(), 3);
    let earth = 15.041_f64.to_radians() / 3600.0;
    for s in &out {
        assert!((s.gyro.x - earth).abs() < 1e-18);
        assert_eq!(s.accel.z, 9.81);
    }
    assert_eq!(out[0].dt_s, 0.0);
    assert!((out[1].dt_s - 0.001).abs() < 1e-15);
    let c = codec.counts();
    assert_eq!((c.good, c.parse, c.garbage_bytes), (3, 0, 0));

    let g = TextSettings {
        gyro_unit: GyroUnit::DegS,
        accel_unit: AccelUnit::G,
    };
    let out = decode_all(&mut TextCodec::new(&g), b"1 1 0 0 0 0 1\n");
    assert!((out[0].gyro.x - 1f64.to_radians()).abs() < 1e-15);
    assert_eq!(out[0].accel.z, STANDARD_GRAVITY_M_S2);
}

#[test]
fn checksum_is_verified_when_present() {
    let body = "1.5 0 0 0 0 0 9.8";
    let x = body.bytes().fold(0u8, |x, b| x ^ b);
    let good = format!("{body}*{x:02X}\n{body}*{x:02x}  \n");
    assert_eq!(
        parse_line(format!("{body}*{x:02X}").as_bytes())
            .unwrap()
            .unwrap()
            .checksum,
        Some(x)
    );
    let bad = format!("{body}*{:02X}\n", x ^ 1);
    let mut codec = TextCodec::new(&TextSettings::default());
    let out = decode_all(&mut codec, format!("{good}{bad}").as_bytes());
    // The second good line repeats t: a parse error, not a checksum one.
    assert_eq!(out.len(), 1);
    let c = codec.counts();
    assert_eq!((c.crc, c.parse), (1, 1));
    assert_eq!(
        parse_line(bad.trim_end().as_bytes()),
        Err(TextError::ChecksumMismatch {
            calculated: x,
            found: x ^ 1
        })
    );
    assert_eq!(
        parse_line(b"1 2 3 4 5 6 7*G1"),
        Err(TextError::ChecksumField)
    );
    assert_eq!(
        parse_line(b"1 2 3 4 5 6 7*1"),
        Err(TextError::ChecksumField)
    );
}

#[test]
fn bad_lines_are_counted_and_skipped() {
    let input =
        b"0 0 0 0 0 0 9.8\n1 2 3\nx 0 0 0 0 0 9.8\n0.5 0 0 0 0 0 nan\n\xff\xfe\n1 0 0 0 0 0 9.8\n";
    let mut codec = TextCodec::new(&TextSettings::default());
    let out = decode_all(&mut codec, input);
    assert_eq!(out.len(), 2);
    let c = codec.counts();
    assert_eq!(c.parse, 4);
    assert_eq!(c.garbage_bytes, (6 + 16 + 18 + 3) as u64);
}

#[test]
fn non_increasing_time_is_a_parse_error() {
    let input = b"1 0 0 0 0 0 0\n1 0 0 0 0 0 0\n0.5 0 0 0 0 0 0\n1.01 0 0 0 0 0 0\n";
    let mut codec = TextCodec::new(&TextSettings::default());
    let out = decode_all(&mut codec, input);
    assert_eq!(out.len(), 2);
    assert_eq!(codec.counts().parse, 2);
    assert!((out[1].dt_s - 0.01).abs() < 1e-12);
}

#[test]
fn absurd_times_do_not_overflow() {
    let input = b"-1e308 0 0 0 0 0 0
1e308 0 0 0 0 0 0
-1e308 0 0 0 0 0 0
1e-300 0 0 0 0 0 0
1e308 0 0 0 0 0 0
";
    let mut codec = TextCodec::new(&TextSettings::default());
    let out = decode_all(&mut codec, input);
    // Before 0 or after 1e10 s no clock says it: bad lines, not samples (a replay paced by
    // them would wait for ever).
    assert_eq!(out.len(), 1);
    assert_eq!(codec.counts().parse, 4);
    assert!(out.iter().all(|s| s.dt_s.is_finite()));
}

#[test]
fn gaps_count_dropped_and_use_the_period() {
    let mut input = String::new();
    for t in [0.0, 0.01, 0.02, 0.03, 0.07, 0.08] {
        input.push_str(&format!("{t} 0 0 0 0 0 9.8\n"));
    }
    let mut codec = TextCodec::new(&TextSettings::default());
    let out = decode_all(&mut codec, input.as_bytes());
    assert_eq!(out.len(), 6);
    assert_eq!(codec.counts().dropped, 3);
    assert!((out[4].dt_s - 0.01).abs() < 1e-9, "{}", out[4].dt_s);
    assert!((out[5].dt_s - 0.01).abs() < 1e-9);
    // A first step that spans a gap is corrected by the next normal one.
    let mut codec = TextCodec::new(&TextSettings::default());
    let out = decode_all(
        &mut codec,
        b"0 0 0 0 0 0 0\n0.03 0 0 0 0 0 0\n0.04 0 0 0 0 0 0\n0.05 0 0 0 0 0 0\n",
    );
    assert!((out[3].dt_s - 0.01).abs() < 1e-9);
    assert_eq!(codec.counts().dropped, 0);
}

#[test]
fn long_lines_resync_on_the_next_newline() {
    let mut input = b"0 0 0 0 0 0 9.8\n".to_vec();
    input.extend(std::iter::repeat_n(b'7', 2000));
    input.extend_from_slice(b"\n1 0 0 0 0 0 9.8\n");
    let mut codec = TextCodec::new(&TextSettings::default());
    // Fed in small pieces, the long line must never be buffered whole.
    let mut buf = BytesMut::new();
    let mut out = Vec::new();
    for chunk in input.chunks(100) {
        buf.extend_from_slice(chunk);
        while let Some(r) = codec.decode(&mut buf) {
            out.push(r);
        }
        assert!(buf.len() <= MAX_LINE_LEN + 100);
    }
    assert_eq!(out.len(), 2);
    let c = codec.counts();
    assert_eq!((c.length, c.garbage_bytes), (1, 2001));
}

#[test]
fn split_at_every_boundary_decodes_the_same() {
    let s = TextSettings::default();
    let mut stream = Vec::new();
    for i in 0..3 {
        let sample = Sample::new(
            i as f64 * 0.01,
            0.01,
            Vector3::new(1e-5, 2e-5, 7e-5),
            Vector3::new(0.0, 0.1, 9.8),
        );
        encode(&sample, &s, checksum_if(i % 2 == 0), &mut stream);
    }
    let whole = decode_all(&mut TextCodec::new(&s), &stream);
    assert_eq!(whole.len(), 3);
    for cut in 0..=stream.len() {
        let mut codec = TextCodec::new(&s);
        let mut buf = BytesMut::new();
        let mut out = Vec::new();
        for part in [&stream[..cut], &stream[cut..]] {
            buf.extend_from_slice(part);
            while let Some(Record::Sample(r)) = codec.decode(&mut buf) {
                out.push(r);
            }
        }
        while let Some(Record::Sample(r)) = codec.decode_eof(&mut buf) {
            out.push(r);
        }
        assert_eq!(out, whole, "cut at {cut}");
    }
}

#[test]
fn settings_parse_with_the_config_spellings() {
    // What --check-config prints must read back the same.
    let d = TextSettings::default();
    assert_eq!(
        toml::from_str::<TextSettings>(&toml::to_string(&d).unwrap()).unwrap(),
        d
    );
    let s: TextSettings = toml::from_str("gyro_unit = \"rad/s\"\naccel_unit = \"g\"").unwrap();
    assert_eq!(s.gyro_unit, GyroUnit::RadS);
    assert_eq!(s.accel_unit, AccelUnit::G);
    assert_eq!(
        toml::from_str::<TextSettings>("").unwrap(),
        TextSettings::default()
    );
    assert_eq!(TextSettings::default().gyro_unit, GyroUnit::DegH);
    assert!(toml::from_str::<TextSettings>("gyro_unit = \"deg/min\"").is_err());
    assert!(toml::from_str::<TextSettings>("unit = \"g\"").is_err());
}

fn arb_value() -> impl Strategy<Value = f64> {
    prop_oneof![
        -1e3f64..1e3,
        -1e-6f64..1e-6,
        Just(0.0),
        (-300i32..300).prop_map(|e| 10f64.powi(e) * 1.234_567_890_123),
    ]
}

proptest! {
    #[test]
    fn round_trip(
        t0 in 0f64..1e6,
        steps in proptest::collection::vec((1e-4f64..1e-2, [arb_value(), arb_value(), arb_value(), arb_value(), arb_value(), arb_value()]), 1..10),
        gyro_unit in prop_oneof![Just(GyroUnit::RadS), Just(GyroUnit::DegS), Just(GyroUnit::DegH)],
        accel_unit in prop_oneof![Just(AccelUnit::MS2), Just(AccelUnit::G)],
        checksum in any::<bool>(),
    ) {
        let settings = TextSettings { gyro_unit, accel_unit };
        let mut t = t0;
        let mut bytes = Vec::new();
        let mut sent = Vec::new();
        for (dt, v) in &steps {
            t += dt;
            let s = Sample::new(t, *dt, Vector3::new(v[0], v[1], v[2]), Vector3::new(v[3], v[4], v[5]));
            encode(&s, &settings, checksum_if(checksum), &mut bytes);
            sent.push(s);
        }
        let mut codec = TextCodec::new(&settings);
        let out = decode_all(&mut codec, &bytes);
        prop_assert_eq!(out.len(), sent.len());
        for (d, s) in out.iter().zip(&sent) {
            prop_assert_eq!(d.time_s, s.time_s);
            for i in 0..3 {
                prop_assert!((d.gyro[i] - s.gyro[i]).abs() <= 4e-16 * s.gyro[i].abs());
                prop_assert!((d.accel[i] - s.accel[i]).abs() <= 4e-16 * s.accel[i].abs());
            }
        }
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..2000)) {
        let mut codec = TextCodec::new(&TextSettings::default());
        let mut buf = BytesMut::from(&bytes[..]);
        while codec.decode_eof(&mut buf).is_some() {}
        prop_assert!(buf.is_empty());
    }

    #[test]
    fn garbage_lines_between_lines_lose_nothing(
        n in 1usize..20,
        garbage in proptest::collection::vec(proptest::collection::vec(any::<u8>().prop_filter("no newline", |b| *b != b'\n'), 1..100), 20),
    ) {
        let settings = TextSettings::default();
        let mut stream = Vec::new();
        let mut garbage_len = 0u64;
        let mut comments = 0u64;
        for (i, g) in garbage.iter().enumerate().take(n) {
            // A garbage line; one that is blank or a comment is skipped, not counted.
            let blank = parse_line(g) == Ok(None);
            if blank { comments += 1 } else { garbage_len += g.len() as u64 + 1 }
            stream.extend_from_slice(g);
            stream.push(b'\n');
            let s = Sample::new(i as f64, 1.0, Vector3::zeros(), Vector3::new(0.0, 0.0, 9.8));
            encode(&s, &settings, checksum_if(i % 2 == 1), &mut stream);
        }
        let mut codec = TextCodec::new(&settings);
        let out = decode_all(&mut codec, &stream);
        prop_assert_eq!(out.len(), n);
        let c = codec.counts();
        prop_assert_eq!(c.garbage_bytes, garbage_len);
        prop_assert_eq!(c.bad(), n as u64 - comments);
    }
}

fn checksum_if(on: bool) -> Checksum {
    if on {
        Checksum::Appended
    } else {
        Checksum::Omitted
    }
}
