//! The CRC-32/MPEG-2 that both binary serial protocols use (KVH and STIM300; protocols.md).

/// The CRC-32/MPEG-2 used by both KVH and STIM300 (protocols.md): poly `0x04C11DB7`, init
/// `0xFFFFFFFF`, no reflection, no xor-out. From the `crc` crate, with its 16-lane ("slice-by-16")
/// table: 16 KiB, computed at compile time, and several times faster than the one-lane table on
/// 32-byte frames. A `const`, not a `static`, on purpose: the crate reads the algorithm's
/// parameters at run time, and only a `const` lets the compiler fold them away in every crate
/// that inlines a decoder (measured: docs/BENCHMARKS.md).
pub const CRC32_MPEG2: crc::Crc<u32, crc::Table<16>> =
    crc::Crc::<u32, crc::Table<16>>::new(&crc::CRC_32_MPEG_2);

/// CRC-32/MPEG-2 of `bytes` (see [`CRC32_MPEG2`]).
#[inline]
pub fn crc32_mpeg2(bytes: &[u8]) -> u32 {
    CRC32_MPEG2.checksum(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The check value of CRC-32/MPEG-2 (protocols.md, and the CRC catalogue): if the crate's
    /// parameters or our table choice were wrong, every device frame would fail.
    #[test]
    fn crc32_mpeg2_check_value() {
        assert_eq!(crc32_mpeg2(b"123456789"), 0x0376_E6E7);
        // The one-lane table of the same algorithm agrees (the 16-lane table is only faster).
        let one_lane = crc::Crc::<u32>::new(&crc::CRC_32_MPEG_2);
        let data: Vec<u8> = (0..=255u8).cycle().take(1000).collect();
        for len in 0..data.len() {
            assert_eq!(crc32_mpeg2(&data[..len]), one_lane.checksum(&data[..len]));
        }
    }
}
