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

/// The longest a part of a paced batch spans, in wall-clock time: well under the least
/// `[checks] stale_s` a vehicle would set, and few enough wake-ups (20 a second).
const PACE_STEP: Duration = Duration::from_millis(50);

/// The time of the last sample among `records`, s.
fn last_sample_time(records: &[Record]) -> Option<f64> {
    records.iter().rev().find_map(|r| match r {
        Record::Sample(s) => Some(s.time_s),
        _ => None,
    })
}

/// Where to cut `records` so that the first part's samples span [`PACE_STEP`] at `speed` at
/// most: the index of the first sample past it, or the end (never 0).
fn paced_cut(records: &[Record], speed: f64) -> usize {
    let span = PACE_STEP.as_secs_f64() * speed;
    let mut first = None;
    for (i, r) in records.iter().enumerate() {
        if let Record::Sample(s) = r {
            let t0 = *first.get_or_insert(s.time_s);
            // A time that is not a number cuts too, rather than holding everything.
            let within = (s.time_s - t0)
                .partial_cmp(&span)
                .is_some_and(|o| o.is_le());
            if i > 0 && !within {
                return i;
            }
        }
    }
    records.len()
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
    let mut batch = Vec::with_capacity(BATCH);
    loop {
        reader.next_batch(&mut batch, BATCH);
        if batch.is_empty() {
            break;
        }
        // Paced, a batch goes in parts of at most PACE_STEP each, every part when its last
        // sample is due: a whole batch of a 200 Hz capture is 2.6 s, which the daemon would
        // take for a silent source.
        let mut rest = std::mem::take(&mut batch);
        while !rest.is_empty() {
            let part = if speed > 0.0 {
                let tail = rest.split_off(paced_cut(&rest, speed));
                std::mem::replace(&mut rest, tail)
            } else {
                std::mem::take(&mut rest)
            };
            if let Some(t) = last_sample_time(&part)
                && speed > 0.0
            {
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
            // The counts are the whole batch's: ahead of this part by PACE_STEP at most.
            let event = SourceEvent::Records(part, reader.counts(), reader.health());
            if !sink.send(event).await {
                return;
            }
        }
    }
    if let Some(e) = reader.error() {
        tracing::error!("{name}: reading stopped early: {e}");
    } else {
        tracing::info!("{name}: end of the capture; serving the final estimate");
    }
    let _ = sink.send(SourceEvent::Ended(reader.counts())).await;
}
