//! Sources: the async edges that produce decoded [`Record`]s, one task each. They own the I/O
//! and the clock; decoding stays in [`crate::frame`], averaging in [`crate::estimator`].
//!
//! Every source reports through the same [`SourceEvent`] channel, so the daemon's core does not
//! care where samples come from: it sees a source open, records arrive with the decoder's
//! running counts, and the source close (and be retried) or, for a replay, end. A device that
//! goes away is reopened by one loop for every kind ([`reopening`]).
//!
//! Sources read at a pace, not at every byte: a serial port or CAN socket is drained, then
//! left to gather for a few milliseconds (well within what its kernel buffer holds), so the
//! daemon wakes a few hundred times a second at most, whatever the device's rate. While data
//! flows the device is not registered with the reactor at all (a registered descriptor wakes
//! it at every arrival, read or not); only a device found empty is waited on ([`readable`]).

pub(crate) mod can;
pub(crate) mod record;
pub(crate) mod replay;
pub(crate) mod serial;
pub(crate) mod simulator;

use crate::config::{RecordConfig, SourceConfig};
use crate::frame::{DeviceHealth, FrameCounts, SerialProtocol};
use crate::sample::Record;
use std::future::Future;
use std::os::fd::RawFd;
use std::time::Duration;
use tokio::sync::mpsc;
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;

/// How often a closed or missing device is tried again.
pub(crate) const RETRY_INTERVAL: Duration = Duration::from_secs(1);
/// Records sent to the core in one batch, at most.
pub(crate) const BATCH: usize = 512;

/// What a source tells the daemon.
#[derive(Debug)]
pub(crate) enum SourceEvent {
    /// The device is open (or the replay started); what it is, for the log.
    Opened(String),
    /// Decoded records, with the counts of the current decoder so far and what the device has
    /// said of itself.
    Records(Vec<Record>, FrameCounts, DeviceHealth),
    /// The device went away (unplugged, interface removed, a read error); it will be tried
    /// again.
    Closed {
        /// Why.
        reason: CloseReason,
        /// The final counts of the decoder that served it.
        counts: FrameCounts,
    },
    /// A replay reached the end of its file; nothing more will come.
    Ended(FrameCounts),
}

