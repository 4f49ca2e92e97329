//! candump logs (can-utils `candump -l`), one frame a line:
//!
//! ```text
//! (1436509052.249713) can0 123#DEADBEEF          classical, 3-hex standard id
//! (1436509052.249713) can0 12345678#0102         classical, 8-hex extended id
//! (1436509052.249713) can0 123#R                 remote; `#R4` asks for 4 bytes
//! (1436509052.249713) can0 123##5001122334455    CAN FD: flags nibble (here BRS|FDF), data
//! (1436509052.249713021) can0 123#DEADBEEF       nanosecond timestamps (9 digits)
//! (1436509052.249713) can0 123#11.22.33 T        `.` between bytes; `candump -x` direction
//! ```
//!
//! Grammar as in can-utils `lib.h` `parse_canframe()`: the id's *width* picks the format
//! (3 hex digits standard, 8 extended; `800#` is an error, not an extended id); an 8-digit id with
//! `CAN_ERR_FLAG` (`0x20000000`) is an error frame; a classical 8-byte frame may end in `_X`, a
//! raw DLC of 9–F (accepted and dropped). The timestamp has 6 or 9 fractional digits. Lines not
//! starting with `(` are comments. Lines are capped at `MAX_LINE_LEN` bytes, so a corrupt log
//! cannot make the reader buffer without bound.

use bytes::BytesMut;

use super::can::CAN_MAX_LEN;
use super::can::{CanFrame, CanFrameError, CanKind};
use super::counts::FrameCounts;
use super::settings::MAX_TIME_S;

/// The longest line accepted, bytes, without its newline. The longest real line (a 64-byte
/// CAN FD frame, a 9-digit timestamp, a 15-character interface name, a direction) is about 180.
pub(crate) const MAX_LINE_LEN: usize = 256;
/// Error-frame flag in an 8-digit id (`CAN_ERR_FLAG`, linux/can.h).
pub(crate) const CAN_ERR_FLAG: u32 = 0x2000_0000;
/// Longest interface name (`IFNAMSIZ` − 1, linux/if.h).
pub(crate) const MAX_IFACE_LEN: usize = 15;

/// Why a candump line is not a frame.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub(crate) enum CandumpError {
    /// Over [`MAX_LINE_LEN`].
    #[error("line of {len} bytes is over the {MAX_LINE_LEN}-byte cap")]
    TooLong {
        /// Its length, bytes (at least).
        len: usize,
    },
    /// Not UTF-8 (only from [`CandumpCodec`]).
    #[error("line is not UTF-8")]
    NotUtf8,
    /// The `(seconds.fraction)` field is malformed.
    #[error("bad timestamp: want (seconds.ffffff) or (seconds.fffffffff), at most 1e10 s")]
    Timestamp,
    /// Interface or frame field missing, or extra fields.
    #[error("want `(time) interface frame [R|T]`")]
    Fields,
    /// The interface name is too long.
    #[error("interface name over {MAX_IFACE_LEN} characters")]
    Interface,
    /// The id is not 3 or 8 hex digits.
    #[error("bad CAN id {0:?}: want 3 or 8 hex digits")]
    Id(String),
    /// The payload is not hex bytes, or the `R`/`_X`/flags part is malformed.
    #[error("bad frame payload")]
    Payload,
    /// A valid-looking line describing an impossible frame.
    #[error(transparent)]
    Frame(#[from] CanFrameError),
}

fn hex_nibble(c: u8) -> Option<u8> {
    (c as char).to_digit(16).map(|d| d as u8)
}

/// Parses hex bytes, allowing `.` between them, into `out`; returns the count.
fn hex_bytes(s: &str, out: &mut [u8; 64]) -> Result<usize, CandumpError> {
    let mut n = 0;
    let mut high: Option<u8> = None;
    for c in s.bytes() {
        if c == b'.' && high.is_none() {
            continue;
        }
        let v = hex_nibble(c).ok_or(CandumpError::Payload)?;
        match high.take() {
            None => high = Some(v),
            Some(h) => {
                *out.get_mut(n).ok_or(CandumpError::Payload)? = h << 4 | v;
                n += 1;
            }
        }
    }
    if high.is_some() {
        return Err(CandumpError::Payload);
    }
    Ok(n)
}

