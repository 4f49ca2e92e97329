//! The serial source: tokio-serial's `SerialStream`, read at a pace into one buffer that the
//! protocol's codec decodes ([`SerialCodec::records`]). On unplug, EOF or error it reports the
//! outage once and tries again every [`super::RETRY_INTERVAL`].
//!
//! Why a pace: a UART delivers bytes in small chunks (a fast one, every millisecond), and a
//! reader that wakes for each costs more than the decoding. So after each read the session
//! waits [`read_period`] before the next: long enough that a read takes many frames, short
//! enough that the tty's 4 KiB line buffer is never half full at the line's full rate.

use super::{BATCH, CloseReason, Sink, SourceEvent, reopening};
use crate::frame::{FrameCounts, SerialCodec, SerialProtocol};
use crate::sample::Record;
use bytes::BytesMut;
use std::path::Path;
use std::time::Duration;
use tokio::io::AsyncReadExt;
use tokio::time::Instant;
use tokio_util::codec::Decoder;

/// The n_tty line discipline's read buffer, bytes (`N_TTY_BUF_SIZE`): what the kernel holds for
/// a reader before it throttles the line.
const TTY_BUFFER: usize = 4096;
/// The longest wait between reads, whatever the baud rate.
const MAX_READ_PERIOD: Duration = Duration::from_millis(20);
/// The shortest.
const MIN_READ_PERIOD: Duration = Duration::from_millis(1);
/// Room made in the buffer before each read, bytes: more than the tty ever holds.
const READ_CHUNK: usize = 16 * 1024;

/// The wait between reads at `baud` (8N1: ten bits a byte): the time the line takes to fill
/// half of the tty's buffer, within 1–20 ms. 921600 baud: 20 ms; 4147200 baud (a KVH at
/// 5 kHz): 4.9 ms.
pub fn read_period(baud: u32) -> Duration {
    let bytes_per_s = f64::from(baud.max(1)) / 10.0;
    Duration::from_secs_f64((TTY_BUFFER as f64 / 2.0) / bytes_per_s)
        .clamp(MIN_READ_PERIOD, MAX_READ_PERIOD)
}

/// Reads `device` until cancelled, reopening it whenever it goes away.
pub async fn run(device: &Path, baud: u32, protocol: &SerialProtocol, sink: Sink) {
    let name = device.display().to_string();
    let open = || {
        tokio_serial::SerialStream::open(&tokio_serial::new(name.clone(), baud))
            .map(|port| (port, format!("{name} at {baud} baud")))
            .map_err(std::io::Error::from)
    };
    let period = read_period(baud);
    reopening(&sink, &name, open, |port| {
        session(port, SerialCodec::new(protocol), period, &sink)
    })
    .await;
}

/// Reads one opened port until it closes (`None` if cancelled first).
async fn session(
    mut port: tokio_serial::SerialStream,
    mut codec: SerialCodec,
    period: Duration,
    sink: &Sink,
) -> Option<(CloseReason, FrameCounts)> {
    let mut buf = BytesMut::with_capacity(READ_CHUNK);
    let reason = loop {
        buf.reserve(READ_CHUNK);
        let read = tokio::select! {
            _ = sink.cancelled() => return None,
            r = port.read_buf(&mut buf) => r,
        };
        let read_at = Instant::now();
        match read {
            Ok(0) => break CloseReason::EndOfFile,
            Ok(_) => {}
            Err(e) => break CloseReason::Read(e),
        }
        if !send(&mut codec, &mut buf, sink).await {
            return None;
        }
        if !sink.sleep_until(read_at + period).await {
            return None;
        }
    };
    // Closed means closed: let go of the port before saying so; what is left in the buffer is
    // a frame cut short, counted as such.
    drop(port);
    let tail: Vec<Record> =
        std::iter::from_fn(|| codec.decode_eof(&mut buf).ok().flatten()).collect();
    if !tail.is_empty() && !sink.send(SourceEvent::Records(tail, codec.counts())).await {
        return None;
    }
    Some((reason, codec.counts()))
}

/// Decodes the whole frames in `buf` and sends them, [`BATCH`] at most at a time; false when
/// the daemon is stopping.
async fn send(codec: &mut SerialCodec, buf: &mut BytesMut, sink: &Sink) -> bool {
    loop {
        let records: Vec<Record> = codec.records(buf).take(BATCH).collect();
        let last = records.len() < BATCH;
        if !sink
            .send(SourceEvent::Records(records, codec.counts()))
            .await
        {
            return false;
        }
        if last {
            return true;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_read_period_follows_the_baud_rate() {
        assert_eq!(read_period(921_600), MAX_READ_PERIOD);
        let fast = read_period(4_147_200);
        assert!(fast > Duration::from_millis(4) && fast < Duration::from_millis(5));
        assert_eq!(read_period(u32::MAX), MIN_READ_PERIOD);
        assert_eq!(read_period(0), MAX_READ_PERIOD);
    }
}
