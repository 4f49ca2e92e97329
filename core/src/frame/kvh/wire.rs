//! The KVH wire formats: headers, lengths, the message types and [`parse`] (a pure function of
//! the bytes; the module doc of [`super`] draws the frames).

use crate::frame::bit::{BitMessage, BitReport, HEADER_BIT, HEADER_BIT2};
use crate::frame::crc::{CRC32_MPEG2, crc32_mpeg2_32};

/// First byte of every KVH header; the decoder resynchronises on it.
pub(super) const SYNC: u8 = 0xFE;
/// Format A header (PROTOCOLS.md, "Format A"; manual table 5-2).
pub(super) const HEADER_FORMAT_A: [u8; 4] = [0xFE, 0x81, 0xFF, 0x55];
/// Format B header.
pub(super) const HEADER_FORMAT_B: [u8; 4] = [0xFE, 0x81, 0xFF, 0x56];
/// Format C header.
pub(super) const HEADER_FORMAT_C: [u8; 4] = [0xFE, 0x81, 0xFF, 0x57];
/// Format A length, bytes.
pub(super) const LEN_FORMAT_A: usize = 36;
/// Offset of a Format A frame's sequence number (after its status byte).
const SEQUENCE_AT_A: usize = 29;
/// Format B length, bytes.
pub(super) const LEN_FORMAT_B: usize = 40;
/// Format C length, bytes.
pub(super) const LEN_FORMAT_C: usize = 38;
/// Sequence numbers count 0 … 127 (manual table 5-2).
pub(super) const SEQUENCE_MODULUS: u32 = 128;

/// Every header the decoder knows.
pub(super) const HEADERS: [[u8; 4]; 5] = [
    HEADER_FORMAT_A,
    HEADER_FORMAT_B,
    HEADER_FORMAT_C,
    HEADER_BIT,
    HEADER_BIT2,
];

/// The three IMU message formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum KvhFormat {
    /// Format A, the default: no timestamp.
    A,
    /// Format B: with a µs timestamp.
    B,
    /// Format C: with the rotating temperature / magnetometer field.
    C,
}

impl KvhFormat {
    /// The 4-byte header.
    pub(crate) fn header(self) -> [u8; 4] {
        match self {
            KvhFormat::A => HEADER_FORMAT_A,
            KvhFormat::B => HEADER_FORMAT_B,
            KvhFormat::C => HEADER_FORMAT_C,
        }
    }

    /// The whole frame's length, bytes.
    pub const fn frame_len(self) -> usize {
        match self {
            KvhFormat::A => LEN_FORMAT_A,
            KvhFormat::B => LEN_FORMAT_B,
            KvhFormat::C => LEN_FORMAT_C,
        }
    }

    /// Offset of the status byte (the sequence number follows it).
    fn status_at(self) -> usize {
        match self {
            KvhFormat::A => SEQUENCE_AT_A - 1,
            KvhFormat::B | KvhFormat::C => 32,
        }
    }
}

/// One IMU frame, as sent: raw values in the device's units, CRC checked.
///
/// ```text
///        0     4            16           28        32    34    36    38    40
/// A:     |head | rot XYZ    | acc XYZ    |st sq tmp|CRC  |
/// B:     |head | rot XYZ    | acc XYZ    |time µs  |st sq|tmp  |CRC        |
/// C:     |head | rot XYZ    | acc XYZ    |aux f32  |st sq|CRC        |
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct KvhFrame {
    /// Which format.
    pub format: KvhFormat,
    /// Rotation X, Y, Z (rad or °, delta or rate: [`KvhSettings::rotation`](super::KvhSettings::rotation)).
    pub rotation: [f32; 3],
    /// Acceleration X, Y, Z (g or delta m/s: [`KvhSettings::acceleration`](super::KvhSettings::acceleration)).
    pub acceleration: [f32; 3],
    /// Status byte (bits 0–2 gyro valid, 4–6 accelerometer valid).
    pub status: u8,
    /// Sequence number, 0 … 127.
    pub sequence: u8,
    /// Temperature (°C unless set otherwise), Formats A and B.
    pub temperature: Option<i16>,
    /// Timestamp, µs, Format B.
    pub timestamp_us: Option<u32>,
    /// The rotating field of Format C: temperature if `sequence % 4 == 0`, else magnetometer
    /// X/Y/Z.
    pub aux: Option<f32>,
    /// The CRC as sent (and verified).
    pub crc: u32,
}

