//! The pure middle of the daemon: decoded records in, calibrated, averaged, counted. (The estimator applies the calibration to its sums, once per sub-block:
//! see [`Estimator::with_calibration`].) Shared by `gyrolatd` and `gyrolat replay` so that both
//! compute the same estimate from the same bytes.

use crate::calibration::Calibration;
use crate::estimator::{Estimate, Estimator, EstimatorConfig};
use crate::frame::FrameCounts;
use crate::sample::Record;
use std::borrow::Borrow;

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

    /// Calibrates and averages records (a slice, or straight from a decoder): see
    /// [`Estimator::feed`].
    pub fn feed<R: Borrow<Record>>(&mut self, records: impl IntoIterator<Item = R>) {
        self.estimator.feed(records);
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
