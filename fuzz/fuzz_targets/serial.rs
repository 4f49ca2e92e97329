// Shared by the serial targets: decode the input whole and split in two at a point the input
// chooses, and check that both give the same records and the same counts. Nothing may panic,
// nothing may be left in the buffer, and `good` must count the records.

use bytes::BytesMut;
use gyrolat_core::frame::{SerialCodec, SerialProtocol};
use gyrolat_core::Record;

fn run(
    protocol: &SerialProtocol,
    parts: &[&[u8]],
) -> (Vec<Record>, gyrolat_core::frame::FrameCounts) {
    let mut codec = SerialCodec::new(protocol);
    let mut buf = BytesMut::new();
    let mut out = Vec::new();
    for part in parts {
        buf.extend_from_slice(part);
        out.extend(codec.records(&mut buf));
    }
    while let Some(r) = codec.decode_eof(&mut buf) {
        out.push(r);
    }
    assert!(buf.is_empty(), "bytes left after decode_eof");
    let counts = codec.counts();
    assert_eq!(counts.good, out.len() as u64);
    (out, counts)
}

pub fn check(protocol: &SerialProtocol, data: &[u8]) {
    let Some((&split, rest)) = data.split_first() else {
        return;
    };
    let cut = usize::from(split) * rest.len() / 255;
    let whole = run(protocol, &[rest]);
    let split = run(protocol, &[&rest[..cut], &rest[cut..]]);
    // Compared as text, so that the NaN an invalid rate_hz of 0 makes (validate() refuses it;
    // the decoder must still not panic) compares equal to itself.
    assert_eq!(
        format!("{whole:?}"),
        format!("{split:?}"),
        "a split at {cut} changed the result"
    );
}
