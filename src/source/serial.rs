//! The serial source: a port opened and configured by tokio-serial (raw, 8N1, exclusive), read
//! at a pace into one buffer that the protocol's codec decodes ([`SerialCodec::records`]). On
//! unplug, EOF or error it reports the outage once and tries again every
//! [`super::reopen::RETRY_INTERVAL`].
//!
//! Why a pace: a UART delivers bytes in small chunks (a fast one, every millisecond), and a
//! reader that wakes for each costs more than the decoding. So while bytes flow the session
//! reads, then sleeps with the port not even registered with the reactor ([`Pace`]): long
//! enough that a read takes many frames, short enough that the tty's 4 KiB line buffer is never
//! more than half full at the rate the device sends, nor three quarters full at the line's full
//! rate. A port found empty is waited on until it is readable.

use super::event::{BATCH, CloseReason, Sink, SourceEvent};
use super::record::{Recorder, Shared};
use super::reopen::reopening;
use crate::Record;
use crate::frame::{FrameCounts, SerialCodec, SerialProtocol};
use crate::port::fd::{read_into, readable};
use crate::port::serial::set_nonblocking;
use bytes::BytesMut;
use std::os::fd::AsRawFd;
use std::path::Path;
use std::time::Duration;
use tokio::time::Instant;

/// The n_tty line discipline's read buffer, bytes (`N_TTY_BUF_SIZE`): what the kernel holds for
/// a reader before it throttles the line.
const TTY_BUFFER: usize = 4096;
/// The longest wait between reads, whatever the baud rate.
const MAX_READ_PERIOD: Duration = Duration::from_millis(20);
/// The shortest.
const MIN_READ_PERIOD: Duration = Duration::from_millis(1);

/// The shortest wait between reads at `baud` (8N1: ten bits a byte): the time the line takes
/// to fill three quarters of the tty's buffer, within 1–20 ms (the quarter left is 2.5 ms of
/// slack at 4 Mbaud for a late wake-up). 921600 baud: 20 ms; 4147200 baud: 7.4 ms.
pub(crate) fn read_period(baud: u32) -> Duration {
    Duration::from_secs_f64((TTY_BUFFER as f64 * 0.75) / line_rate(baud))
        .clamp(MIN_READ_PERIOD, MAX_READ_PERIOD)
}

/// Bytes a second the line carries at `baud`, 8N1.
fn line_rate(baud: u32) -> f64 {
    f64::from(baud.max(1)) / 10.0
}

/// When to read next: half the tty's buffer at the rate the device is seen to send (a KVH at
/// 5 kHz, 180 kB/s: 11 ms), never sooner than [`read_period`] nor later than 20 ms. The rate
/// is a running mean of what each read brings over the time since the one before; a port that
/// fell silent starts again from the line rate.
#[derive(Clone, Debug)]
pub(crate) struct Pace {
    line: f64,
    shortest: Duration,
    /// Bytes a second, as seen.
    rate: f64,
    last: Option<Instant>,
}

impl Pace {
    /// A pace for a line at `baud`, before any read.
    pub(crate) fn new(baud: u32) -> Pace {
        Pace {
            line: line_rate(baud),
            shortest: read_period(baud),
            rate: line_rate(baud),
            last: None,
        }
    }

    /// The port had nothing to read: the next bytes may come at any rate.
    pub(crate) fn idle(&mut self) {
        self.rate = self.line;
        self.last = None;
    }

    /// `n` bytes were read at `now`: when to read again.
    pub(crate) fn after(&mut self, n: usize, now: Instant) -> Instant {
        if let Some(last) = self.last.replace(now) {
            let dt = now.saturating_duration_since(last).as_secs_f64();
            if dt > 0.0 {
                let seen = (n as f64 / dt).min(self.line);
                self.rate += (seen - self.rate) / 8.0;
            }
        }
        let wait = Duration::from_secs_f64((TTY_BUFFER as f64 / 2.0) / self.rate.max(1.0));
        now + wait.clamp(self.shortest, MAX_READ_PERIOD)
    }
}

/// Reads `device` until cancelled, reopening it whenever it goes away.
pub(crate) async fn run(
    device: &Path,
    baud: u32,
    protocol: &SerialProtocol,
    recorder: Option<Recorder>,
    sink: Sink,
) {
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
    let recorder = recorder.map(Shared::new);
    reopening(&sink, &name, open, |port| {
        session(
            port,
            SerialCodec::new(protocol),
            Pace::new(baud),
            recorder.clone(),
            &sink,
        )
    })
    .await;
    if let Some(r) = recorder {
        r.finish().await;
    }
}

/// The UART's ioctls, in a module of their own as serialport-rs keeps its own: nix's macro
/// makes the function `pub`, and this keeps it to this file.
mod ioctl {
    use nix::libc::c_int;

