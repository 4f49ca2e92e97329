//! The DBC decoder: CAN frames to samples, pairing the gyro and accelerometer messages (by the
//! counter, else by time) and counting what was lost.

use nalgebra::Vector3;

use super::mapping::DbcMapping;
use super::signal::Field;
use crate::frame::can::{CanFrame, CanKind};
use crate::frame::counter::Counter;
use crate::frame::counts::FrameCounts;
use crate::frame::health::{DeviceHealth, DeviceKind};
use crate::sample::{DeviceStatus, Sample};

/// Without a counter, two halves pair when their times differ by at most this many periods.
pub(super) const PAIR_WINDOW_PERIODS: f64 = 0.5;

/// One message's worth of a sample, waiting for its partner.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Half {
    values: [f64; 3],
    counter: Option<u64>,
    /// The raw status word, if this message carries the mapped one.
    status: Option<u64>,
    time_s: f64,
}

/// Decodes CAN frames into [`Sample`]s through a [`DbcMapping`]; see the doc of
/// [`crate::frame::dbc`] for the pairing and time rules.
#[derive(Clone, Debug)]
pub struct DbcDecoder {
    map: DbcMapping,
    gyro: Option<Half>,
    accel: Option<Half>,
    counter: Option<Counter>,
    last_slot: Option<u64>,
    /// Samples since the first counter value, gaps included: the clock when a counter is mapped.
    /// Counted here rather than read from the counter, so that time cannot step back when the
    /// learned step shrinks.
    index: u64,
    counts: FrameCounts,
    health: DeviceHealth,
    /// Frames the kernel dropped before the next one ([`DbcDecoder::lost`]), not yet accounted
    /// for in the sample clock.
    lost_frames: u64,
}

impl DbcDecoder {
    /// Parses `dbc_text` and maps `signals` ([`DbcMapping::new`]).
    #[cfg(test)]
    pub(crate) fn new(
        dbc_text: &str,
        signals: &super::CanSignals,
        rate_hz: Option<f64>,
    ) -> Result<DbcDecoder, super::DbcError> {
        Ok(DbcDecoder::from_mapping(DbcMapping::new(
            dbc_text, signals, rate_hz,
        )?))
    }

    /// A decoder over an already resolved mapping.
    pub fn from_mapping(map: DbcMapping) -> DbcDecoder {
        let counter = map.counter_bits().map(Counter::learned);
        DbcDecoder {
            map,
            gyro: None,
            accel: None,
            counter,
            lost_frames: 0,
            last_slot: None,
            index: 0,
            counts: FrameCounts::default(),
            health: DeviceHealth::new(DeviceKind::Dbc),
        }
    }

    /// The kernel dropped `frames` frames just before the next one (a CAN socket's overrun):
    /// they are counted as `overrun`, and the counter gap the next frame shows is not counted
    /// again (the kernel's count is exact where a wrapping counter is not), though the sample
    /// clock skips the samples they held.
    pub fn lost(&mut self, frames: u64) {
        self.counts.overrun += frames;
        self.lost_frames += frames;
    }

    /// The mapping (for its period, or to encode).
    pub fn mapping(&self) -> &DbcMapping {
        &self.map
    }

    /// The counts since this decoder was made.
    pub fn counts(&self) -> FrameCounts {
        self.counts
    }

    /// What the device has said of itself: the status signal, where one is mapped.
    pub fn health(&self) -> DeviceHealth {
        self.health
    }

    /// Ends the stream: a half still waiting for its partner counts as dropped.
    pub fn finish(&mut self) {
        self.counts.dropped += u64::from(self.gyro.take().is_some());
        self.counts.dropped += u64::from(self.accel.take().is_some());
    }

    fn values(fields: &[Field; 3], data: &[u8]) -> [f64; 3] {
        [fields[0].si(data), fields[1].si(data), fields[2].si(data)]
    }

