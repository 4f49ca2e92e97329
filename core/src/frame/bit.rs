//! The KVH 1750/1775's built-in-test report, which a device's health carries
//! ([`super::health`]): its two messages, their headers and lengths, and the report's results.
//! The KVH decoder reads and writes them (`kvh/wire.rs`, `kvh/encode.rs`).

/// Extended BIT (`?bit`) header.
pub(crate) const HEADER_BIT: [u8; 4] = [0xFE, 0x81, 0x00, 0xAA];
/// Extended BIT 2 (`?bit,2`) header.
pub(crate) const HEADER_BIT2: [u8; 4] = [0xFE, 0x81, 0x00, 0xAB];
/// Extended BIT length, bytes (4 header + 6 results + 1 checksum).
pub(crate) const LEN_BIT: usize = 11;
/// Extended BIT 2 length, bytes (4 header + 8 results + 1 checksum).
pub(crate) const LEN_BIT2: usize = 13;
/// A BIT result byte with every test passed (bit 7 is always 0).
pub(crate) const BIT_ALL_PASS: u8 = 0x7F;

/// The two extended BIT messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BitMessage {
    /// `?bit`, header `FE 81 00 AA`, 6 result bytes.
    Bit,
    /// `?bit,2`, header `FE 81 00 AB`, 8 result bytes (adds magnetometer and board tests).
    Bit2,
}

impl BitMessage {
    /// The 4-byte header.
    pub(crate) fn header(self) -> [u8; 4] {
        match self {
            BitMessage::Bit => HEADER_BIT,
            BitMessage::Bit2 => HEADER_BIT2,
        }
    }

    /// The whole message's length, bytes.
    pub(crate) fn frame_len(self) -> usize {
        match self {
            BitMessage::Bit => LEN_BIT,
            BitMessage::Bit2 => LEN_BIT2,
        }
    }

    /// Result bytes between header and checksum: 6 or 8.
    pub(crate) fn result_len(self) -> usize {
        self.frame_len() - 5
    }
}

/// A built-in-test report. The KVH 1750/1775 sends one at power-on and on request (`?bit`,
/// `?bit,2`): a bit per test, 1 = pass (KVH 1775 technical manual 56-0298 rev. B, §5.3,
/// tables 5-11 to 5-20).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BitReport {
    /// Every test passed: each result byte has bits 0–6 set (`0x7F`; bit 7 is always 0 so that
    /// no byte can look like a header).
    pub ok: bool,
    /// Which BIT message this was.
    pub message: BitMessage,
    /// The result bytes, zero-padded to 8.
    results: [u8; 8],
}

impl BitReport {
    /// A report from the test-result bytes (at most 8 are kept).
    pub(crate) fn new(message: BitMessage, results: &[u8]) -> BitReport {
        let mut r = [0u8; 8];
        let n = results.len().min(8).min(message.result_len());
        r[..n].copy_from_slice(&results[..n]);
        BitReport {
            ok: r[..message.result_len()]
                .iter()
                .all(|&b| b & BIT_ALL_PASS == BIT_ALL_PASS),
            message,
            results: r,
        }
    }

    /// The test-result bytes as sent (6 for `?bit`, 8 for `?bit,2`), without header and checksum.
    pub(crate) fn results(&self) -> &[u8] {
        &self.results[..self.message.result_len()]
    }

    /// The numbers of the tests that failed, as the manual numbers them (byte × 8 + bit).
    pub fn failed_tests(&self) -> impl Iterator<Item = usize> + '_ {
        self.results().iter().enumerate().flat_map(|(i, &byte)| {
            (0..7)
                .filter(move |bit| byte & (1 << bit) == 0)
                .map(move |bit| i * 8 + bit)
        })
    }
}
