#![no_main]
//! Text-line decoder: arbitrary bytes, every unit setting, any split, the samples' times; and
//! `parse_line` alone.

use bytes::BytesMut;
use gyrolat_core::frame::text::{AccelUnit, GyroUnit, TextSettings};
use gyrolat_core::frame::{SerialCodec, SerialProtocol};
use gyrolat_core::fuzzing::{self, MAX_SAMPLE_TIME_S};
use gyrolat_core::Record;
use libfuzzer_sys::fuzz_target;

#[path = "serial.rs"]
mod serial;

fuzz_target!(|data: &[u8]| {
    let Some((&choice, rest)) = data.split_first() else {
        return;
    };
    let settings = TextSettings {
        gyro_unit: [GyroUnit::RadS, GyroUnit::DegS, GyroUnit::DegH][usize::from(choice % 3)],
        accel_unit: [AccelUnit::MS2, AccelUnit::G][usize::from(choice >> 2 & 1)],
    };
    serial::check(&SerialProtocol::Text(settings.clone()), rest);
    // Every sample's time is one a clock says, rising, with a finite interval: an absurd
    // timestamp (1e300, negative, backwards) is a bad line, never a sample.
    let mut codec = SerialCodec::new(&SerialProtocol::Text(settings));
    let mut buf = BytesMut::from(rest);
    let mut last = f64::NEG_INFINITY;
    while let Some(r) = codec.decode_eof(&mut buf) {
        if let Record::Sample(s) = r {
            assert!((0.0..=MAX_SAMPLE_TIME_S).contains(&s.time_s) && s.time_s > last);
            assert!(s.dt_s.is_finite());
            last = s.time_s;
        }
    }
    fuzzing::text_line(rest);
});
