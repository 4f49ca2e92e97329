//! The serial codecs inside `FramedRead`, as the daemon uses them: reads of awkward sizes, garbage,
//! and a stream that ends in the middle of a frame. `decode_eof` must end the stream cleanly (the
//! trait's default would fail with "bytes remaining on stream") and count the cut-off frame.

use std::io;
use std::pin::Pin;
use std::task::{Context, Poll};

use futures::StreamExt;
use gyrolat::frame::{SerialCodec, SerialProtocol, kvh, stim300, text};
use gyrolat::sample::Record;
use gyrolat::sample::Sample;
use nalgebra::Vector3;
use tokio::io::{AsyncRead, ReadBuf};
use tokio_util::codec::FramedRead;

/// A reader that hands out its bytes in chunks of 1, 2, … 7 bytes, like a serial port at a bad
/// moment.
struct Chunked {
    data: Vec<u8>,
    pos: usize,
    next: usize,
}

impl AsyncRead for Chunked {
    fn poll_read(
        mut self: Pin<&mut Self>,
        _cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let n = (self.next % 7 + 1)
            .min(self.data.len() - self.pos)
            .min(buf.remaining());
        let start = self.pos;
        buf.put_slice(&self.data[start..start + n]);
        self.pos += n;
        self.next += 1;
        Poll::Ready(Ok(()))
    }
}

fn sample(i: usize) -> Sample {
    Sample::new(
        i as f64 * 1e-3,
        1e-3,
        Vector3::new(7.29e-5, -1e-6 * i as f64, 2e-5),
        Vector3::new(0.01, -0.02, 9.81),
    )
}

async fn read_all(protocol: &SerialProtocol, data: Vec<u8>) -> (Vec<Record>, SerialCodec) {
    let reader = Chunked {
        data,
        pos: 0,
        next: 0,
    };
    let mut framed = FramedRead::new(reader, SerialCodec::new(protocol));
    let mut out = Vec::new();
    while let Some(record) = framed.next().await {
        out.push(record.expect("the codecs never fail the stream"));
    }
    let codec = framed.decoder().clone();
    (out, codec)
}

#[tokio::test]
async fn kvh_through_framed_read() {
    let settings = kvh::KvhSettings::default();
    let mut data = b"line noise \xFE\x81".to_vec();
    for i in 0..50 {
        kvh::encode(&sample(i), &settings, kvh::KvhFormat::A, i as u8, &mut data);
    }
    kvh::encode_bit(kvh::BitMessage::Bit, &[], &mut data);
    let mut last = Vec::new();
    kvh::encode(&sample(50), &settings, kvh::KvhFormat::A, 50, &mut last);
    data.extend_from_slice(&last[..20]); // cut off by the end of the capture
    let (records, codec) = read_all(&SerialProtocol::Kvh1750(settings), data).await;
    assert_eq!(records.len(), 51);
    assert!(matches!(records[50], Record::SelfTest { passed: true }));
    let c = codec.counts();
    assert_eq!((c.good, c.length, c.garbage_bytes), (51, 1, 13 + 20));
}

#[tokio::test]
async fn stim300_through_framed_read() {
    let settings = stim300::Stim300Settings::default();
    let mut data = Vec::new();
    for i in 0..50 {
        stim300::encode(&sample(i), &settings, 0x93, i as u8, true, &mut data).unwrap();
    }
    data.extend_from_slice(&[0x93, 0x00, 0x01]);
    let (records, codec) = read_all(&SerialProtocol::Stim300(settings), data).await;
    assert_eq!(records.len(), 50);
    let c = codec.counts();
    assert_eq!((c.good, c.length, c.dropped), (50, 1, 0));
}

#[tokio::test]
async fn text_through_framed_read() {
    let settings = text::TextSettings::default();
    let mut data = b"# t gx gy gz ax ay az\n".to_vec();
    for i in 0..50 {
        text::encode(&sample(i), &settings, i % 2 == 0, &mut data);
    }
    data.extend_from_slice(b"0.05 0 0 0 0 0 9.81"); // a last line without a newline
    let (records, codec) = read_all(&SerialProtocol::Text(settings), data).await;
    assert_eq!(records.len(), 51);
    assert_eq!(codec.counts().bad(), 0);
}
