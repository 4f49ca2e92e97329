//! The replay source: a recorded capture, raw bytes in a serial protocol or a candump log, read
//! at `speed` × the recorded pace (by the samples' own times) or as fast as possible. The same
//! [`ReplayReader`] serves `gyrolat replay`, so a replay and a live run of the same bytes decode
//! the same samples.

use super::event::{BATCH, Sink, SourceEvent};
use crate::Record;
use crate::config::ReplayInput;
use crate::frame::{CaptureDecoder, DeviceHealth, FrameCounts};
use bytes::BytesMut;
use std::os::fd::AsRawFd;
use std::path::Path;
use std::time::Duration;
use tokio::time::Instant;

/// Bytes read from a capture at a time.
const CHUNK: usize = 1024 * 1024;

/// Decodes a capture file record by record, streaming (memory does not grow with the file).
pub(crate) struct ReplayReader {
    file: std::fs::File,
    buf: BytesMut,
    eof: bool,
    input: CaptureDecoder,
    /// Bytes read from the file so far.
    read: u64,
    /// A read error ends the replay early; kept for the report.
    error: Option<std::io::Error>,
}

impl ReplayReader {
    /// Opens a capture.
    pub(crate) fn open(path: &Path, input: &ReplayInput) -> std::io::Result<ReplayReader> {
        let input = input.decoder();
        Ok(ReplayReader {
            file: std::fs::File::open(path)?,
            buf: BytesMut::with_capacity(2 * CHUNK),
            eof: false,
            input,
            read: 0,
            error: None,
        })
    }

    /// Frame counts so far: for a candump log, the DBC decoder's (samples, unknown ids,
    /// unpaired messages) plus the log's bad lines.
    pub(crate) fn counts(&self) -> FrameCounts {
        self.input.counts()
    }

    /// What the recorded device said of itself, up to where the replay is.
    pub(crate) fn health(&self) -> DeviceHealth {
        self.input.health()
    }

    /// The next records of the capture, `max` at most, into `batch` (emptied first); fewer only
    /// at the end of the capture, and none after it.
    pub(crate) fn next_batch(&mut self, batch: &mut Vec<Record>, max: usize) {
        batch.clear();
        loop {
            self.input.decode_into(&mut self.buf, self.eof, batch, max);
            if batch.len() == max || !self.fill() {
                return;
            }
        }
    }

    /// Feeds the rest of the capture to `estimator` (`gyrolat replay`): the records
    /// [`ReplayReader::next_batch`] gives, a serial capture's straight from the buffer.
    pub(crate) fn feed_all(&mut self, estimator: &mut crate::estimator::Estimator) {
        while let Some(codec) = self.input.serial_mut() {
            estimator.feed(codec.records(&mut self.buf));
            if self.eof || !self.fill() {
                break;
            }
        }
        let mut batch = Vec::with_capacity(BATCH);
        loop {
            self.next_batch(&mut batch, BATCH);
            if batch.is_empty() {
                return;
            }
            estimator.feed(&batch);
        }
    }

    /// Bytes read from the file so far (a progress bar's).
    pub(crate) fn position(&self) -> u64 {
        self.read
    }

    /// The read error that ended the replay early, if any.
    pub(crate) fn error(&self) -> Option<&std::io::Error> {
        self.error.as_ref()
    }

    /// Reads the next chunk; false at the end of the file.
    fn fill(&mut self) -> bool {
        if self.eof {
            return false;
        }
        match crate::port::fd::read_into(self.file.as_raw_fd(), &mut self.buf, CHUNK) {
            Ok(n) => {
                self.read += n as u64;
                self.eof = n == 0;
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => {
                self.error = Some(e);
                self.eof = true;
            }
        }
        true
    }
}

/// Reads the capture, paced by the samples' times. The file is local and read 1 MiB at a
/// time, which takes microseconds: no blocking thread for it.
pub(crate) async fn run(file: &Path, speed: f64, input: &ReplayInput, sink: Sink) {
    let name = file.display().to_string();
    let mut reader = match ReplayReader::open(file, input) {
        Ok(r) => r,
        Err(e) => {
            tracing::error!("{name}: cannot open the capture: {e}");
            let _ = sink.send(SourceEvent::Ended(FrameCounts::default())).await;
            return;
        }
    };
    if !sink
        .send(SourceEvent::Opened(format!(
            "replay of {name} at speed {speed}"
        )))
        .await
    {
        return;
    }
    let start = Instant::now();
    let mut first_time = None;
    loop {
        let mut batch = Vec::with_capacity(BATCH);
        reader.next_batch(&mut batch, BATCH);
        if batch.is_empty() {
            break;
        }
        if speed > 0.0 {
            // Wait until the last sample of the batch is due at `speed` × the recorded pace.
            if let Some(t) = batch.iter().rev().find_map(|r| match r {
                Record::Sample(s) => Some(s.time_s),
                _ => None,
            }) {
                let t0 = *first_time.get_or_insert(t);
                // Checked: a time the decoders let through still makes no wait a clock
                // cannot hold (backwards: none at all).
                let due = Duration::try_from_secs_f64(((t - t0) / speed).max(0.0))
                    .ok()
                    .and_then(|d| start.checked_add(d));
                if let Some(due) = due
                    && !sink.sleep_until(due).await
                {
                    return;
                }
            }
        }
        if !sink
            .send(SourceEvent::Records(
                batch,
                reader.counts(),
                reader.health(),
            ))
            .await
        {
            return;
        }
    }
    if let Some(e) = reader.error() {
        tracing::error!("{name}: reading stopped early: {e}");
    } else {
        tracing::info!("{name}: end of the capture; serving the final estimate");
    }
    let _ = sink.send(SourceEvent::Ended(reader.counts())).await;
}
