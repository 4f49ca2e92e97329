//! The STIM300 datagrams: what each ID carries, the datasheet's scales, and [`parse`] (a pure
//! function of the bytes; the module doc of [`super`] draws the groups).

use crate::frame::crc::CRC32_MPEG2;

/// The internal sample clock the counter counts, Hz (datasheet).
pub(super) const SAMPLE_CLOCK_HZ: f64 = 2000.0;
/// Gyro rate scale, °/s per LSB: 2^-14 (datasheet).
pub(super) const GYRO_RATE_DEG_S_PER_LSB: f64 = 1.0 / 16384.0;
/// Gyro increment scale, ° per LSB per sample: 2^-21.
pub(super) const GYRO_INCREMENT_DEG_PER_LSB: f64 = 1.0 / 2_097_152.0;
/// Inclinometer scale, g per LSB: 2^-22.
pub(super) const INCL_G_PER_LSB: f64 = 1.0 / 4_194_304.0;
/// Temperature scale, °C per LSB: 2^-8.
pub(super) const TEMPERATURE_C_PER_LSB: f64 = 1.0 / 256.0;
/// Status bits that flag a whole triad (system integrity, start-up, outside operating
/// conditions, overload, measurement-channel error): bits 3–7.
pub(super) const STATUS_TRIAD_BITS: u8 = 0xF8;

/// What a datagram ID carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Layout {
    /// The ID byte.
    pub id: u8,
    /// Accelerometer group present.
    pub accel: bool,
    /// Inclinometer group present.
    pub incl: bool,
    /// Temperature groups present (one per sensor group present).
    pub temperature: bool,
    /// PPS / AUX group present.
    pub aux: bool,
    /// Zero bytes appended for the CRC calculation only.
    pub dummy_bytes: usize,
}

/// The eight base IDs with their groups and dummy-byte counts (PROTOCOLS.md, "Datagram IDs").
const BASE: [(u8, bool, bool, bool, usize); 8] = [
    (0x90, false, false, false, 2),
    (0x91, true, false, false, 0),
    (0x92, false, true, false, 0),
    (0x93, true, true, false, 2),
    (0x94, false, false, true, 3),
    (0xA5, true, false, true, 2),
    (0xA6, false, true, true, 2),
    (0xA7, true, true, true, 1),
];

/// Every datagram ID the decoder knows: the eight base IDs, their PPS twins `0xF0`–`0xF7` and
/// their AUX twins `0x98`–`0x9C`, `0xAD`–`0xAF`.
#[cfg(test)]
pub(super) const IDS: [u8; 24] = [
    0x90, 0x91, 0x92, 0x93, 0x94, 0xA5, 0xA6, 0xA7, // base
    0xF0, 0xF1, 0xF2, 0xF3, 0xF4, 0xF5, 0xF6, 0xF7, // PPS
    0x98, 0x99, 0x9A, 0x9B, 0x9C, 0xAD, 0xAE, 0xAF, // AUX
];

impl Layout {
    /// The layout of a datagram ID, or `None` for an ID outside the table.
    pub fn of(id: u8) -> Option<Layout> {
        let (base, aux) = match id {
            0x90..=0x94 | 0xA5..=0xA7 => (id, false),
            0xF0..=0xF4 => (0x90 + (id - 0xF0), true),
            0xF5..=0xF7 => (0xA5 + (id - 0xF5), true),
            0x98..=0x9C | 0xAD..=0xAF => (id - 8, true),
            _ => return None,
        };
        let &(_, accel, incl, temperature, dummy_bytes) =
            BASE.iter().find(|entry| entry.0 == base)?;
        Some(Layout {
            id,
            accel,
            incl,
            temperature,
            aux,
            dummy_bytes,
        })
    }

    /// Sensor groups present (gyro, accel, inclinometer).
    pub(super) fn groups(&self) -> usize {
        1 + usize::from(self.accel) + usize::from(self.incl)
    }

    /// The datagram's length without CR LF, bytes.
    pub(crate) fn frame_len(&self) -> usize {
        let temps = if self.temperature {
            7 * self.groups()
        } else {
            0
        };
        1 + 10 * self.groups() + temps + if self.aux { 4 } else { 0 } + 1 + 2 + 4
    }
}

/// A triad of 24-bit values and its status byte.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub(crate) struct Triad {
    /// X, Y, Z, raw LSBs.
    pub raw: [i32; 3],
    /// The group's status byte.
    pub status: u8,
}