fn timestamp(s: &str) -> Result<f64, CandumpError> {
    let (secs, frac) = s.split_once('.').ok_or(CandumpError::Timestamp)?;
    let digits = |t: &str| !t.is_empty() && t.len() <= 20 && t.bytes().all(|b| b.is_ascii_digit());
    if !digits(secs) || !digits(frac) || !(frac.len() == 6 || frac.len() == 9) {
        return Err(CandumpError::Timestamp);
    }
    let frac_len = frac.len();
    let secs: u64 = secs.parse().map_err(|_| CandumpError::Timestamp)?;
    let frac: u64 = frac.parse().map_err(|_| CandumpError::Timestamp)?;
    let scale = if frac_len == 6 { 1e-6 } else { 1e-9 };
    let t = secs as f64 + frac as f64 * scale;
    if t > MAX_TIME_S {
        return Err(CandumpError::Timestamp);
    }
    Ok(t)
}

/// Parses one candump line (a trailing CR/LF is ignored). `Ok(None)` for a comment or blank line.
pub(crate) fn parse_line(line: &str) -> Result<Option<CanFrame>, CandumpError> {
    if line.len() > MAX_LINE_LEN {
        return Err(CandumpError::TooLong { len: line.len() });
    }
    let line = line.trim_end_matches(['\r', '\n']);
    let Some(rest) = line.strip_prefix('(') else {
        return Ok(None);
    };
    let (ts, rest) = rest.split_once(')').ok_or(CandumpError::Timestamp)?;
    let time_s = timestamp(ts)?;
    let mut fields = rest.split_ascii_whitespace();
    let iface = fields.next().ok_or(CandumpError::Fields)?;
    let frame = fields.next().ok_or(CandumpError::Fields)?;
    match fields.next() {
        None | Some("R" | "T" | "r" | "t") => {}
        Some(_) => return Err(CandumpError::Fields),
    }
    if fields.next().is_some() || !rest.starts_with(' ') {
        return Err(CandumpError::Fields);
    }
    if iface.len() > MAX_IFACE_LEN {
        return Err(CandumpError::Interface);
    }
    let (id_str, payload) = frame
        .split_once('#')
        .ok_or_else(|| CandumpError::Id(frame.chars().take(16).collect()))?;
    let bad_id = || CandumpError::Id(id_str.chars().take(16).collect());
    let extended = match id_str.len() {
        3 => false,
        8 => true,
        _ => return Err(bad_id()),
    };
    if !id_str.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(bad_id());
    }
    let id = u32::from_str_radix(id_str, 16).map_err(|_| bad_id())?;
    let mut data = [0u8; 64];
    if extended && id & CAN_ERR_FLAG != 0 {
        let n = hex_bytes(payload, &mut data)?;
        return Ok(Some(CanFrame::new_error(
            id & !CAN_ERR_FLAG,
            &data[..n],
            time_s,
        )?));
    }
    if let Some(fd) = payload.strip_prefix('#') {
        let flags = fd
            .bytes()
            .next()
            .and_then(hex_nibble)
            .ok_or(CandumpError::Payload)?;
        let n = hex_bytes(&fd[1..], &mut data)?;
        return Ok(Some(CanFrame::new_fd(
            id,
            extended,
            flags,
            &data[..n],
            time_s,
        )?));
    }
    if let Some(r) = payload.strip_prefix('R') {
        let len = match r.as_bytes() {
            [] => 0,
            [c] => hex_nibble(*c).ok_or(CandumpError::Payload)?,
            _ => return Err(CandumpError::Payload),
        };
        return Ok(Some(CanFrame::new_remote(id, extended, len, time_s)?));
    }
    // A raw DLC 9–F may follow an 8-byte payload as `_X`.
    let (payload, raw_dlc) = match payload.split_once('_') {
        None => (payload, false),
        Some((p, dlc)) => {
            let ok = matches!(dlc.as_bytes(), [c] if hex_nibble(*c).is_some_and(|v| v > 8));
            if !ok {
                return Err(CandumpError::Payload);
            }
            (p, true)
        }
    };
    let n = hex_bytes(payload, &mut data)?;
    if raw_dlc && n != CAN_MAX_LEN {
        return Err(CandumpError::Payload);
    }
    Ok(Some(CanFrame::new(id, extended, &data[..n], time_s)?))
}