    /// `struct serial_icounter_struct` (linux/serial.h), which `TIOCGICOUNT` fills: a UART
    /// driver's interrupt counters since the port was set up. libc does not declare it.
    #[repr(C)]
    #[derive(Clone, Copy, Debug, Default)]
    pub(super) struct SerialIcounter {
        pub(super) cts: c_int,
        pub(super) dsr: c_int,
        pub(super) rng: c_int,
        pub(super) dcd: c_int,
        pub(super) rx: c_int,
        pub(super) tx: c_int,
        pub(super) frame: c_int,
        /// Characters the UART received with no room in its FIFO.
        pub(super) overrun: c_int,
        pub(super) parity: c_int,
        pub(super) brk: c_int,
        /// Characters the tty layer had no buffer for.
        pub(super) buf_overrun: c_int,
        pub(super) reserved: [c_int; 9],
    }

    // The kernel's layout: twenty ints.
    const _: () = assert!(size_of::<SerialIcounter>() == 20 * size_of::<c_int>());

    nix::ioctl_read_bad!(
        /// `TIOCGICOUNT`: the counters of the UART behind `fd`.
        tiocgicount,
        nix::libc::TIOCGICOUNT,
        SerialIcounter
    );
}

/// A UART's overruns, where its driver counts them (`TIOCGICOUNT`; a pty or a USB adapter
/// may not): bytes lost because the daemon or the kernel did not read them in time, turned
/// into the frames they cost by a [`LossLedger`].
struct Overruns {
    fd: std::os::fd::RawFd,
    /// `overrun + buf_overrun` at the last reading; `None` once the driver says it has no
    /// counters.
    last: Option<i64>,
    ledger: LossLedger,
    next: Instant,
}

impl Overruns {
    fn new(fd: std::os::fd::RawFd) -> Overruns {
        let mut o = Overruns {
            fd,
            last: None,
            ledger: LossLedger::default(),
            next: Instant::now(),
        };
        o.last = o.read();
        o
    }

    fn read(&self) -> Option<i64> {
        let mut c = ioctl::SerialIcounter::default();
        // SAFETY: the descriptor is the open port's, and `c` is the struct the kernel writes.
        unsafe { ioctl::tiocgicount(self.fd, &mut c) }.ok()?;
        Some(i64::from(c.overrun) + i64::from(c.buf_overrun))
    }

    /// The frames lost to overruns so far, the driver asked at most once a second; `counts`
    /// are the decoder's now and `bytes` all bytes read this session.
    fn poll(&mut self, counts: &FrameCounts, bytes: u64) -> u64 {
        if let Some(last) = self.last
            && Instant::now() >= self.next
        {
            self.next = Instant::now() + Duration::from_secs(1);
            let now = self.read().unwrap_or(last);
            let lost = u64::try_from(now - last).unwrap_or(0);
            self.last = Some(now);
            return self.ledger.poll(lost, counts, bytes);
        }
        self.ledger.frames
    }
}

/// A UART's lost bytes turned into the frames they cost, each loss counted once.
///
/// `TIOCGICOUNT`'s `overrun` and `buf_overrun` count characters (an overrun event loses at
/// least one), not frames: a run of `n` lost bytes cuts into ⌈n / L⌉ or ⌈n / L⌉ + 1 frames of
/// `L` bytes. The decoder sees a short loss itself, as the counter gap (`dropped`) and the
/// frame cut in two (one `crc`): adding the bytes as well would count it twice. A long loss it
/// cannot see (a KVH counter wraps at 128 frames, and a gap over 64 reads as a restart), nor
/// any loss in a protocol without a counter. So a loss the driver reports is settled at the
/// next poll, when the decoder has read past it: what its bytes cost, less what the decoder
/// counted lost (dropped and bad) from the poll before the loss to now, is added to `frames`.
/// What the device dropped itself in the same second can hide an overrun's count; nothing is
/// ever counted twice.
#[derive(Debug, Default)]
struct LossLedger {
    /// Bytes lost and not yet settled, with the decoder's lost count from before them.
    pending: Option<(u64, u64)>,
    /// The decoder's lost count at the last poll.
    seen: u64,
    /// Frames lost to overruns, settled.
    frames: u64,
}