    /// Takes one frame; returns a sample when this frame completes one.
    pub fn push(&mut self, frame: &CanFrame) -> Option<Sample> {
        match frame.kind() {
            CanKind::Error => {
                self.counts.bus_errors += 1;
                return None;
            }
            CanKind::Remote => return None,
            _ => {}
        }
        let is_gyro = self.map.gyro_msg.matches(frame);
        let is_accel = self.map.accel_msg.matches(frame);
        if !is_gyro && !is_accel {
            self.counts.unknown_id += 1;
            return None;
        }
        let msg = if is_gyro {
            &self.map.gyro_msg
        } else {
            &self.map.accel_msg
        };
        let data = frame.data();
        if data.len() < msg.needed {
            self.counts.length += 1;
            return None;
        }
        let counter_field = self
            .map
            .counter
            .as_ref()
            .map(|(g, a)| if is_gyro { g } else { a });
        let counter = counter_field.map(|f| f.raw(data));
        let status = self
            .map
            .status
            .as_ref()
            .filter(|st| if st.in_gyro { is_gyro } else { is_accel })
            .map(|st| st.field.raw(data));
        let gyro = is_gyro.then(|| Self::values(&self.map.gyro, data));
        let accel = is_accel.then(|| Self::values(&self.map.accel, data));
        let finite = gyro
            .iter()
            .chain(accel.iter())
            .all(|v| v.iter().all(|x| x.is_finite()));
        if !finite {
            self.counts.parse += 1;
            return None;
        }
        self.counts.good += 1;
        if let (Some(c), Some(counter_state)) = (counter, self.counter.as_mut())
            && self.last_slot != Some(c)
        {
            let mut missing = counter_state.observe(c).missing;
            if self.lost_frames > 0 {
                // The kernel counted this gap: its samples, for the clock only.
                let per_sample = if self.map.single_message() { 1 } else { 2 };
                missing = self.lost_frames / per_sample;
            } else {
                self.counts.dropped += missing;
            }
            if self.last_slot.is_some() {
                self.index = self.index.saturating_add(1 + missing);
            }
            self.last_slot = Some(c);
        }
        self.lost_frames = 0;
        let time_s = frame.time_s();
        if let (Some(g), Some(a)) = (gyro, accel) {
            return Some(self.sample(g, a, status, time_s));
        }
        let half = Half {
            values: gyro.or(accel).unwrap_or_default(),
            counter,
            status,
            time_s,
        };
        let window = PAIR_WINDOW_PERIODS * self.map.period_s;
        let partners = |other: &Half| match (other.counter, half.counter) {
            (Some(a), Some(b)) => a == b,
            _ => (other.time_s - half.time_s).abs() <= window,
        };
        let (own, other) = if is_gyro {
            (&mut self.gyro, &mut self.accel)
        } else {
            (&mut self.accel, &mut self.gyro)
        };
        match other.take() {
            Some(o) if partners(&o) => {
                self.counts.dropped += u64::from(own.take().is_some());
                let (g, a) = if is_gyro {
                    (half.values, o.values)
                } else {
                    (o.values, half.values)
                };
                Some(self.sample(g, a, half.status.or(o.status), time_s))
            }
            stale => {
                self.counts.dropped += u64::from(stale.is_some());
                self.counts.dropped += u64::from(own.replace(half).is_some());
                None
            }
        }
    }

    /// The sample of a pair, flagged invalid on every channel when the mapped status word
    /// `status` says so.
    fn sample(&mut self, g: [f64; 3], a: [f64; 3], status: Option<u64>, frame_time: f64) -> Sample {
        let time_s = match &self.counter {
            Some(_) => self.index as f64 * self.map.period_s,
            None => frame_time,
        };
        let mut s = Sample::new(
            time_s,
            self.map.period_s,
            Vector3::from(g),
            Vector3::from(a),
        );
        if let (Some(st), Some(raw)) = (&self.map.status, status) {
            let ok = st.valid(raw);
            s.status = DeviceStatus::new([ok; 3], [ok; 3], u32::try_from(raw).unwrap_or(u32::MAX));
            self.health.status = Some(s.status.raw);
        }
        self.health.observe(&s.status, time_s);
        s
    }
}