/// Why a device's session ended.
#[derive(Debug, thiserror::Error)]
pub(crate) enum CloseReason {
    /// The device reported the end of its data (a serial port whose other side closed).
    #[error("end of file")]
    EndOfFile,
    /// A read failed (an unplugged USB adapter: `EIO`).
    #[error("{0}")]
    Read(#[source] std::io::Error),
    /// The CAN interface was removed, and the socket with it.
    #[error("interface removed ({0})")]
    InterfaceRemoved(#[source] std::io::Error),
}

/// The sending side, with the cancellation every source obeys.
#[derive(Clone, Debug)]
pub(crate) struct Sink {
    tx: mpsc::Sender<SourceEvent>,
    cancel: CancellationToken,
}

impl Sink {
    /// A sink sending to `tx`, stopping at `cancel`.
    pub(crate) fn new(tx: mpsc::Sender<SourceEvent>, cancel: CancellationToken) -> Sink {
        Sink { tx, cancel }
    }

    /// Sends an event; false when the daemon is gone or stopping (the source should return).
    pub(crate) async fn send(&self, event: SourceEvent) -> bool {
        tokio::select! {
            _ = self.cancel.cancelled() => false,
            r = self.tx.send(event) => r.is_ok(),
        }
    }

    /// Sleeps until `deadline`; false if cancelled meanwhile.
    pub(crate) async fn sleep_until(&self, deadline: Instant) -> bool {
        tokio::select! {
            _ = self.cancel.cancelled() => false,
            _ = tokio::time::sleep_until(deadline) => true,
        }
    }

    /// The cancellation token.
    pub(crate) fn cancelled(&self) -> tokio_util::sync::WaitForCancellationFuture<'_> {
        self.cancel.cancelled()
    }
}

/// Runs the configured source until cancelled; a device source records what it reads where
/// `record` says (`[record]`; a replay or the simulator has nothing new to record).
pub(crate) async fn run(config: SourceConfig, record: Option<RecordConfig>, sink: Sink) {
    match config {
        SourceConfig::Serial {
            device,
            baud,
            protocol,
        } => {
            let ext = match protocol {
                SerialProtocol::Kvh1750(_) => "kvh1750",
                SerialProtocol::Stim300(_) => "stim300",
                SerialProtocol::Text(_) => "txt",
            };
            let recorder = record.map(|r| record::Recorder::new(r, ext));
            serial::run(&device, baud, &protocol, recorder, sink).await
        }
        SourceConfig::Can { interface, can } => {
            let recorder = record.map(|r| record::Recorder::new(r, "candump.log"));
            can::run(&interface, &can, recorder, sink).await
        }
        SourceConfig::Replay { file, speed, input } => {
            replay::run(&file, speed, &input, sink).await
        }
        SourceConfig::Simulator(sim) => simulator::run(&sim, sink).await,
    }
}

/// The life of a device that may go away: `open` it, tell the daemon, run `session` on it until
/// it closes (`None`: cancelled), tell the daemon why, and try again every [`RETRY_INTERVAL`].
/// One log line per outage, not one per try. `name` names the device in the log; `open` gives
/// the device and what to call it in the `Opened` event.
async fn reopening<D, S, F>(
    sink: &Sink,
    name: &str,
    mut open: impl FnMut() -> std::io::Result<(D, String)>,
    mut session: S,
) where
    S: FnMut(D) -> F,
    F: Future<Output = Option<(CloseReason, FrameCounts)>>,
{
    let mut in_outage = false;
    loop {
        match open() {
            Ok((device, what)) => {
                if in_outage {
                    tracing::info!("{name}: open again");
                }
                if !sink.send(SourceEvent::Opened(what)).await {
                    return;
                }
                let Some((reason, counts)) = session(device).await else {
                    return;
                };
                // The session has let go of the device: closed means closed.
                tracing::warn!("{name}: closed ({reason}); trying again every {RETRY_INTERVAL:?}");
                in_outage = true;
                if !sink.send(SourceEvent::Closed { reason, counts }).await {
                    return;
                }
            }
            Err(e) if !in_outage => {
                tracing::warn!("{name}: cannot open ({e}); trying again every {RETRY_INTERVAL:?}");
                in_outage = true;
            }
            Err(_) => {}
        }
        if !sink.sleep_until(Instant::now() + RETRY_INTERVAL).await {
            return;
        }
    }
}

/// Waits until `fd` (non-blocking, open for as long as this waits: the caller owns it) has
/// something to read, registered with the reactor for the wait only.
async fn readable(fd: RawFd) -> std::io::Result<()> {
    /// The descriptor, borrowed: the registration must not close it.
    struct Borrowed(RawFd);
    impl std::os::fd::AsRawFd for Borrowed {
        fn as_raw_fd(&self) -> RawFd {
            self.0
        }
    }
    // SAFETY: the caller owns `fd` and keeps it open while this runs, and the registration is
    // dropped before this returns.
    let registered = unsafe {
        tokio::io::unix::AsyncFd::register_with_interest(
            Borrowed(fd),
            tokio::io::Interest::READABLE,
        )
    }?;
    registered.readable().await.map(drop)
}

/// Reads once from `fd` into `buf`'s spare room, at most `max` bytes (room is made first),
/// without zeroing the room first: the bytes read are the only ones `buf` gains.
fn read_into(fd: RawFd, buf: &mut bytes::BytesMut, max: usize) -> std::io::Result<usize> {
    buf.reserve(max);
    let spare = &mut buf.spare_capacity_mut()[..max];
    // SAFETY: `spare` is `max` writable bytes that `buf` owns; read(2) writes at most that many
    // and says how many it wrote, and only those are taken into `buf` below.
    let n = unsafe { nix::libc::read(fd, spare.as_mut_ptr().cast(), spare.len()) };
    if n < 0 {
        return Err(std::io::Error::last_os_error());
    }
    let n = n as usize;
    // SAFETY: read(2) initialised the first `n` bytes of the spare room.
    unsafe { buf.set_len(buf.len() + n) };
    Ok(n)
}
