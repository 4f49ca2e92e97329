//! The serial source: `Framed` over tokio-serial's `SerialStream` with the protocol's codec
//! (not tokio-serial's own `SerialFramed`, which loses frames split across reads). On unplug,
//! EOF or error it reports the outage once and tries again every [`RETRY_INTERVAL`].

use super::{BATCH, RETRY_INTERVAL, Sink, SourceEvent};
use crate::frame::{SerialCodec, SerialProtocol};
use futures::StreamExt;
use std::path::Path;
use tokio_util::codec::FramedRead;

/// Reads `device` until cancelled, reopening it whenever it goes away.
pub async fn run(device: &Path, baud: u32, protocol: &SerialProtocol, sink: Sink) {
    let name = device.display().to_string();
    // One log line per outage, not one per try.
    let mut in_outage = false;
    loop {
        match tokio_serial::SerialStream::open(&tokio_serial::new(name.clone(), baud)) {
            Ok(port) => {
                if in_outage {
                    tracing::info!("{name}: open again");
                }
                if !sink
                    .send(SourceEvent::Opened(format!("{name} at {baud} baud")))
                    .await
                {
                    return;
                }
                let mut frames =
                    FramedRead::new(port, SerialCodec::new(protocol)).ready_chunks(BATCH);
                let reason = loop {
                    let chunk = tokio::select! {
                        _ = sink.cancelled() => return,
                        c = frames.next() => c,
                    };
                    let Some(chunk) = chunk else {
                        break "end of file".to_string();
                    };
                    let mut records = Vec::with_capacity(chunk.len());
                    let mut error = None;
                    for item in chunk {
                        match item {
                            Ok(r) => records.push(r),
                            Err(e) => error = Some(e),
                        }
                    }
                    let counts = frames.get_ref().decoder().counts();
                    if !sink.send(SourceEvent::Records(records, counts)).await {
                        return;
                    }
                    if let Some(e) = error {
                        break e.to_string();
                    }
                };
                let counts = frames.get_ref().decoder().counts();
                // Closed means closed: let go of the port before saying so.
                drop(frames);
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
        if !sink.sleep(RETRY_INTERVAL).await {
            return;
        }
    }
}
