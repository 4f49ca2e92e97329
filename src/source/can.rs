//! The SocketCAN source: raw frames, classic and CAN FD, from an interface, decoded through
//! the DBC. Error frames are accepted and counted. An interface that is removed ends the
//! session; it is tried again every [`super::reopen::RETRY_INTERVAL`] until it exists again. One that
//! goes down keeps its socket: a socket bound to a down interface simply stays silent, which the
//! daemon reports as `no_data`/`stale`, and its frames flow again when it comes back up.
//!
//! The kernel tells a raw CAN socket about either event only by its pending error (`ENODEV`,
//! `ENETDOWN`), and wakes no reader for it: a socket whose interface was deleted is unbound and
//! would wait for ever, even after an interface of the same name is added again. So the session
//! takes the socket's error every [`HEALTH_CHECK`] as well as reading. Frames are drained at a
//! pace, [`READ_PERIOD`]: the socket's queue holds them meanwhile.
//!
//! When the daemon falls behind (stopped, starved), the queue overflows and the kernel drops
//! frames. The socket asks for its drop count with every frame (`SO_RXQ_OVFL`), so frames are
//! read with `recvmsg` rather than through socketcan: each drop is counted, as frames, in
//! `overrun`, and the decoder is told so that the counter gap after it is not counted twice.

use super::event::{BATCH, CloseReason, Sink, SourceEvent};
use super::record::{Recorder, Shared};
use super::reopen::reopening;
use crate::Record;
use crate::config::CanSpec;
use crate::frame::FrameCounts;
use crate::frame::dbc::DbcDecoder;
use crate::frame::format_candump_line;
use crate::port::can::{parse, recv, take_error};
use crate::port::fd::readable;
// `struct canfd_frame`'s size: the most one read returns, bytes.
use nix::libc::CANFD_MTU;
use nix::sys::socket::{setsockopt, sockopt};
use socketcan::{Socket, SocketOptions};
use std::io::ErrorKind;
use std::os::fd::{AsFd, AsRawFd};
use std::time::Duration;
use tokio::time::Instant;

/// How often an open session takes the socket's pending error.
pub(crate) const HEALTH_CHECK: Duration = Duration::from_secs(1);
/// The wait between reads: at 5 kHz, 50 frames, a fraction of what the socket's receive queue
/// holds (its default 208 KiB takes some 200 CAN FD frames).
const READ_PERIOD: Duration = Duration::from_millis(10);

/// A down interface is no reason to close: the socket stays bound and hears its frames again
/// once it is up. Logged once per outage.
fn went_down(interface: &str, down: &mut bool) {
    if !*down {
        tracing::warn!("{interface}: down; waiting for it to come up again");
        *down = true;
    }
}

/// Reads `interface` until cancelled, reopening it whenever it goes away.
pub(crate) async fn run(interface: &str, can: &CanSpec, recorder: Option<Recorder>, sink: Sink) {
    // One clock for all sessions: the samples' times keep increasing across reopenings.
    let epoch = Instant::now();
    // A non-blocking socket, not registered with the reactor (socketcan's tokio socket would be,
    // for good: a wake-up per frame).
    let open = || {
        let socket = socketcan::CanFdSocket::open(interface)?;
        socket.set_nonblocking(true)?;
        Ok((socket, format!("CAN interface {interface}")))
    };
    let recorder = recorder.map(Shared::new);
    // candump -L's times are Unix times: the frames' own, from the source's start.
    let wall = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64());
    reopening(&sink, interface, open, |socket| {
        let record = recorder.clone().map(|r| (r, wall));
        session(socket, interface, can.decoder(), epoch, record, &sink)
    })
    .await;
    if let Some(r) = recorder {
        r.finish().await;
    }
}

/// Reads one opened socket until its interface goes away (`None` if cancelled first).
async fn session(
    socket: socketcan::CanFdSocket,
    interface: &str,
    mut decoder: DbcDecoder,
    epoch: Instant,
    record: Option<(Shared, f64)>,
    sink: &Sink,
) -> Option<(CloseReason, FrameCounts)> {
    // A file per session, closed when it ends.
    let _file = record.as_ref().map(|(r, _)| r.session());
    let mut lines = String::new();
    if let Err(e) = socket.set_error_filter_accept_all() {
        tracing::debug!("{interface}: cannot ask for error frames: {e}");
    }
    let fd = socket.as_fd();
    if let Err(e) = setsockopt(&fd, sockopt::RxqOvfl, &1) {
        tracing::warn!("{interface}: the kernel's drops cannot be counted (SO_RXQ_OVFL: {e})");
    }
    // The socket's drop count as last seen: the kernel's counts are since the socket was made.
    let mut kernel_drops = 0u32;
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
        let now = epoch.elapsed().as_secs_f64();
        let mut records = Vec::with_capacity(64);
        let mut error = None;
        let mut buf = [0u8; CANFD_MTU];
        let mut read = 0;
        while read < BATCH {
            match recv(socket.as_raw_fd(), &mut buf) {
                Ok((n, drops)) => {
                    read += 1;
                    if let Some(d) = drops.filter(|&d| d > kernel_drops) {
                        // Frames the kernel dropped just before this one.
                        decoder.lost(u64::from(d - kernel_drops));
                        kernel_drops = d;
                    }
                    if let Some(f) = parse(&buf[..n], now) {
                        if let Some((_, wall)) = &record {
                            let at = f.with_time(f.time_s() + wall);
                            lines += &format_candump_line(&at, interface);
                            lines.push('\n');
                        }
                        if let Some(s) = decoder.push(&f) {
                            records.push(Record::Sample(s));
                        }
                    }
                }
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
        if read == 0 && error.is_none() {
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
        if let Some((r, _)) = &record
            && !lines.is_empty()
        {
            r.write(lines.as_bytes());
            lines.clear();
        }
        if down && read > 0 {
            tracing::info!("{interface}: up again");
            down = false;
        }
        if !sink
            .send(SourceEvent::Records(
                records,
                decoder.counts(),
                decoder.health(),
            ))
            .await
        {
            return None;
        }
        if let Some(e) = error {
            break CloseReason::Read(e);
        }
        // Let frames gather (the socket's queue holds a few hundred) rather than waking for
        // each; a full batch means more are waiting now.
        if read < BATCH && !sink.sleep_until(read_at + READ_PERIOD).await {
            return None;
        }
    };
    // Closed means closed: let go of the socket before saying so.
    drop(socket);
    decoder.finish();
    Some((reason, decoder.counts()))
}
