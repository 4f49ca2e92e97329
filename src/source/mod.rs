//! Sources: the async edges that produce decoded [`Record`]s, one task each. They own the I/O
//! and the clock; decoding stays in [`crate::frame`], averaging in [`crate::estimator`].
//!
//! Every source reports through the same [`SourceEvent`] channel, so the daemon's core does not
//! care where samples come from: it sees a source open, records arrive with the decoder's
//! running counts, and the source close (and be retried) or, for a replay, end. A device that
//! goes away is reopened by one loop for every kind (`reopen.rs`).
//!
//! Sources read at a pace, not at every byte: a serial port or CAN socket is drained, then
//! left to gather for a few milliseconds (well within what its kernel buffer holds), so the
//! daemon wakes a few hundred times a second at most, whatever the device's rate. While data
//! flows the device is not registered with the reactor at all (a registered descriptor wakes
//! it at every arrival, read or not); only a device found empty is waited on
//! ([`crate::port::fd::readable`]).

mod can;
mod event;
mod record;
mod reopen;
pub(crate) mod replay;
mod serial;
mod simulator;

pub(crate) use event::{BATCH, Sink, SourceEvent};

use crate::config::{RecordConfig, SourceConfig};
use crate::frame::SerialProtocol;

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