impl LossLedger {
    /// One poll: `lost` bytes the driver lost since the last; `counts` the decoder's now;
    /// `bytes` all bytes read so far (with the good frames, the stream's bytes per frame).
    /// Returns the frames lost to overruns so far.
    fn poll(&mut self, lost: u64, counts: &FrameCounts, bytes: u64) -> u64 {
        let seen = counts.lost() + counts.bad();
        if let Some((n, before)) = self.pending
            && counts.good > 0
        {
            // Bytes per frame as the stream shows them (garbage included: the cost errs low).
            let cost = n.saturating_mul(counts.good).div_ceil(bytes.max(1));
            self.frames += cost.saturating_sub(seen.saturating_sub(before));
            self.pending = None;
        }
        if lost > 0 {
            self.pending = Some(match self.pending {
                Some((n, before)) => (n + lost, before),
                None => (lost, self.seen),
            });
        }
        self.seen = seen;
        self.frames
    }
}

/// Reads one opened port until it closes (`None` if cancelled first).
async fn session(
    port: impl AsRawFd,
    mut codec: SerialCodec,
    mut pace: Pace,
    recorder: Option<Shared>,
    sink: &Sink,
) -> Option<(CloseReason, FrameCounts)> {
    // A file per session: what one decoder saw.
    let _file = recorder.as_ref().map(Shared::session);
    // `port` owns the descriptor and outlives the loop.
    let fd = port.as_raw_fd();
    let mut buf = BytesMut::with_capacity(2 * TTY_BUFFER);
    let mut overruns = Overruns::new(fd);
    let mut bytes = 0u64;
    let reason = loop {
        let read = read_into(fd, &mut buf, 2 * TTY_BUFFER);
        let read_at = Instant::now();
        let n = match read {
            Ok(0) => break CloseReason::EndOfFile,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => tokio::select! {
                _ = sink.cancelled() => return None,
                r = readable(fd) => match r {
                    Ok(()) => {
                        pace.idle();
                        continue;
                    }
                    Err(e) => break CloseReason::Read(e),
                },
            },
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => break CloseReason::Read(e),
        };
        bytes += n as u64;
        if let Some(r) = &recorder {
            r.write(&buf[buf.len() - n..]);
        }
        let overrun = overruns.poll(&codec.counts(), bytes);
        if !send(&mut codec, &mut buf, overrun, sink).await {
            return None;
        }
        if !sink.sleep_until(pace.after(n, read_at)).await {
            return None;
        }
    };
    // Closed means closed: let go of the port before saying so; what is left in the buffer is
    // a frame cut short, counted as such.
    drop(port);
    let tail: Vec<Record> = std::iter::from_fn(|| codec.decode_eof(&mut buf)).collect();
    // A loss the driver reported last is settled against all the decoder has seen.
    let counts = codec.counts();
    let overrun = overruns.ledger.poll(0, &counts, bytes);
    let counts = with_overruns(counts, overrun);
    let health = codec.health();
    if !tail.is_empty() && !sink.send(SourceEvent::Records(tail, counts, health)).await {
        return None;
    }
    Some((reason, counts))
}

/// The decoder's counts with the UART's overruns.
fn with_overruns(counts: FrameCounts, overrun: u64) -> FrameCounts {
    FrameCounts { overrun, ..counts }
}

