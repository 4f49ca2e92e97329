//! The SocketCAN source: raw frames, classic and CAN FD, from an interface, decoded through
//! the DBC. Error frames are accepted and counted. An interface that is removed ends the
//! session; it is tried again every [`super::RETRY_INTERVAL`] until it exists again. One that
//! goes down keeps its socket: a socket bound to a down interface simply stays silent, which the
//! daemon reports as `no_data`/`stale`, and its frames flow again when it comes back up.
//!
//! The kernel tells a raw CAN socket about either event only by its pending error (`ENODEV`,
//! `ENETDOWN`), and wakes no reader for it: a socket whose interface was deleted is unbound and
//! would wait for ever, even after an interface of the same name is added again. So the session
//! takes the socket's error every [`HEALTH_CHECK`] as well as reading. Frames are drained at a
//! pace, [`READ_PERIOD`]: the socket's queue holds them meanwhile.

use super::{BATCH, CloseReason, Sink, SourceEvent, readable, reopening};
use crate::config::CanSpec;
use crate::frame::FrameCounts;
use crate::frame::can::CanFrame;
use crate::frame::dbc::DbcDecoder;
use crate::sample::Record;
use socketcan::{CanAnyFrame, EmbeddedFrame, Frame, Socket, SocketOptions};
use std::io::ErrorKind;
use std::os::fd::{AsRawFd, BorrowedFd};
use std::time::Duration;
use tokio::time::Instant;

/// How often an open session takes the socket's pending error.
pub(crate) const HEALTH_CHECK: Duration = Duration::from_secs(1);
/// The wait between reads: at 5 kHz, 50 frames, a fraction of what the socket's receive queue
/// holds (its default 208 KiB takes some 200 CAN FD frames).
const READ_PERIOD: Duration = Duration::from_millis(10);

/// Takes the socket's pending error (`SO_ERROR`): `ENODEV` once its interface was removed,
/// `ENETDOWN` once it went down. `getsockopt` failing counts as an error too.
fn take_error(socket: &socketcan::CanFdSocket) -> Option<std::io::Error> {
    // SAFETY: the descriptor is `socket`'s own and stays open for the whole borrow.
    let fd = unsafe { BorrowedFd::borrow_raw(socket.as_raw_fd()) };
    socket2::SockRef::from(&fd)
        .take_error()
        .unwrap_or_else(Some)
}

/// Converts a socketcan frame into the pure core's frame, stamped with `time_s`.
fn convert(frame: &CanAnyFrame, time_s: f64) -> Option<CanFrame> {
    match frame {
        CanAnyFrame::Normal(f) => CanFrame::new(f.raw_id(), f.is_extended(), f.data(), time_s).ok(),
        CanAnyFrame::Fd(f) => CanFrame::new_fd(
            f.raw_id(),
            f.is_extended(),
            f.flags().bits(),
            f.data(),
            time_s,
        )
        .ok(),
        CanAnyFrame::Remote(f) => {
            CanFrame::new_remote(f.raw_id(), f.is_extended(), f.dlc() as u8, time_s).ok()
        }
        CanAnyFrame::Error(f) => CanFrame::new_error(f.raw_id(), f.data(), time_s).ok(),
    }
}

/// A down interface is no reason to close: the socket stays bound and hears its frames again
/// once it is up. Logged once per outage.
fn went_down(interface: &str, down: &mut bool) {
    if !*down {
        tracing::warn!("{interface}: down; waiting for it to come up again");
        *down = true;
    }
}

/// Reads `interface` until cancelled, reopening it whenever it goes away.
pub(crate) async fn run(interface: &str, can: &CanSpec, sink: Sink) {
    // One clock for all sessions: the samples' times keep increasing across reopenings.
    let epoch = Instant::now();
    // A non-blocking socket, not registered with the reactor (socketcan's tokio socket would be,
    // for good: a wake-up per frame).
    let open = || {
        let socket = socketcan::CanFdSocket::open(interface)?;
        socket.set_nonblocking(true)?;
        Ok((socket, format!("CAN interface {interface}")))
    };
    reopening(&sink, interface, open, |socket| {
        session(socket, interface, can.decoder(), epoch, &sink)
    })
    .await;
}

/// Reads one opened socket until its interface goes away (`None` if cancelled first).
async fn session(
    socket: socketcan::CanFdSocket,
    interface: &str,
    mut decoder: DbcDecoder,
    epoch: Instant,
    sink: &Sink,
) -> Option<(CloseReason, FrameCounts)> {
    if let Err(e) = socket.set_error_filter_accept_all() {
        tracing::debug!("{interface}: cannot ask for error frames: {e}");
    }
    let mut health_at = Instant::now() + HEALTH_CHECK;
    let mut down = false;
    let reason = loop {
        if Instant::now() >= health_at {
            health_at = Instant::now() + HEALTH_CHECK;
            match take_error(&socket) {
                None => {}
                Some(e) if e.kind() == ErrorKind::NetworkDown => went_down(interface, &mut down),
                // ENODEV: the interface is gone, and the socket with it.
                Some(e) => break CloseReason::InterfaceRemoved(e),
            }
        }
        let read_at = Instant::now();
        let mut frames = Vec::with_capacity(64);
        let mut error = None;
        while frames.len() < BATCH {
            match socket.read_frame() {
                Ok(f) => frames.push(f),
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) if e.kind() == ErrorKind::NetworkDown => {
                    went_down(interface, &mut down);
                    break;
                }
                Err(e) => {
                    error = Some(e);
                    break;
                }
            }
        }
        if frames.is_empty() && error.is_none() {
            // Nothing waiting: sleep until a frame comes or the next health check is due.
            tokio::select! {
                _ = sink.cancelled() => return None,
                r = readable(socket.as_raw_fd()) => if let Err(e) = r {
                    break CloseReason::Read(e);
                },
                _ = tokio::time::sleep_until(health_at) => {}
            }
            continue;
        }
        if down && !frames.is_empty() {
            tracing::info!("{interface}: up again");
            down = false;
        }
        let now = epoch.elapsed().as_secs_f64();
        let records: Vec<Record> = frames
            .iter()
            .filter_map(|f| convert(f, now))
            .filter_map(|f| decoder.push(&f))
            .map(Record::Sample)
            .collect();
        if !sink
            .send(SourceEvent::Records(records, decoder.counts()))
            .await
        {
            return None;
        }
        if let Some(e) = error {
            break CloseReason::Read(e);
        }
        // Let frames gather (the socket's queue holds a few hundred) rather than waking for
        // each; a full batch means more are waiting now.
        if frames.len() < BATCH && !sink.sleep_until(read_at + READ_PERIOD).await {
            return None;
        }
    };
    // Closed means closed: let go of the socket before saying so.
    drop(socket);
    decoder.finish();
    Some((reason, decoder.counts()))
}