/// Formats a frame as a candump log line (without newline), with a 6-digit timestamp, as
/// `candump -l` writes it. A negative or non-finite time is written as 0.
pub fn format_candump_line(frame: &CanFrame, iface: &str) -> String {
    use std::fmt::Write;
    let t = if frame.time_s().is_finite() && frame.time_s() > 0.0 {
        frame.time_s()
    } else {
        0.0
    };
    let mut secs = t.trunc() as u64;
    let mut micros = ((t - t.trunc()) * 1e6).round() as u64;
    if micros >= 1_000_000 {
        secs += 1;
        micros -= 1_000_000;
    }
    let mut s = format!("({secs}.{micros:06}) {iface} ");
    // Writing to a String cannot fail.
    let _ = match (frame.kind(), frame.is_extended()) {
        (CanKind::Error, _) => write!(s, "{:08X}#", frame.id() | CAN_ERR_FLAG),
        (_, true) => write!(s, "{:08X}#", frame.id()),
        (_, false) => write!(s, "{:03X}#", frame.id()),
    };
    match frame.kind() {
        CanKind::Remote => {
            s.push('R');
            if !frame.is_empty() {
                let _ = write!(s, "{:X}", frame.len());
            }
        }
        CanKind::Fd { flags } => {
            let _ = write!(s, "#{flags:X}");
        }
        CanKind::Data | CanKind::Error => {}
    }
    for b in frame.data() {
        let _ = write!(s, "{b:02X}");
    }
    s
}

/// A decoder for a whole candump log: yields [`CanFrame`]s, skips comments, counts bad lines
/// (`parse`; `length` for lines over the cap, which are dropped up to the next newline without
/// being buffered; their bytes go to `garbage_bytes`).
#[derive(Clone, Debug, Default)]
pub(crate) struct CandumpCodec {
    discarding: bool,
    counts: FrameCounts,
}

impl CandumpCodec {
    /// A fresh reader.
    pub(crate) fn new() -> CandumpCodec {
        CandumpCodec::default()
    }

    /// The counts since this reader was made.
    pub(crate) fn counts(&self) -> FrameCounts {
        self.counts
    }

    fn line(&mut self, line: &[u8], consumed: usize) -> Option<CanFrame> {
        let result = std::str::from_utf8(line)
            .map_err(|_| CandumpError::NotUtf8)
            .and_then(parse_line);
        match result {
            Ok(Some(frame)) => {
                self.counts.good += 1;
                Some(frame)
            }
            Ok(None) => None,
            Err(e) => {
                if let CandumpError::TooLong { .. } = e {
                    self.counts.length += 1;
                } else {
                    self.counts.parse += 1;
                }
                self.counts.garbage_bytes += consumed as u64;
                None
            }
        }
    }
}

impl super::lines::LineCodec for CandumpCodec {
    type Item = CanFrame;
    const MAX_LINE: usize = MAX_LINE_LEN;

    fn line(&mut self, line: &[u8], consumed: usize) -> Option<CanFrame> {
        CandumpCodec::line(self, line, consumed)
    }

    fn framing(&mut self) -> (&mut bool, &mut FrameCounts) {
        (&mut self.discarding, &mut self.counts)
    }
}

/// Decoding, one item at a time; bad input is counted ([`FrameCounts`]), never an error.
impl CandumpCodec {
    /// The next item from the start of `buf`, which loses the bytes it took; `None` when
    /// `buf` holds no whole frame (what is left is the start of one).
    pub(crate) fn decode(&mut self, buf: &mut BytesMut) -> Option<CanFrame> {
        super::lines::decode(self, buf)
    }

