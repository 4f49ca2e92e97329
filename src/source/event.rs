//! What a source tells the daemon, and the channel it tells it on, with the cancellation every
//! source obeys.

use crate::Record;
use crate::frame::{DeviceHealth, FrameCounts};
use tokio::sync::mpsc;
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;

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