/// One KVH message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum KvhMessage {
    /// An IMU frame.
    Imu(KvhFrame),
    /// An extended BIT report.
    Bit(BitReport),
}

impl KvhMessage {
    /// Its length on the wire, bytes.
    pub(crate) fn frame_len(&self) -> usize {
        match self {
            KvhMessage::Imu(f) => f.format.frame_len(),
            KvhMessage::Bit(b) => b.message.frame_len(),
        }
    }
}

/// Why bytes are not a KVH message.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub(super) enum KvhError {
    /// The bytes so far are a header, or a prefix of one, but the message is not complete.
    #[error("incomplete: need {needed} bytes, have {available}")]
    Incomplete {
        /// Bytes the message needs.
        needed: usize,
        /// Bytes available.
        available: usize,
    },
    /// No known header at the start.
    #[error("no KVH header at the start")]
    NoHeader,
    /// An IMU frame whose CRC-32 does not match.
    #[error("CRC mismatch: computed {computed:#010x}, frame says {found:#010x}")]
    Crc {
        /// CRC of the covered bytes.
        computed: u32,
        /// CRC in the frame.
        found: u32,
    },
    /// A BIT message whose checksum does not match.
    #[error("BIT checksum mismatch: computed {computed:#04x}, message says {found:#04x}")]
    Checksum {
        /// Sum of the covered bytes, mod 256.
        computed: u8,
        /// Checksum in the message.
        found: u8,
    },
    /// A sequence number over 127 in a frame whose CRC passed.
    #[error("sequence number {0} is over 127")]
    Sequence(u8),
    /// A rotation or acceleration that is NaN or infinite, in a frame whose CRC passed.
    #[error("non-finite rotation or acceleration")]
    NonFinite,
}

#[inline(always)]
fn be_f32(b: &[u8], at: usize) -> f32 {
    f32::from_bits(be_u32(b, at))
}

