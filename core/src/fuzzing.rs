//! What the fuzz targets (`fuzz/`) reach besides the public API: the line parsers, with the
//! invariants the targets hold them to. Compiled only under `--cfg fuzzing`, which `cargo fuzz`
//! sets; not part of the crate's interface (`core/api.txt`).

use bytes::BytesMut;

use crate::frame::MAX_TIME_S;
use crate::frame::candump::{self, CandumpCodec};
use crate::frame::text;

/// `candump::parse_line` on `line`: what parses has a time a clock says, and formats and parses
/// back to the same frame.
pub fn candump_line(line: &str) {
    if let Ok(Some(frame)) = candump::parse_line(line) {
        // A timestamp no clock says (after 1e10 s) is a bad line, never a frame.
        assert!((0.0..=MAX_TIME_S).contains(&frame.time_s()));
        let again = candump::parse_line(&candump::format_candump_line(&frame, "can0"))
            .expect("a formatted line parses")
            .expect("a formatted line is a frame");
        assert_eq!(
            (again.id(), again.is_extended(), again.kind(), again.len()),
            (frame.id(), frame.is_extended(), frame.kind(), frame.len())
        );
        assert_eq!(again.data(), frame.data());
    }
}

/// The candump log codec over `data`: nothing is left, and `good` counts the frames.
pub fn candump_log(data: &[u8]) {
    let mut codec = CandumpCodec::new();
    let mut buf = BytesMut::from(data);
    let mut n = 0;
    while codec.decode_eof(&mut buf).is_some() {
        n += 1;
    }
    assert!(buf.is_empty());
    assert_eq!(codec.counts().good, n);
}

/// `text::parse_line` on `line`: what parses is finite.
pub fn text_line(line: &[u8]) {
    if let Ok(Some(line)) = text::parse_line(line) {
        assert!(line.t.is_finite());
        assert!(line.gyro.iter().chain(&line.accel).all(|v| v.is_finite()));
    }
}

/// The latest time a sample may carry (the text target checks every sample against it).
pub const MAX_SAMPLE_TIME_S: f64 = MAX_TIME_S;
