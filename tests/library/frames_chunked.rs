//! The serial codecs over reads of awkward sizes, as the serial and replay sources drive them
//! (`records` on what has arrived, `decode_eof` at the end): garbage, frames split anywhere, and
//! a stream that ends in the middle of a frame, which must end cleanly and count the cut-off
//! frame.

use bytes::BytesMut;
use gyrolat::Record;
use gyrolat::Sample;
use gyrolat::frame::{SerialCodec, SerialProtocol, kvh, stim300, text};
use nalgebra::Vector3;

fn sample(i: usize) -> Sample {
    Sample::new(
        i as f64 * 1e-3,
        1e-3,
        Vector3::new(7.29e-5, -1e-6 * i as f64, 2e-5),
        Vector3::new(0.01, -0.02, 9.81),
    )
}

/// `data` handed to the codec in chunks of 1, 2, … 7 bytes, like a serial port at a bad moment.
fn read_all(protocol: &SerialProtocol, data: Vec<u8>) -> (Vec<Record>, SerialCodec) {
    let mut codec = SerialCodec::new(protocol);
    let mut buf = BytesMut::new();
    let mut out = Vec::new();
    let (mut pos, mut next) = (0, 0);
    while pos < data.len() {
        let n = (next % 7 + 1).min(data.len() - pos);
        buf.extend_from_slice(&data[pos..pos + n]);
        out.extend(codec.records(&mut buf));
        pos += n;
        next += 1;
    }
    out.extend(std::iter::from_fn(|| codec.decode_eof(&mut buf)));
    assert!(
        buf.is_empty(),
        "the end of the stream leaves nothing behind"
    );
    (out, codec)
}

#[test]
fn kvh_in_chunks() {
    let settings = kvh::KvhSettings::default();
    let mut data = b"line noise \xFE\x81".to_vec();
    for i in 0..50 {
        kvh::encode(&sample(i), &settings, kvh::KvhFormat::A, i as u8, &mut data);
    }
    kvh::encode_bit(kvh::BitMessage::Bit, &[], &mut data);
    let mut last = Vec::new();
    kvh::encode(&sample(50), &settings, kvh::KvhFormat::A, 50, &mut last);
    data.extend_from_slice(&last[..20]); // cut off by the end of the capture
    let (records, codec) = read_all(&SerialProtocol::Kvh1750(settings), data);
    assert_eq!(records.len(), 51);
    assert!(matches!(records[50], Record::SelfTest { passed: true }));
    let c = codec.counts();
    assert_eq!((c.good, c.length, c.garbage_bytes), (51, 1, 13 + 20));
}

#[test]
fn stim300_in_chunks() {
    let settings = stim300::Stim300Settings::default();
    let mut data = Vec::new();
    for i in 0..50 {
        stim300::encode(
            &sample(i),
            &settings,
            0x93,
            i as u8,
            stim300::LineEnd::CrLf,
            &mut data,
        )
        .unwrap();
    }
    data.extend_from_slice(&[0x93, 0x00, 0x01]);
    let (records, codec) = read_all(&SerialProtocol::Stim300(settings), data);
    assert_eq!(records.len(), 50);
    let c = codec.counts();
    assert_eq!((c.good, c.length, c.dropped), (50, 1, 0));
}

#[test]
fn text_in_chunks() {
    let settings = text::TextSettings::default();
    let mut data = b"# t gx gy gz ax ay az\n".to_vec();
    for i in 0..50 {
        text::encode(
            &sample(i),
            &settings,
            if i % 2 == 0 {
                text::Checksum::Appended
            } else {
                text::Checksum::Omitted
            },
            &mut data,
        );
    }
    data.extend_from_slice(b"0.05 0 0 0 0 0 9.81"); // a last line without a newline
    let (records, codec) = read_all(&SerialProtocol::Text(settings), data);
    assert_eq!(records.len(), 51);
    assert_eq!(codec.counts().bad(), 0);
}
