//! The SocketCAN source: raw frames, classic and CAN FD, from an interface, decoded through
//! the DBC. Error frames
//! are accepted and counted. An interface that goes down or is removed ends the session; it is
//! tried again every [`RETRY_INTERVAL`] (a socket bound to a down interface simply stays silent,
//! which the daemon reports as `no_data`/`stale` until frames flow again).

use super::{BATCH, RETRY_INTERVAL, Sink, SourceEvent};
use crate::config::CanSpec;
use crate::frame::Record;
use crate::frame::can::CanFrame;
use socketcan::{CanAnyFrame, EmbeddedFrame, Frame, SocketOptions};
use std::time::Instant;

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

/// Reads `interface` until cancelled, reopening it whenever it goes away.
pub async fn run(interface: &str, can: &CanSpec, sink: Sink) {
    let mut in_outage = false;
    // One clock for all sessions: the samples' times keep increasing across reopenings.
    let epoch = Instant::now();
    loop {
        match socketcan::tokio::CanFdSocket::open(interface) {
            Ok(socket) => {
                if let Err(e) = socket.set_error_filter_accept_all() {
                    tracing::debug!("{interface}: cannot ask for error frames: {e}");
                }
                if in_outage {
                    tracing::info!("{interface}: open again");
                }
                if !sink
                    .send(SourceEvent::Opened(format!("CAN interface {interface}")))
                    .await
                {
                    return;
                }
                let mut decoder = can.decoder();
                let reason = loop {
                    let first = tokio::select! {
                        _ = sink.cancelled() => return,
                        r = socket.read_frame() => r,
                    };
                    let mut frames = Vec::with_capacity(16);
                    let mut error = None;
                    match first {
                        Ok(f) => frames.push(f),
                        Err(e) => error = Some(e),
                    }
                    // Take what else is waiting without another trip through the reactor.
                    while error.is_none() && frames.len() < BATCH {
                        match socket.try_read_frame() {
                            Ok(f) => frames.push(f),
                            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                            Err(e) => error = Some(e),
                        }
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
                        return;
                    }
                    if let Some(e) = error {
                        break e.to_string();
                    }
                };
                tracing::warn!(
                    "{interface}: closed ({reason}); trying again every {RETRY_INTERVAL:?}"
                );
                in_outage = true;
                decoder.finish();
                if !sink
                    .send(SourceEvent::Closed {
                        reason,
                        counts: decoder.counts(),
                    })
                    .await
                {
                    return;
                }
            }
            Err(e) if !in_outage => {
                tracing::warn!(
                    "{interface}: cannot open ({e}); trying again every {RETRY_INTERVAL:?}"
                );
                in_outage = true;
            }
            Err(_) => {}
        }
        if !sink.sleep(RETRY_INTERVAL).await {
            return;
        }
    }
}