/// One datagram, as sent: raw LSBs, CRC checked. For example `0x93` (38 bytes):
///
/// ```text
///  0  1            10 11           20 21           30 31  32   34       38
///  |ID| gyro XYZ     |st| accel XYZ  |st| incl XYZ   |st|cnt|lat |CRC     |
///       3 × i24            3 × i24         3 × i24         u8  u16  + 2 dummy bytes in the CRC
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Stim300Frame {
    /// What the ID carries.
    pub layout: Layout,
    /// Gyro group.
    pub gyro: Triad,
    /// Accelerometer group, if the ID has it.
    pub accel: Option<Triad>,
    /// Inclinometer group, if the ID has it.
    pub incl: Option<Triad>,
    /// Temperatures (gyro, then accel and inclinometer where present; i16 × 2^-8 °C) and
    /// their status bytes, if the ID has them.
    pub temperatures: Option<[([i16; 3], u8); 3]>,
    /// The PPS / AUX value and status, if the ID has them.
    pub aux: Option<(i32, u8)>,
    /// Sample counter.
    pub counter: u8,
    /// Latency, µs.
    pub latency_us: u16,
    /// The CRC as sent (and verified).
    pub crc: u32,
}

/// Why bytes are not a STIM300 datagram.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Stim300Error {
    /// Nothing, or not the whole datagram yet.
    #[error("incomplete: need {needed} bytes, have {available}")]
    Incomplete {
        /// Bytes the datagram needs.
        needed: usize,
        /// Bytes available.
        available: usize,
    },
    /// The first byte is not a datagram ID in the table.
    #[error("unknown datagram id {0:#04x}")]
    UnknownId(u8),
    /// The CRC does not match.
    #[error("CRC mismatch: computed {computed:#010x}, datagram says {found:#010x}")]
    Crc {
        /// CRC over the covered bytes and dummies.
        computed: u32,
        /// CRC in the datagram.
        found: u32,
    },
}

#[inline]
fn be_i24(b: &[u8], at: usize) -> i32 {
    i32::from_be_bytes([b[at], b[at + 1], b[at + 2], 0]) >> 8
}

fn triad(b: &[u8], at: usize) -> Triad {
    Triad {
        raw: [be_i24(b, at), be_i24(b, at + 3), be_i24(b, at + 6)],
        status: b[at + 9],
    }
}

fn temps(b: &[u8], at: usize) -> ([i16; 3], u8) {
    let t = |i: usize| i16::from_be_bytes([b[at + i], b[at + i + 1]]);
    ([t(0), t(2), t(4)], b[at + 6])
}

/// The CRC of a datagram's covered bytes plus its dummy bytes.
pub(super) fn datagram_crc(covered: &[u8], dummy_bytes: usize) -> u32 {
    let mut digest = CRC32_MPEG2.digest();
    digest.update(covered);
    digest.update(&[0u8; 3][..dummy_bytes.min(3)]);
    digest.finalize()
}

/// Parses the datagram at the start of `bytes` (CR LF and anything after it are ignored).
pub(super) fn parse(bytes: &[u8]) -> Result<Stim300Frame, Stim300Error> {
    let Some(&id) = bytes.first() else {
        return Err(Stim300Error::Incomplete {
            needed: 1,
            available: 0,
        });
    };
    let layout = Layout::of(id).ok_or(Stim300Error::UnknownId(id))?;
    let len = layout.frame_len();
    let Some(b) = bytes.get(..len) else {
        return Err(Stim300Error::Incomplete {
            needed: len,
            available: bytes.len(),
        });
    };
    let found = u32::from_be_bytes([b[len - 4], b[len - 3], b[len - 2], b[len - 1]]);
    let computed = datagram_crc(&b[..len - 4], layout.dummy_bytes);
    if computed != found {
        return Err(Stim300Error::Crc { computed, found });
    }
    let mut at = 1;
    let mut group = |present: bool| {
        present.then(|| {
            let t = triad(b, at);
            at += 10;
            t
        })
    };
    let gyro = group(true).unwrap_or_default();
    let accel = group(layout.accel);
    let incl = group(layout.incl);
    let temperatures = layout.temperature.then(|| {
        let mut out = [([0i16; 3], 0u8); 3];
        for (slot, present) in [true, layout.accel, layout.incl].into_iter().enumerate() {
            if present {
                out[slot] = temps(b, at);
                at += 7;
            }
        }
        out
    });
    let aux = layout.aux.then(|| {
        let v = (be_i24(b, at), b[at + 3]);
        at += 4;
        v
    });
    Ok(Stim300Frame {
        layout,
        gyro,
        accel,
        incl,
        temperatures,
        aux,
        counter: b[at],
        latency_us: u16::from_be_bytes([b[at + 1], b[at + 2]]),
        crc: found,
    })
}
