//! The life of a device that may go away, one loop for every kind of device source.

use super::event::{CloseReason, Sink, SourceEvent};
use crate::frame::FrameCounts;
use std::future::Future;
use std::time::Duration;
use tokio::time::Instant;

/// How often a closed or missing device is tried again.
pub(super) const RETRY_INTERVAL: Duration = Duration::from_secs(1);
/// The life of a device that may go away: `open` it, tell the daemon, run `session` on it until
/// it closes (`None`: cancelled), tell the daemon why, and try again every [`RETRY_INTERVAL`].
/// One log line per outage, not one per try. `name` names the device in the log; `open` gives
/// the device and what to call it in the `Opened` event.
pub(super) async fn reopening<D, S, F>(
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