/// Decodes the whole frames in `buf` and sends them, [`BATCH`] at most at a time, with the
/// UART's `overrun` count; false when the daemon is stopping.
async fn send(codec: &mut SerialCodec, buf: &mut BytesMut, overrun: u64, sink: &Sink) -> bool {
    loop {
        let records: Vec<Record> = codec.records(buf).take(BATCH).collect();
        let last = records.len() < BATCH;
        if !sink
            .send(SourceEvent::Records(
                records,
                with_overruns(codec.counts(), overrun),
                codec.health(),
            ))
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
    use crate::Sample;
    use crate::frame::kvh::{self, KvhFormat, KvhSettings};
    use nalgebra::Vector3;

    /// `frames` KVH Format A frames at 1 kHz, with `lost` bytes cut out at byte `at`, decoded
    /// the way a session does: the bytes before the cut, a poll at which the driver reports
    /// the loss, the rest, and the poll that settles it. The counts then, `overrun` set.
    fn lose(frames: u64, at: usize, lost: usize) -> FrameCounts {
        let settings = KvhSettings::default();
        let mut stream = Vec::new();
        for k in 0..frames {
            let t = k as f64 / 1000.0;
            let gyro = Vector3::new(1e-6, -2e-6, 3e-6);
            let sample = Sample::new(t, 1e-3, gyro, Vector3::new(0.1, -0.2, 9.8));
            kvh::encode(
                &sample,
                &settings,
                KvhFormat::A,
                (k % 128) as u8,
                &mut stream,
            );
        }
        let after: Vec<u8> = stream[at + lost..].to_vec();
        stream.truncate(at);
        let mut codec = SerialCodec::new(&SerialProtocol::Kvh1750(settings));
        let mut ledger = LossLedger::default();
        let mut read = 0u64;
        let decode = |codec: &mut SerialCodec, bytes: &[u8], read: &mut u64| {
            *read += bytes.len() as u64;
            let mut buf = BytesMut::from(bytes);
            codec.records(&mut buf).count();
            assert!(buf.len() < 36, "whole frames left undecoded");
            buf.to_vec()
        };
        ledger.poll(0, &codec.counts(), read);
        let mut tail = decode(&mut codec, &stream, &mut read);
        ledger.poll(lost as u64, &codec.counts(), read);
        tail.extend_from_slice(&after);
        decode(&mut codec, &tail, &mut read);
        let overrun = ledger.poll(0, &codec.counts(), read);
        with_overruns(codec.counts(), overrun)
    }

    #[test]
    fn lost_bytes_become_the_frames_they_cost_counted_once() {
        let sent = 20_000;
        // Short losses: the decoder's counter gap and the frame cut in two say it all; the
        // driver's bytes add nothing. Long ones (a KVH counter wraps at 128 frames): the bytes
        // say what the counter cannot.
        for (at, lost) in [(36 * 500 + 10, 100), (36 * 700, 36 * 3), (36 * 900 + 35, 1)]
            .into_iter()
            .chain([(36 * 1000 + 17, 36 * 1000 + 5), (36 * 300, 36 * 12_345)])
        {
            let c = lose(sent, at, lost);
            let accounted = c.good + c.bad() + c.lost();
            let cost = lost.div_ceil(36) as u64;
            assert!(
                accounted >= sent && accounted <= sent + 2,
                "{lost} bytes lost at {at}: good {} bad {} dropped {} overrun {}",
                c.good,
                c.bad(),
                c.dropped,
                c.overrun
            );
            assert!(
                c.good >= sent - cost - 1,
                "{lost} bytes cost more than they could: {c:?}"
            );
            if lost < 36 * 60 {
                assert_eq!(c.overrun, 0, "{lost} bytes: counted twice: {c:?}");
            }
        }
    }

    #[test]
    fn a_loss_is_settled_once_even_when_polled_again() {
        let mut ledger = LossLedger::default();
        let counts = |good, dropped| FrameCounts {
            good,
            dropped,
            ..FrameCounts::default()
        };
        // 36-byte frames; 3600 bytes lost (100 frames) that the counter did not see.
        assert_eq!(ledger.poll(0, &counts(1000, 0), 36_000), 0);
        assert_eq!(ledger.poll(3600, &counts(2000, 0), 72_000), 0);
        assert_eq!(ledger.poll(0, &counts(3000, 0), 108_000), 100);
        assert_eq!(ledger.poll(0, &counts(4000, 0), 144_000), 100);
        // A loss the counter did see in part (28 of 100): the rest.
        assert_eq!(ledger.poll(3600, &counts(5000, 0), 180_000), 100);
        assert_eq!(ledger.poll(0, &counts(6000, 28), 216_000), 172);
        // Before any good frame the cost is unknown: it waits.
        let mut fresh = LossLedger::default();
        assert_eq!(fresh.poll(720, &counts(0, 0), 0), 0);
        assert_eq!(fresh.poll(0, &counts(0, 0), 0), 0);
        assert_eq!(fresh.poll(0, &counts(100, 0), 3600), 20);
    }

    #[test]
    fn the_pace_follows_what_the_device_sends() {
        let mut pace = Pace::new(4_147_200);
        let t0 = Instant::now();
        // Before it has seen a rate: the line's, which the shortest wait bounds.
        let first = pace.after(1000, t0) - t0;
        assert_eq!(first, read_period(4_147_200));
        // A KVH at 5 kHz: 180 bytes a millisecond.
        let mut t = t0;
        let mut wait = first;
        for _ in 0..100 {
            let n = (wait.as_secs_f64() * 180_000.0) as usize;
            t += wait;
            wait = pace.after(n, t) - t;
        }
        // Half of 4 KiB at 180 kB/s.
        assert!(
            (wait.as_secs_f64() - 2048.0 / 180_000.0).abs() < 1e-4,
            "{wait:?}"
        );
        // Slower devices: no longer than 20 ms; silence: the line's rate again.
        for _ in 0..100 {
            t += wait;
            wait = pace.after(10, t) - t;
        }
        assert_eq!(wait, MAX_READ_PERIOD);
        pace.idle();
        assert_eq!(pace.after(10, t) - t, read_period(4_147_200));
    }

    #[test]
    fn the_read_period_follows_the_baud_rate() {
        assert_eq!(read_period(921_600), MAX_READ_PERIOD);
        let fast = read_period(4_147_200);
        assert!(fast > Duration::from_millis(7) && fast < Duration::from_millis(8));
        assert_eq!(read_period(u32::MAX), MIN_READ_PERIOD);
        assert_eq!(read_period(0), MAX_READ_PERIOD);
    }
}
