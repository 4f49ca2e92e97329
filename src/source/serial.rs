//! The serial source: a port opened and configured by tokio-serial (raw, 8N1, exclusive), read
//! at a pace into one buffer that the protocol's codec decodes ([`SerialCodec::records`]). On
//! unplug, EOF or error it reports the outage once and tries again every
//! [`super::RETRY_INTERVAL`].
//!
//! Why a pace: a UART delivers bytes in small chunks (a fast one, every millisecond), and a
//! reader that wakes for each costs more than the decoding. So while bytes flow the session
//! reads, then sleeps [`read_period`] with the port not even registered with the reactor: long
//! enough that a read takes many frames, short enough that the tty's 4 KiB line buffer is never
//! three quarters full at the line's full rate. A port found empty is waited on until it is readable.

use super::{BATCH, CloseReason, Sink, SourceEvent, read_into, readable, reopening};
use crate::frame::{FrameCounts, SerialCodec, SerialProtocol};
use crate::sample::Record;
use bytes::BytesMut;
use std::os::fd::{AsRawFd, BorrowedFd};
use std::path::Path;
use std::time::Duration;
use tokio::time::Instant;
use tokio_util::codec::Decoder;

/// The n_tty line discipline's read buffer, bytes (`N_TTY_BUF_SIZE`): what the kernel holds for
/// a reader before it throttles the line.
const TTY_BUFFER: usize = 4096;
/// The longest wait between reads, whatever the baud rate.
const MAX_READ_PERIOD: Duration = Duration::from_millis(20);
/// The shortest.
const MIN_READ_PERIOD: Duration = Duration::from_millis(1);

/// The wait between reads at `baud` (8N1: ten bits a byte): the time the line takes to fill
/// three quarters of the tty's buffer, within 1–20 ms (the quarter left is 2.5 ms of slack at
/// 4 Mbaud for a late wake-up). 921600 baud: 20 ms; 4147200 baud (a KVH at 5 kHz): 7.4 ms.
pub(crate) fn read_period(baud: u32) -> Duration {
    let bytes_per_s = f64::from(baud.max(1)) / 10.0;
    Duration::from_secs_f64((TTY_BUFFER as f64 * 0.75) / bytes_per_s)
        .clamp(MIN_READ_PERIOD, MAX_READ_PERIOD)
}

/// Reads `device` until cancelled, reopening it whenever it goes away.
pub(crate) async fn run(device: &Path, baud: u32, protocol: &SerialProtocol, sink: Sink) {
    let name = device.display().to_string();
    // A descriptor made non-blocking, not registered with the reactor (tokio-serial's own
    // stream would be, for good).
    let open = || {
        let port = tokio_serial::new(name.clone(), baud)
            .open_native()
            .map_err(std::io::Error::from)?;
        set_nonblocking(&port)?;
        Ok((port, format!("{name} at {baud} baud")))
    };
    let period = read_period(baud);
    reopening(&sink, &name, open, |port| {
        session(port, SerialCodec::new(protocol), period, &sink)
    })
    .await;
}

/// Sets `O_NONBLOCK` on the port's descriptor (the serialport crate clears it after opening).
fn set_nonblocking(port: &impl AsRawFd) -> std::io::Result<()> {
    use nix::fcntl::{FcntlArg, OFlag, fcntl};
    // SAFETY: the port owns the descriptor and is alive for the call.
    let fd = unsafe { BorrowedFd::borrow_raw(port.as_raw_fd()) };
    let flags = OFlag::from_bits_retain(fcntl(fd, FcntlArg::F_GETFL)?);
    fcntl(fd, FcntlArg::F_SETFL(flags | OFlag::O_NONBLOCK))?;
    Ok(())
}

/// Reads one opened port until it closes (`None` if cancelled first).
async fn session(
    port: impl AsRawFd,
    mut codec: SerialCodec,
    period: Duration,
    sink: &Sink,
) -> Option<(CloseReason, FrameCounts)> {
    // `port` owns the descriptor and outlives the loop.
    let fd = port.as_raw_fd();
    let mut buf = BytesMut::with_capacity(2 * TTY_BUFFER);
    let reason = loop {
        let read = read_into(fd, &mut buf, 2 * TTY_BUFFER);
        let read_at = Instant::now();
        match read {
            Ok(0) => break CloseReason::EndOfFile,
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => tokio::select! {
                _ = sink.cancelled() => return None,
                r = readable(fd) => match r {
                    Ok(()) => continue,
                    Err(e) => break CloseReason::Read(e),
                },
            },
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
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
        assert!(fast > Duration::from_millis(7) && fast < Duration::from_millis(8));
        assert_eq!(read_period(u32::MAX), MIN_READ_PERIOD);
        assert_eq!(read_period(0), MAX_READ_PERIOD);
    }
}
