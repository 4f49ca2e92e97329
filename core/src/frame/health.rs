//! What a device says of itself besides its samples: which channels it flags, its status word,
//! its temperatures, its built-in test. Each decoder keeps a [`DeviceHealth`] beside its
//! [`FrameCounts`](super::FrameCounts), updated as frames decode (a store or two a frame; the
//! rest only when a channel is flagged), and [`DeviceHealth::report`] turns it into a report's
//! `device` object.

use super::bit::{BitMessage, BitReport};
use crate::sample::{DeviceStatus, SENSOR_FAULT_HOLD_S};
use gyrolat_proto::{Bit, Device};

/// The channels' names in a report, in [`DeviceStatus`]'s order.
pub(crate) const CHANNELS: [&str; 6] = [
    "gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z",
];

/// The decoder a [`DeviceHealth`] comes from: how to read its status word.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DeviceKind {
    /// KVH 1750 / 1775: the status byte, a temperature, extended BIT reports.
    Kvh1750,
    /// Sensonor STIM300: a status byte per group, temperatures per sensor.
    Stim300,
    /// Text lines: no status.
    Text,
    /// CAN signals by a DBC file: the status signal, if mapped.
    Dbc,
    /// The built-in simulator: its samples' status.
    Simulator,
}

impl DeviceKind {
    /// The report's name for it.
    pub fn as_str(self) -> &'static str {
        match self {
            DeviceKind::Kvh1750 => "kvh1750",
            DeviceKind::Stim300 => "stim300",
            DeviceKind::Text => "text",
            DeviceKind::Dbc => "dbc",
            DeviceKind::Simulator => "simulator",
        }
    }
}

/// What a device has said of itself, as its decoder kept it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DeviceHealth {
    /// Whose.
    pub kind: DeviceKind,
    /// Device time of the latest sample, seconds.
    latest_s: f64,
    /// Device time each channel was last flagged invalid, seconds (−∞: never).
    flagged_s: [f64; 6],
    /// The latest status word as sent ([`DeviceStatus::raw`]); `None` before the first sample
    /// and where the format has none.
    pub(crate) status: Option<u32>,
    /// The latest device temperature, °C (KVH); NaN before one. NaN rather than `Option` here
    /// and below: every decoder holds one of these, and the smaller it is, the smaller they are.
    pub(crate) temperature_c: f32,
    /// The latest temperature per sensor, °C: gyro x, y, z, accelerometer x, y, z,
    /// inclinometer x, y, z (STIM300, for the groups its datagram has); NaN where none.
    pub(crate) temperatures_c: [f32; 9],
    /// The latest built-in-test report (KVH).
    pub(crate) bit: Option<BitReport>,
}

impl DeviceHealth {
    /// Nothing heard yet from a device of `kind`.
    pub const fn new(kind: DeviceKind) -> DeviceHealth {
        DeviceHealth {
            kind,
            latest_s: f64::NEG_INFINITY,
            flagged_s: [f64::NEG_INFINITY; 6],
            status: None,
            temperature_c: f32::NAN,
            temperatures_c: [f32::NAN; 9],
            bit: None,
        }
    }

    /// A sample's channel flags at device time `time_s` (the status word, where the format has
    /// one, the decoder sets in `Self::status`).
    #[inline(always)]
    pub fn observe(&mut self, status: &DeviceStatus, time_s: f64) {
        self.latest_s = time_s;
        if !status.all_valid() {
            self.flag(status, time_s);
        }
    }

    #[cold]
    fn flag(&mut self, status: &DeviceStatus, time_s: f64) {
        let valid = status.gyro_valid().into_iter().chain(status.accel_valid());
        for (at, ok) in self.flagged_s.iter_mut().zip(valid) {
            if !ok {
                *at = time_s;
            }
        }
    }

    /// The latest built-in-test report (KVH); `None` before one.
    pub fn bit(&self) -> Option<BitReport> {
        self.bit
    }

    /// The channels flagged within the estimator's sensor-fault hold (1 s of device time) of
    /// the latest sample, by name: the channels its `sensor_status` fault is up for.
    pub fn invalid(&self) -> impl Iterator<Item = &'static str> + '_ {
        CHANNELS
            .into_iter()
            .zip(self.flagged_s)
            .filter(move |(_, at)| self.latest_s - at <= SENSOR_FAULT_HOLD_S)
            .map(|(name, _)| name)
    }

