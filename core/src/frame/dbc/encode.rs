//! The DBC encoder: a sample to the CAN frames the IMU would send (the simulator's, and the
//! round-trip tests').

use nalgebra::Vector3;

use super::mapping::{DbcMapping, Msg};
use super::signal::Field;
use crate::frame::can::{CANFD_LENGTHS, CanFrame};
use crate::sample::Sample;

/// Flags of CAN FD frames written by [`DbcMapping::encode`]: BRS | FDF.
pub(super) const ENCODE_FD_FLAGS: u8 = 0x05;

impl DbcMapping {
    /// The CAN frames the IMU would send for `sample` (gyro message, then accelerometer message;
    /// one frame if they are the same), quantised to the signals' resolution and saturated to
    /// their range. `counter` goes into the counter signal, modulo its range. Messages over 8
    /// bytes become CAN FD frames (`ENCODE_FD_FLAGS`), padded to a CAN FD length. Each frame's
    /// time is `sample.time_s`. A mapped status signal carries `sample.status.raw` where the
    /// sample is flagged, else 0.
    pub fn encode(&self, sample: &Sample, counter: u64) -> Vec<CanFrame> {
        let mut frames = Vec::with_capacity(2);
        let status = self.status.as_ref().map(|st| {
            let raw = if sample.status.all_valid() {
                st.valid_mask
            } else {
                u64::from(sample.status.raw)
            };
            (st, raw)
        });
        let mut one = |msg: &Msg,
                       parts: &[(&[Field; 3], &Vector3<f64>)],
                       cnt: Option<&Field>,
                       in_gyro: bool| {
            let len = if msg.size <= 8 {
                msg.size
            } else {
                CANFD_LENGTHS
                    .iter()
                    .copied()
                    .find(|&l| l >= msg.size)
                    .unwrap_or(64)
            };
            let mut data = [0u8; 64];
            for (fields, v) in parts {
                for (f, x) in fields.iter().zip(v.iter()) {
                    f.put(&mut data, *x);
                }
            }
            if let Some(c) = cnt {
                let mask = if c.size == 64 {
                    u64::MAX
                } else {
                    (1u64 << c.size) - 1
                };
                c.put_raw(&mut data, counter & mask);
            }
            if let Some((st, raw)) = status
                && (st.in_gyro == in_gyro || parts.len() == 2)
            {
                st.field.put_raw(&mut data, raw);
            }
            let frame = if msg.size <= 8 {
                CanFrame::new(msg.id, msg.extended, &data[..len], sample.time_s)
            } else {
                CanFrame::new_fd(
                    msg.id,
                    msg.extended,
                    ENCODE_FD_FLAGS,
                    &data[..len],
                    sample.time_s,
                )
            };
            // The mapping was checked: the id fits its format and the length is a valid one.
            if let Ok(f) = frame {
                frames.push(f);
            }
        };
        let cg = self.counter.as_ref().map(|c| &c.0);
        let ca = self.counter.as_ref().map(|c| &c.1);
        if self.single_message() {
            one(
                &self.gyro_msg,
                &[(&self.gyro, &sample.gyro), (&self.accel, &sample.accel)],
                cg,
                true,
            );
        } else {
            one(&self.gyro_msg, &[(&self.gyro, &sample.gyro)], cg, true);
            one(&self.accel_msg, &[(&self.accel, &sample.accel)], ca, false);
        }
        frames
    }
}