    /// The next item of `buf` at the end of the stream: a frame cut short is counted
    /// (`length`) and dropped, so that `buf` ends empty.
    pub(crate) fn decode_eof(&mut self, buf: &mut BytesMut) -> Option<CanFrame> {
        super::lines::decode_eof(self, buf)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::can::{CANFD_LENGTHS, EFF_MAX, SFF_MAX};
    use proptest::prelude::*;

    #[test]
    fn parses_every_form() {
        let f = parse_line("(1436509052.249713) can0 123#DEADBEEF")
            .unwrap()
            .unwrap();
        assert_eq!(
            (f.id(), f.is_extended(), f.kind()),
            (0x123, false, CanKind::Data)
        );
        assert_eq!(f.data(), &[0xDE, 0xAD, 0xBE, 0xEF]);
        assert!((f.time_s() - 1_436_509_052.249_713).abs() < 1e-6);

        let f = parse_line("(1.000000001) vcan0 1FFFFFFF#0102")
            .unwrap()
            .unwrap();
        assert_eq!((f.id(), f.is_extended()), (0x1FFF_FFFF, true));
        assert!((f.time_s() - 1.000_000_001).abs() < 1e-12);

        let f = parse_line("(1.000000) can0 00000123#").unwrap().unwrap();
        assert_eq!((f.id(), f.is_extended(), f.len()), (0x123, true, 0));

        let f = parse_line("(1.000000) can1 104#R").unwrap().unwrap();
        assert_eq!((f.kind(), f.len()), (CanKind::Remote, 0));
        let f = parse_line("(1.000000) can1 110#R4").unwrap().unwrap();
        assert_eq!((f.kind(), f.len(), f.data()), (CanKind::Remote, 4, &[][..]));

        let f = parse_line("(1.000000) can0 120##500112233445566778899AABB")
            .unwrap()
            .unwrap();
        assert_eq!(f.kind(), CanKind::Fd { flags: 5 });
        assert_eq!(f.len(), 12);
        assert_eq!(f.data()[11], 0xBB);

        let f = parse_line("(1.000000) can0 20000004#000C000000000000")
            .unwrap()
            .unwrap();
        assert_eq!((f.kind(), f.id()), (CanKind::Error, 4));

        let f = parse_line("(1.000000) can0 123#11.22.33 T")
            .unwrap()
            .unwrap();
        assert_eq!(f.data(), &[0x11, 0x22, 0x33]);
        let f = parse_line("(1.000000) can0 123#1122334455667788_E\r")
            .unwrap()
            .unwrap();
        assert_eq!(f.len(), 8);

        assert_eq!(parse_line("# a comment"), Ok(None));
        assert_eq!(parse_line(""), Ok(None));
    }

    #[test]
    fn rejects_malformed_lines() {
        for bad in [
            "(1.00000) can0 123#00",                       // 5 fractional digits
            "(1.000000 can0 123#00",                       // no ')'
            "(1.000000) can0",                             // no frame
            "(1.000000) can0 123#00 X",                    // bad direction
            "(1.000000) can0 123#00 R extra",              // extra field
            "(1.000000) can0 1234#00",                     // 4-digit id
            "(1.000000) can0 800#00",                      // 11-bit overflow
            "(1.000000) can0 12G#00",                      // not hex
            "(1.000000) can0 123#0",                       // odd digits
            "(1.000000) can0 123#112233445566778899",      // 9 bytes classical
            "(1.000000) can0 123##5001122334455667788990", // 10 bytes is not an FD length
            "(1.000000) can0 123##",                       // no flags
            "(1.000000) can0 123#R9",                      // remote DLC 9
            "(1.000000) can0 123#1122_E", // raw DLC on a short frame... is payload ok?
            "(1.000000) can0 123#11223344556677_8",
            "(1.000000) averyveryverylongname 123#00",
            "(-1.000000) can0 123#00",
        ] {
            assert!(parse_line(bad).is_err(), "{bad}");
        }
        let long = format!("(1.000000) can0 123#{}", "0".repeat(300));
        assert!(matches!(
            parse_line(&long),
            Err(CandumpError::TooLong { .. })
        ));
    }

    #[test]
    fn format_is_the_inverse_of_parse() {
        for line in [
            "(1436509052.249713) can0 123#DEADBEEF",
            "(0.000001) can0 1FFFFFFF#0102",
            "(1.000000) can1 104#R",
            "(1.000000) can1 110#R4",
            "(1.500000) can0 120##500112233445566778899AABB",
            "(1.000000) can0 20000004#000C000000000000",
            "(1.000000) can0 7FF#",
        ] {
            let f = parse_line(line).unwrap().unwrap();
            let iface = line.split(' ').nth(1).unwrap();
            assert_eq!(format_candump_line(&f, iface), line);
        }
        let f = CanFrame::new(1, false, &[], 2.999_999_9).unwrap();
        assert_eq!(format_candump_line(&f, "can0"), "(3.000000) can0 001#");
    }

    #[test]
    fn codec_reads_a_log_and_counts_bad_lines() {
        let mut log = b"# comment\n(1.000000) can0 123#00\r\n(x) can0 123#00\n".to_vec();
        log.extend(std::iter::repeat_n(b'(', 1000));
        log.extend_from_slice(b"\n(2.000000) can0 124#01");
        let mut codec = CandumpCodec::new();
        let mut buf = BytesMut::new();
        let mut frames = Vec::new();
        for chunk in log.chunks(7) {
            buf.extend_from_slice(chunk);
            while let Some(f) = codec.decode(&mut buf) {
                frames.push(f);
            }
            assert!(buf.len() <= MAX_LINE_LEN + 7);
        }
        while let Some(f) = codec.decode_eof(&mut buf) {
            frames.push(f);
        }
        assert_eq!(
            frames.iter().map(|f| f.id()).collect::<Vec<_>>(),
            [0x123, 0x124]
        );
        let c = codec.counts();
        assert_eq!(
            (c.good, c.parse, c.length, c.garbage_bytes),
            (2, 1, 1, 16 + 1001)
        );
    }

    fn read_log(parts: &[&[u8]]) -> (Vec<CanFrame>, FrameCounts) {
        let mut codec = CandumpCodec::new();
        let mut buf = BytesMut::new();
        let mut out = Vec::new();
        for part in parts {
            buf.extend_from_slice(part);
            while let Some(f) = codec.decode(&mut buf) {
                out.push(f);
            }
        }
        while let Some(f) = codec.decode_eof(&mut buf) {
            out.push(f);
        }
        assert!(buf.is_empty());
        (out, codec.counts())
    }

    #[test]
    fn split_at_every_boundary_reads_the_same() {
        let log = b"(1.000000) can0 123#00112233
# note
(1.000100) can0 1234ABCD##5DEADBEEF
(2.000000) can0 7FF#R";
        let whole = read_log(&[log]);
        assert_eq!(whole.0.len(), 3);
        for cut in 0..=log.len() {
            assert_eq!(read_log(&[&log[..cut], &log[cut..]]), whole, "cut at {cut}");
        }
    }

    /// A candump line made from its parts, and the frame (and interface) it stands for.
    #[derive(Clone, Debug)]
    struct Built {
        line: String,
        iface: String,
        frame: CanFrame,
    }

    /// What follows the id's `#`, before it is written out.
    #[derive(Clone, Debug)]
    enum Body {
        /// Classical data; a raw DLC `_X` (9–F) where there are 8 bytes and one is given.
        Data(Vec<u8>, Option<u8>),
        /// `R`, or `R` and a length.
        Remote(Option<u8>),
        /// `##`, the flags nibble, a CAN FD length of data.
        Fd(u8, Vec<u8>),
        /// An error frame: the class goes in the id with `CAN_ERR_FLAG`.
        Error(Vec<u8>),
    }

    fn body() -> impl Strategy<Value = Body> {
        let classical = || proptest::collection::vec(any::<u8>(), 0..=CAN_MAX_LEN);
        prop_oneof![
            (classical(), proptest::option::of(9u8..=15)).prop_map(|(d, x)| Body::Data(d, x)),
            proptest::option::of(0u8..=8).prop_map(Body::Remote),
            (
                0u8..=15,
                proptest::sample::select(&CANFD_LENGTHS[..])
                    .prop_flat_map(|n| proptest::collection::vec(any::<u8>(), n)),
            )
                .prop_map(|(flags, d)| Body::Fd(flags, d)),
            classical().prop_map(Body::Error),
        ]
    }

    /// `data` in hex (lower or upper case), with a `.` after byte `i` where `dots[i]`.
    fn hex(data: &[u8], lower: bool, dots: &[bool]) -> String {
        let mut s = String::new();
        for (i, b) in data.iter().enumerate() {
            if i > 0 && dots[i - 1] {
                s.push('.');
            }
            s += &if lower {
                format!("{b:02x}")
            } else {
                format!("{b:02X}")
            };
        }
        s
    }

    prop_compose! {
        /// A valid line in any form [`parse_line`] takes: `candump -l`'s (6-digit time, single
        /// spaces, upper case), 9-digit times, leading zeros, lower-case hex, `.` between bytes,
        /// more blanks between fields, a direction, a line end. Standard and extended ids over
        /// their whole range; data, remote, CAN FD and error frames.
        fn built_line()(
            secs in prop_oneof![0u64..1000, 0u64..10_000_000_000],
            zeros in 0usize..=2,
            nanos in any::<bool>(),
            frac in 0u64..1_000_000_000,
            iface in "[a-zA-Z0-9_.-]{1,15}",
            extended in any::<bool>(),
            id in 0u32..=EFF_MAX,
            body in body(),
            lower in any::<bool>(),
            dots in proptest::collection::vec(any::<bool>(), 63),
            blanks in proptest::collection::vec("[ \t]{0,2}", 4),
            direction in proptest::option::of(proptest::sample::select(&["R", "T", "r", "t"][..])),
            end in proptest::sample::select(&["", "\n", "\r", "\r\n"][..]),
        ) -> Built {
            let frac = if nanos { format!("{frac:09}") } else { format!("{:06}", frac / 1000) };
            let time = format!("{}{secs}.{frac}", "0".repeat(zeros));
            // The time the line says, read as a decimal: what the parser must come close to.
            let time_s: f64 = time.parse().unwrap();
            let id = if extended { id } else { id & SFF_MAX };
            let id_hex = |id: u32, extended: bool| match (extended, lower) {
                (true, true) => format!("{id:08x}"),
                (true, false) => format!("{id:08X}"),
                (false, true) => format!("{id:03x}"),
                (false, false) => format!("{id:03X}"),
            };
            let nibble = |v: u8| if lower { format!("{v:x}") } else { format!("{v:X}") };
            let (frame, written) = match &body {
                Body::Data(d, raw_dlc) => {
                    let mut w = format!("{}#{}", id_hex(id, extended), hex(d, lower, &dots));
                    if let Some(x) = raw_dlc.filter(|_| d.len() == CAN_MAX_LEN) {
                        w += &format!("_{}", nibble(x));
                    }
                    (CanFrame::new(id, extended, d, time_s), w)
                }
                Body::Remote(len) => {
                    let w = format!("{}#R{}", id_hex(id, extended), len.map_or(String::new(), |n| n.to_string()));
                    (CanFrame::new_remote(id, extended, len.unwrap_or(0), time_s), w)
                }
                Body::Fd(flags, d) => {
                    let w = format!("{}##{}{}", id_hex(id, extended), nibble(*flags), hex(d, lower, &dots));
                    (CanFrame::new_fd(id, extended, *flags, d, time_s), w)
                }
                Body::Error(d) => {
                    let class = id & EFF_MAX;
                    let w = format!("{}#{}", id_hex(class | CAN_ERR_FLAG, true), hex(d, lower, &dots));
                    (CanFrame::new_error(class, d, time_s), w)
                }
            };
            let mut line = format!("({time}) {}{iface} {}{written}", blanks[0], blanks[1]);
            if let Some(dir) = direction {
                line += &format!(" {}{dir}", blanks[2]);
            }
            line += &blanks[3];
            line += end;
            Built { line, iface, frame: frame.expect("the parts make a valid frame") }
        }
    }

    proptest! {
        #[test]
        fn garbage_lines_between_frames_lose_nothing(
            frames in proptest::collection::vec((0u32..0x800, proptest::collection::vec(any::<u8>(), 0..=8)), 1..20),
            garbage in proptest::collection::vec(proptest::collection::vec(any::<u8>().prop_filter("no newline", |b| *b != b'\n'), 0..300), 20),
        ) {
            let mut log = Vec::new();
            let mut sent = Vec::new();
            let mut comments = 0;
            for (i, (id, data)) in frames.iter().enumerate() {
                let g = &garbage[i];
                let benign = std::str::from_utf8(g).is_ok_and(|t| matches!(parse_line(t), Ok(None)));
                let frame_like = std::str::from_utf8(g).is_ok_and(|t| matches!(parse_line(t), Ok(Some(_))));
                prop_assume!(!frame_like);
                if benign { comments += 1; }
                log.extend_from_slice(g);
                log.push(b'\n');
                let f = CanFrame::new(*id, false, data, i as f64).unwrap();
                log.extend_from_slice(format_candump_line(&f, "can0").as_bytes());
                log.push(b'\n');
                sent.push(f);
            }
            let (out, counts) = read_log(&[&log]);
            prop_assert_eq!(out, sent);
            prop_assert_eq!(counts.bad(), frames.len() as u64 - comments);
        }

        #[test]
        fn arbitrary_lines_never_panic(line in "\\PC{0,300}") {
            let _ = parse_line(&line);
        }

        /// Near misses of the grammar (about one in 100 000 of them is a frame): no panic.
        /// What a valid line gives is [`built_lines_give_back_their_parts`]'s business.
        #[test]
        fn arbitrary_candump_like_lines_never_panic(line in "\\([0-9.]{0,25}\\) [a-z0-9]{0,17} [0-9A-Fa-f#R._]{0,140}( [RTX])?") {
            let _ = parse_line(&line);
        }

        /// Every valid line, built from its parts in every form the grammar allows, parses to
        /// exactly the frame of those parts; and that frame formats to a line that parses back
        /// to it (the time to the microsecond `format_candump_line` writes).
        #[test]
        fn built_lines_give_back_their_parts(b in built_line()) {
            prop_assert!(b.line.len() <= MAX_LINE_LEN, "the generator made {} bytes", b.line.len());
            let got = match parse_line(&b.line) {
                Ok(Some(f)) => f,
                other => return Err(TestCaseError::fail(format!("{:?} gave {other:?}", b.line))),
            };
            prop_assert_eq!(got.with_time(0.0), b.frame.with_time(0.0), "{:?}", b.line);
            // The time as written, read as a decimal (correctly rounded), against the parser's
            // sum of two parts: within the last bit or two of an f64.
            let tolerance = 2.0 * f64::EPSILON * b.frame.time_s().max(1.0);
            prop_assert!(
                (got.time_s() - b.frame.time_s()).abs() <= tolerance,
                "{:?}: {} s, want {} s", b.line, got.time_s(), b.frame.time_s()
            );
            let formatted = format_candump_line(&got, &b.iface);
            let again = parse_line(&formatted).unwrap().unwrap();
            prop_assert_eq!(again.with_time(0.0), got.with_time(0.0), "{:?}", formatted);
            prop_assert!((again.time_s() - got.time_s()).abs() <= 0.5e-6 + tolerance, "{:?}", formatted);
        }

        #[test]
        fn round_trip(id in 0u32..=0x1FFF_FFFF, extended in any::<bool>(), data in proptest::collection::vec(any::<u8>(), 0..=8), secs in 0u64..2_000_000_000, micros in 0u64..1_000_000) {
            let id = if extended { id } else { id & 0x7FF };
            let t = secs as f64 + micros as f64 * 1e-6;
            let f = CanFrame::new(id, extended, &data, t).unwrap();
            let line = format_candump_line(&f, "can0");
            prop_assert!(line.starts_with(&format!("({secs}.{micros:06}) ")), "{}", line);
            let g = parse_line(&line).unwrap().unwrap();
            prop_assert_eq!(g.data(), f.data());
            prop_assert_eq!((g.id(), g.is_extended()), (id, extended));
        }

        #[test]
        fn arbitrary_bytes_through_the_codec_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..1500)) {
            let mut codec = CandumpCodec::new();
            let mut buf = BytesMut::from(&bytes[..]);
            while codec.decode_eof(&mut buf).is_some() {}
            prop_assert!(buf.is_empty());
        }
    }
}
