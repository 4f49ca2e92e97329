#![no_main]
//! candump lines: `parse_line` on arbitrary text (what parses must format and parse back to the
//! same frame, and its time is one a clock says), and the log codec on arbitrary bytes.

use bytes::BytesMut;
use gyrolat_core::frame::MAX_TIME_S;
use gyrolat_core::frame::candump::{CandumpCodec, format_line, parse_line};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        for line in text.split('\n') {
            if let Ok(Some(frame)) = parse_line(line) {
                // A timestamp no clock says (after 1e10 s) is a bad line, never a frame.
                assert!((0.0..=MAX_TIME_S).contains(&frame.time_s()));
                let again = parse_line(&format_line(&frame, "can0"))
                    .expect("a formatted line parses")
                    .expect("a formatted line is a frame");
                assert_eq!(
                    (again.id(), again.is_extended(), again.kind(), again.len()),
                    (frame.id(), frame.is_extended(), frame.kind(), frame.len())
                );
                assert_eq!(again.data(), frame.data());
            }
        }
    }
    let mut codec = CandumpCodec::new();
    let mut buf = BytesMut::from(data);
    let mut n = 0;
    while let Some(_frame) = codec.decode_eof(&mut buf) {
        n += 1;
    }
    assert!(buf.is_empty());
    assert_eq!(codec.counts().good, n);
});
