//! The pure middle of the daemon: decoded records (or a serial stream's bytes) in, calibrated,
//! averaged, counted. (The estimator applies the calibration to its sums, once per sub-block:
//! see [`Estimator::with_calibration`].) Shared by `gyrolatd` and `gyrolat replay` so that both
//! compute the same estimate from the same bytes.

use crate::calibration::Calibration;
use crate::estimator::{Estimate, Estimator, EstimatorConfig};
use crate::frame::{FrameCounts, Record, SerialCodec};
use bytes::BytesMut;
use std::borrow::Borrow;
use tokio_util::codec::Decoder;

/// Calibration, estimator and frame counts.
#[derive(Clone, Debug)]
pub struct Pipeline {
    estimator: Estimator,
    /// Counts of decoders that have finished (closed sessions).
    closed: FrameCounts,
    /// Counts of the decoder serving now.
    current: FrameCounts,
}

impl Pipeline {
    /// A pipeline with nothing averaged.
    pub fn new(calibration: Calibration, estimator: EstimatorConfig) -> Self {
        Pipeline {
            estimator: Estimator::new(estimator).with_calibration(calibration),
            closed: FrameCounts::default(),
            current: FrameCounts::default(),
        }
    }

    /// Calibrates and averages records (a slice, or straight from a decoder); BIT reports go to
    /// the estimator's sensor check.
    /// Runs of samples go to the estimator together (its fast path), in order with the BITs.
    pub fn feed<R: Borrow<Record>>(&mut self, records: impl IntoIterator<Item = R>) {
        let mut records = records.into_iter();
        let mut bit = None;
        loop {
            // Samples up to the next BIT report, which ends the run.
            let run = std::iter::from_fn(|| match *records.next()?.borrow() {
                Record::Sample(s) => Some(s),
                Record::Bit(b) => {
                    bit = Some(b.ok);
                    None
                }
            });
            self.estimator.extend(run);
            match bit.take() {
                Some(ok) => self.estimator.push_bit(ok),
                None => return,
            }
        }
    }

    /// Decodes, calibrates and averages the frames in `buf`, taking out of it what it decodes
    /// (what is left is the start of a frame): the records of `codec.decode`, with the same
    /// result bit for bit, but a KVH's steady state (docs/BENCHMARKS.md) is summed straight
    /// from the frames, with no record in between. `codec`'s counts are not taken here: see
    /// [`Pipeline::set_counts`].
    pub fn feed_serial(&mut self, codec: &mut SerialCodec, buf: &mut BytesMut) {
        /// Frames checked at a time: a run stays in L1 between its check and its reading.
        const RUN: usize = 64;
        loop {
            let estimator = &mut self.estimator;
            if codec
                .steady(buf, RUN, |dt, run| estimator.extend_valid(dt, run))
                .is_some()
            {
                continue;
            }
            // Anything else (another protocol; for a KVH the first frame, a gap, a flagged
            // channel, a BIT message, garbage) the general way, as one run of records, up to
            // the next steady frame or the end of the bytes. (Serial decoders report bad input
            // in their counts, never as an error.)
            let mut fed = false;
            self.feed(std::iter::from_fn(|| {
                if fed && codec.is_steady(buf) {
                    return None;
                }
                let record = codec.decode(buf).ok().flatten()?;
                fed = true;
                Some(record)
            }));
            if !fed {
                return;
            }
        }
    }

    /// The running counts of the decoder serving now.
    pub fn set_counts(&mut self, counts: FrameCounts) {
        self.current = counts;
    }

    /// The decoder has finished with these counts (its device closed).
    pub fn end_session(&mut self, counts: FrameCounts) {
        self.current = counts;
        self.close_session();
    }

    /// The decoder serving now is done with; its counts join the totals.
    pub fn close_session(&mut self) {
        self.closed.add(&self.current);
        self.current = FrameCounts::default();
    }

    /// Counts since the pipeline was made.
    pub fn frames(&self) -> FrameCounts {
        let mut c = self.closed;
        c.add(&self.current);
        c
    }

    /// The estimate now.
    pub fn estimate(&self) -> Estimate {
        self.estimator.estimate()
    }

    /// Restarts averaging.
    pub fn reset(&mut self) {
        self.estimator.reset();
    }

