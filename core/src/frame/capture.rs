//! A capture both ways: the records in a serial protocol's bytes or a candump log
//! ([`CaptureDecoder`]), and the bytes of samples as a device configured so would write them
//! ([`SerialProtocol::encode`], [`write_candump`], with the choices of [`Emit`]). One dispatch
//! per direction, for the replay source, `gyrolat replay` and `gyrolat simulate`.

use super::candump::{self, CandumpCodec};
use super::counts::FrameCounts;
use super::dbc::{DbcDecoder, DbcMapping};
use super::health::DeviceHealth;
use super::kvh::{self, KvhFormat};
use super::serial::{SerialCodec, SerialProtocol};
use super::stim300::{self, LineEnd, Stim300Error};
use super::text::{self, Checksum};
use crate::sample::{Record, Sample};
use bytes::BytesMut;

/// What a device's own configuration chooses about its output and a reader takes as it comes:
/// the encoders' options (`gyrolat simulate` states their defaults).
#[derive(Clone, Debug, PartialEq)]
pub struct Emit {
    /// The KVH message format.
    pub kvh_format: KvhFormat,
    /// The STIM300 datagram identifier (a [`stim300::Layout`] must know it).
    pub stim300_datagram: u8,
    /// What follows a STIM300 datagram.
    pub stim300_line_end: LineEnd,
    /// Whether a text line carries its checksum.
    pub text_checksum: Checksum,
    /// The interface name a candump line names.
    pub can_interface: String,
    /// Added to each sample's time in a candump log, seconds: a log's times are the wall
    /// clock's, a sample's count from the start.
    pub candump_epoch_s: f64,
}

impl SerialProtocol {
    /// Appends sample number `n` (which sets its sequence or counter) as a device with these
    /// settings writes it; an error only for a STIM300 datagram identifier no layout knows.
    pub fn encode(
        &self,
        n: u64,
        sample: &Sample,
        emit: &Emit,
        out: &mut Vec<u8>,
    ) -> Result<(), Stim300Error> {
        match self {
            // The encoder takes the 7-bit sequence out of the low byte.
            SerialProtocol::Kvh1750(settings) => {
                kvh::encode(sample, settings, emit.kvh_format, n as u8, out)
            }
            SerialProtocol::Stim300(settings) => {
                let step = u64::from(stim300::counter_step(settings.rate_hz));
                let counter = (n.wrapping_mul(step) % 256) as u8;
                stim300::encode(
                    sample,
                    settings,
                    emit.stim300_datagram,
                    counter,
                    emit.stim300_line_end,
                    out,
                )?;
            }
            SerialProtocol::Text(settings) => {
                text::encode(sample, settings, emit.text_checksum, out)
            }
        }
        Ok(())
    }
}

/// Appends sample number `n` as the candump lines of the CAN frames `mapping` makes of it.
pub fn write_candump(
    mapping: &DbcMapping,
    n: u64,
    sample: &Sample,
    emit: &Emit,
    out: &mut Vec<u8>,
) {
    let mut shifted = *sample;
    shifted.time_s += emit.candump_epoch_s;
    for f in mapping.encode(&shifted, n) {
        out.extend_from_slice(candump::format_candump_line(&f, &emit.can_interface).as_bytes());
        out.push(b'\n');
    }
}

/// The decoder of a capture: a serial protocol's bytes, or a candump log decoded with a DBC.
#[derive(Clone, Debug)]
pub struct CaptureDecoder(Capture);

#[derive(Clone, Debug)]
enum Capture {
    /// Raw bytes of a serial protocol (boxed, as the DBC decoder is: either is a few hundred
    /// bytes, and the enum should not be the size of the larger).
    Serial(Box<SerialCodec>),
    /// candump lines, then the DBC's signals.
    Candump {
        lines: CandumpCodec,
        dbc: Box<DbcDecoder>,
    },
}

impl CaptureDecoder {
    /// A decoder of a serial capture of `protocol`.
    pub fn serial(protocol: &SerialProtocol) -> CaptureDecoder {
        CaptureDecoder(Capture::Serial(Box::new(SerialCodec::new(protocol))))
    }

    /// A decoder of a candump log with `mapping`.
    pub fn candump(mapping: DbcMapping) -> CaptureDecoder {
        CaptureDecoder(Capture::Candump {
            lines: CandumpCodec::new(),
            dbc: Box::new(DbcDecoder::from_mapping(mapping)),
        })
    }

    /// A serial capture's codec, to take its records straight from the buffer
    /// ([`SerialCodec::records`]); `None` for a candump log.
    pub fn serial_mut(&mut self) -> Option<&mut SerialCodec> {
        match &mut self.0 {
            Capture::Serial(codec) => Some(codec),
            Capture::Candump { .. } => None,
        }
    }

    /// Counts so far: for a candump log, the DBC decoder's (samples, unknown ids, unpaired
    /// messages) plus the log's bad lines.
    pub fn counts(&self) -> FrameCounts {
        match &self.0 {
            Capture::Serial(codec) => codec.counts(),
            Capture::Candump { lines, dbc } => {
                let (mut c, l) = (dbc.counts(), lines.counts());
                c.parse += l.parse;
                c.length += l.length;
                c.garbage_bytes += l.garbage_bytes;
                c
            }
        }
    }

    /// What the device has said of itself (for a candump log, by its status signal).
    pub fn health(&self) -> DeviceHealth {
        match &self.0 {
            Capture::Serial(codec) => codec.health(),
            Capture::Candump { dbc, .. } => dbc.health(),
        }
    }

    /// Appends the records of `buf`'s whole frames to `batch` until it holds `max`, taking
    /// their bytes out of `buf`; at the end of the capture (`eof`), what is left is counted
    /// and dropped, so that `buf` ends empty.
    pub fn decode_into(
        &mut self,
        buf: &mut BytesMut,
        eof: bool,
        batch: &mut Vec<Record>,
        max: usize,
    ) {
        let room = max.saturating_sub(batch.len());
        match &mut self.0 {
            Capture::Serial(codec) if eof => {
                batch.extend(std::iter::from_fn(|| codec.decode_eof(buf)).take(room))
            }
            Capture::Serial(codec) => batch.extend(codec.records(buf).take(room)),
            Capture::Candump { lines, dbc } => {
                while batch.len() < max {
                    let frame = if eof {
                        lines.decode_eof(buf)
                    } else {
                        lines.decode(buf)
                    };
                    match frame {
                        Some(frame) => batch.extend(dbc.push(&frame).map(Record::Sample)),
                        None => {
                            if eof {
                                dbc.finish();
                            }
                            break;
                        }
                    }
                }
            }
        }
    }
}