#[inline(always)]
fn be_u32(b: &[u8], at: usize) -> u32 {
    u32::from_be_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

/// Checks one IMU frame of `format` in exactly `frame` (`format.frame_len()` bytes): the CRC,
/// then the values a good CRC can still carry but a sample cannot.
#[inline(always)]
pub(super) fn check_imu(format: KvhFormat, frame: &[u8]) -> Result<(), KvhError> {
    let len = format.frame_len();
    let found = be_u32(frame, len - 4);
    let computed = match frame.first_chunk::<32>() {
        Some(covered) if len == LEN_FORMAT_A => crc32_mpeg2_32(covered),
        _ => CRC32_MPEG2.checksum(&frame[..len - 4]),
    };
    if computed != found {
        return Err(KvhError::Crc { computed, found });
    }
    // An f32 whose exponent is all ones is NaN or infinite. Tested on the bytes as they lie
    // (big-endian, read little-endian: the exponent is then bits 0–6 and 15), no byte swap;
    // the six tests combined without a branch between them.
    let exponent_all_ones = |at: usize| {
        u32::from_le_bytes([frame[at], frame[at + 1], frame[at + 2], frame[at + 3]]) & 0x807F
            == 0x807F
    };
    if exponent_all_ones(4)
        | exponent_all_ones(8)
        | exponent_all_ones(12)
        | exponent_all_ones(16)
        | exponent_all_ones(20)
        | exponent_all_ones(24)
    {
        return Err(KvhError::NonFinite);
    }
    let sequence = frame[format.status_at() + 1];
    if u32::from(sequence) >= SEQUENCE_MODULUS {
        return Err(KvhError::Sequence(sequence));
    }
    Ok(())
}

/// Parses one IMU frame of `format` from exactly `frame` (`format.frame_len()` bytes).
#[inline(always)]
fn parse_imu(format: KvhFormat, frame: &[u8]) -> Result<KvhFrame, KvhError> {
    check_imu(format, frame)?;
    Ok(read_imu(format, frame))
}

/// Reads the fields of an IMU frame that [`check_imu`] passed.
#[inline(always)]
pub(super) fn read_imu(format: KvhFormat, frame: &[u8]) -> KvhFrame {
    let len = format.frame_len();
    let rotation = [be_f32(frame, 4), be_f32(frame, 8), be_f32(frame, 12)];
    let acceleration = [be_f32(frame, 16), be_f32(frame, 20), be_f32(frame, 24)];
    let at = format.status_at();
    let (status, sequence) = (frame[at], frame[at + 1]);
    let temp = || i16::from_be_bytes([frame[at + 2], frame[at + 3]]);
    let (temperature, timestamp_us, aux) = match format {
        KvhFormat::A => (Some(temp()), None, None),
        KvhFormat::B => (Some(temp()), Some(be_u32(frame, 28)), None),
        KvhFormat::C => (None, None, Some(be_f32(frame, 28))),
    };
    KvhFrame {
        format,
        rotation,
        acceleration,
        status,
        sequence,
        temperature,
        timestamp_us,
        aux,
        crc: be_u32(frame, len - 4),
    }
}

fn parse_bit(message: BitMessage, frame: &[u8]) -> Result<BitReport, KvhError> {
    let len = message.frame_len();
    let computed = frame[..len - 1]
        .iter()
        .fold(0u8, |sum, &b| sum.wrapping_add(b));
    let found = frame[len - 1];
    if computed != found {
        return Err(KvhError::Checksum { computed, found });
    }
    Ok(BitReport::new(message, &frame[4..len - 1]))
}

/// Parses the KVH message at the start of `bytes` (two-phase, like mini-redis: first checks that
/// a whole message is there, then parses it). Bytes after the message are ignored.
pub(super) fn parse(bytes: &[u8]) -> Result<KvhMessage, KvhError> {
    let Some(head) = bytes.first_chunk::<4>() else {
        return if HEADERS.iter().any(|h| h.starts_with(bytes)) {
            Err(KvhError::Incomplete {
                needed: 4,
                available: bytes.len(),
            })
        } else {
            Err(KvhError::NoHeader)
        };
    };
    enum Kind {
        Imu(KvhFormat),
        Bit(BitMessage),
    }
    let kind = match *head {
        HEADER_FORMAT_A => Kind::Imu(KvhFormat::A),
        HEADER_FORMAT_B => Kind::Imu(KvhFormat::B),
        HEADER_FORMAT_C => Kind::Imu(KvhFormat::C),
        HEADER_BIT => Kind::Bit(BitMessage::Bit),
        HEADER_BIT2 => Kind::Bit(BitMessage::Bit2),
        _ => return Err(KvhError::NoHeader),
    };
    let needed = match kind {
        Kind::Imu(f) => f.frame_len(),
        Kind::Bit(m) => m.frame_len(),
    };
    let Some(frame) = bytes.get(..needed) else {
        return Err(KvhError::Incomplete {
            needed,
            available: bytes.len(),
        });
    };
    match kind {
        // One arm per format, so that each is compiled with constant offsets.
        Kind::Imu(KvhFormat::A) => parse_imu(KvhFormat::A, frame).map(KvhMessage::Imu),
        Kind::Imu(KvhFormat::B) => parse_imu(KvhFormat::B, frame).map(KvhMessage::Imu),
        Kind::Imu(KvhFormat::C) => parse_imu(KvhFormat::C, frame).map(KvhMessage::Imu),
        Kind::Bit(m) => parse_bit(m, frame).map(KvhMessage::Bit),
    }
}