    /// New calibration and estimator settings; averaging restarts. Counts are kept.
    pub fn reconfigure(&mut self, calibration: Calibration, estimator: EstimatorConfig) {
        self.estimator = Estimator::new(estimator).with_calibration(calibration);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{SerialProtocol, kvh};
    use crate::sim::{Grade, ImuSpec, Scenario, Simulator};

    /// 60 s of a tactical IMU at 1 kHz as KVH Format A bytes, with what goes wrong on a real
    /// line: a corrupted frame, a channel flagged invalid, a sequence gap, BIT messages (one
    /// failed), noise, a frame in another format.
    fn capture() -> Vec<u8> {
        let settings = kvh::KvhSettings::default();
        let scenario = Scenario::still(50.45, 1.0, -2.0, 30.0);
        let mut sim = Simulator::new(ImuSpec::grade(Grade::Tactical), scenario, 1000.0, 7);
        let mut out = Vec::new();
        for i in 0..60_000u32 {
            let mut s = sim.next_sample();
            if i == 20_000 {
                s.status.gyro_valid[1] = false;
            }
            if i == 30_000 {
                continue; // a frame lost on the line: a gap in the sequence
            }
            let start = out.len();
            kvh::encode(&s, &settings, kvh::KvhFormat::A, (i % 128) as u8, &mut out);
            if i == 10_000 {
                out[start + 7] ^= 0x10;
            }
            if i == 40_000 {
                kvh::encode_bit(kvh::BitMessage::Bit, &[], &mut out);
                out.extend_from_slice(b"garbage");
            }
            if i == 45_000 {
                // A failed test: sensor_status until the next passing report.
                kvh::encode_bit(
                    kvh::BitMessage::Bit,
                    &[0x7F, 0x77, 0x7F, 0x7F, 0x7F, 0x7F],
                    &mut out,
                );
            }
            if i == 46_000 {
                kvh::encode_bit(kvh::BitMessage::Bit, &[], &mut out);
            }
            if i == 50_000 {
                // A Format C frame in the stream: it goes the general way, in sequence.
                let s = sim.next_sample();
                kvh::encode(
                    &s,
                    &settings,
                    kvh::KvhFormat::C,
                    ((i + 1) % 128) as u8,
                    &mut out,
                );
            }
        }
        out
    }

    /// `feed_serial` is a faster way to the same result: after every read the estimate and
    /// counts are those of feeding the decoded records, bit for bit.
    #[test]
    fn feed_serial_gives_what_feeding_records_gives() {
        let protocol = SerialProtocol::Kvh1750(kvh::KvhSettings::default());
        let config = crate::estimator::EstimatorConfig::default();
        let calibration = Calibration::from_config(
            [0.02, -0.01, 0.03],
            [
                [1.0002, 0.0001, 0.0],
                [0.0, 0.9998, 0.0],
                [0.0, 0.0, 1.0001],
            ],
            [0.001, 0.0, 0.0005],
            [[1.0, 0.0, 0.0002], [0.0, 1.0003, 0.0], [0.0, 0.0, 1.0]],
        );
        let (mut fast, mut slow) = (
            Pipeline::new(calibration, config),
            Pipeline::new(calibration, config),
        );
        let (mut fast_codec, mut slow_codec) =
            (SerialCodec::new(&protocol), SerialCodec::new(&protocol));
        let (mut fast_buf, mut slow_buf) = (BytesMut::new(), BytesMut::new());
        let bytes = capture();
        let mut records = Vec::new();
        for (i, chunk) in bytes.chunks(4093).enumerate() {
            if i == 100 {
                // A reset (`SIGHUP`, a client's request) mid-stream: the next steady run is
                // the first sample again.
                fast.reset();
                slow.reset();
            }
            fast_buf.extend_from_slice(chunk);
            fast.feed_serial(&mut fast_codec, &mut fast_buf);
            slow_buf.extend_from_slice(chunk);
            records.clear();
            while let Some(r) = slow_codec.decode(&mut slow_buf).unwrap() {
                records.push(r);
            }
            slow.feed(&records);
            assert_eq!(fast.estimate(), slow.estimate());
            assert_eq!(fast_codec.counts(), slow_codec.counts());
            assert_eq!(fast_buf, slow_buf);
        }
        let (e, c) = (fast.estimate(), fast_codec.counts());
        assert!(e.lat_deg.is_some(), "{e:?}");
        // The corrupted frame fails its CRC and, like the lost one, leaves a gap; the Format C
        // frame takes the next number, so the frame after it seems to repeat it.
        assert_eq!((c.crc, c.dropped), (1, 2), "{c:?}");
        assert_eq!(c.good, 60_000 - 2 + 3 + 1);
    }
}
