//! What every decoder counts ([`FrameCounts`]); the module doc of [`super`] says how each count
//! is defined.

/// Frame counts by kind, since the decoder was made. The daemon publishes them as `frames`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrameCounts {
    /// Frames that decoded and passed their checks.
    pub good: u64,
    /// Frames whose CRC or checksum failed.
    pub crc: u64,
    /// Frames whose length was wrong (too long, truncated, over the cap).
    pub length: u64,
    /// Frames with an identifier the decoder does not know (CAN ids not in the DBC mapping,
    /// STIM300 datagram ids outside the table).
    pub unknown_id: u64,
    /// Frames or lines that did not parse (bad numbers, wrong field count, ...).
    pub parse: u64,
    /// Bytes skipped while resynchronising (not frames).
    pub garbage_bytes: u64,
    /// Samples the device sent that never arrived, from sequence or counter gaps, plus CAN
    /// samples that lost their partner message.
    pub dropped: u64,
    /// CAN error frames: the bus or controller reporting a frame it could not receive (CRC,
    /// stuffing, bus-off...). Each stands for a frame lost on the wire.
    pub bus_errors: u64,
    /// Frames the kernel dropped before the daemon read them, by the kernel's own count: a CAN
    /// socket's receive queue overflowing (`SO_RXQ_OVFL`), and the frames a UART's overruns
    /// cost (`TIOCGICOUNT` counts bytes; the serial source turns them into frames, less what the
    /// decoder's own counts already saw of the same loss).
    pub overrun: u64,
}

impl FrameCounts {
    /// Frames that were seen but could not be used: CRC, length, unknown id and parse errors,
    /// and CAN error frames.
    pub fn bad(&self) -> u64 {
        self.crc + self.length + self.unknown_id + self.parse + self.bus_errors
    }

    /// What never reached the estimate: samples lost to gaps ([`FrameCounts::dropped`]) and
    /// frames the kernel dropped ([`FrameCounts::overrun`]). The protocol's `frames.dropped`.
    pub fn lost(&self) -> u64 {
        self.dropped + self.overrun
    }
}

impl std::ops::AddAssign<&FrameCounts> for FrameCounts {
    /// Adds another decoder's counts to these (a daemon that reopens its port keeps one total).
    fn add_assign(&mut self, other: &FrameCounts) {
        self.good += other.good;
        self.crc += other.crc;
        self.length += other.length;
        self.unknown_id += other.unknown_id;
        self.parse += other.parse;
        self.garbage_bytes += other.garbage_bytes;
        self.dropped += other.dropped;
        self.bus_errors += other.bus_errors;
        self.overrun += other.overrun;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_add_and_bad() {
        let mut a = FrameCounts {
            good: 1,
            crc: 2,
            length: 3,
            unknown_id: 4,
            parse: 5,
            garbage_bytes: 6,
            dropped: 7,
            bus_errors: 8,
            overrun: 9,
        };
        assert_eq!(a.bad(), 22);
        assert_eq!(a.lost(), 16);
        let b = a;
        a += &b;
        assert_eq!(a.good, 2);
        assert_eq!(a.dropped, 14);
        assert_eq!(a.bus_errors, 16);
        assert_eq!(a.overrun, 18);
    }
}