    /// The report's `device` object; its invalid channels are [`Self::invalid`]'s.
    pub fn report(&self) -> Device {
        let sensors = ["gyro", "accel", "incl"];
        let known = |t: f32| (!t.is_nan()).then_some(f64::from(t));
        let temperatures: std::collections::BTreeMap<String, f64> = (self.temperatures_c.iter())
            .enumerate()
            .filter_map(|(i, &t)| {
                let name = format!("{}_{}", sensors[i / 3], ["x", "y", "z"][i % 3]);
                known(t).map(|t| (name, t))
            })
            .collect();
        let gyro: Vec<f64> = self.temperatures_c[..3]
            .iter()
            .filter_map(|&t| known(t))
            .collect();
        let gyro_mean = (!gyro.is_empty()).then(|| gyro.iter().sum::<f64>() / gyro.len() as f64);
        Device {
            kind: self.kind.as_str().into(),
            invalid: self.invalid().map(String::from).collect(),
            status_word: self.status,
            conditions: match (self.kind, self.status) {
                (DeviceKind::Stim300, Some(raw)) => stim300_conditions(raw),
                _ => Vec::new(),
            },
            temperature_c: known(self.temperature_c).or(gyro_mean),
            temperatures_c: (!temperatures.is_empty()).then_some(temperatures),
            bit: self.bit.map(|b| Bit {
                passed: b.ok,
                message: match b.message {
                    BitMessage::Bit => "bit",
                    BitMessage::Bit2 => "bit2",
                }
                .into(),
                failed_tests: b.failed_tests().map(|t| t as u32).collect(),
            }),
        }
    }
}

/// What a STIM300's status bytes say of whole groups (bits 3–7; PROTOCOLS.md, "Status byte"),
/// e.g. `"gyro: overload"`; the channel bits are in `invalid`.
fn stim300_conditions(raw: u32) -> Vec<String> {
    const BITS: [(u8, &str); 5] = [
        (7, "system integrity error"),
        (6, "start-up"),
        (5, "outside operating conditions"),
        (4, "overload"),
        (3, "measurement-channel error"),
    ];
    let groups = ["gyro", "accel", "incl", "temperature or aux"];
    let mut out = Vec::new();
    for (g, name) in groups.iter().enumerate() {
        let byte = (raw >> (8 * g)) as u8;
        for (bit, meaning) in BITS {
            if byte & (1 << bit) != 0 {
                out.push(format!("{name}: {meaning}"));
            }
        }
        // The inclinometer, temperature and AUX groups' channel bits flag no gyro or
        // accelerometer channel: named here.
        if g >= 2 {
            for (bit, axis) in [(0, "x"), (1, "y"), (2, "z")] {
                if byte & (1 << bit) != 0 {
                    out.push(format!("{name}: channel {axis} flagged"));
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_channel_is_invalid_for_the_hold_after_its_last_flag() {
        let mut h = DeviceHealth::new(DeviceKind::Kvh1750);
        h.observe(&DeviceStatus::OK, 0.0);
        assert_eq!(h.invalid().count(), 0);
        h.observe(
            &DeviceStatus::new([true, true, false], [true; 3], 0x73),
            1.0,
        );
        h.observe(&DeviceStatus::new([true; 3], [true; 3], 0x77), 1.5);
        assert_eq!(h.invalid().collect::<Vec<_>>(), ["gyro_z"]);
        h.observe(&DeviceStatus::new([true; 3], [true; 3], 0x77), 2.01);
        assert_eq!(h.invalid().count(), 0);
        let d = h.report();
        assert_eq!((d.kind.as_str(), d.status_word), ("kvh1750", None));
    }

    #[test]
    fn stim300_status_bytes_read_as_conditions() {
        // Gyro overload, accelerometer start-up, inclinometer channel y.
        let raw = 0x10 | 0x40 << 8 | 0x02 << 16;
        assert_eq!(
            stim300_conditions(raw),
            [
                "gyro: overload",
                "accel: start-up",
                "incl: channel y flagged"
            ]
        );
        assert!(stim300_conditions(0).is_empty());
    }
}
