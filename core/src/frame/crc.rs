//! The CRC-32/MPEG-2 that both binary serial protocols use (KVH and STIM300; PROTOCOLS.md, "CRC-32/MPEG-2").

/// The CRC-32/MPEG-2 used by both KVH and STIM300 (PROTOCOLS.md): poly `0x04C11DB7`, init
/// `0xFFFFFFFF`, no reflection, no xor-out. From the `crc` crate, with its 16-lane ("slice-by-16")
/// table: 16 KiB, computed at compile time, and several times faster than the one-lane table on
/// 32-byte frames. A `const`, not a `static`, on purpose: the crate reads the algorithm's
/// parameters at run time, and only a `const` lets the compiler fold them away in every crate
/// that inlines a decoder (measured: docs/BENCHMARKS.md).
pub(super) const CRC32_MPEG2: crc::Crc<u32, crc::Table<16>> =
    crc::Crc::<u32, crc::Table<16>>::new(&crc::CRC_32_MPEG_2);

/// CRC-32/MPEG-2 of exactly 32 bytes (a KVH Format A frame's covered bytes), from the crate's
/// own 16-lane table: the crate's loop for any length, unrolled for this one, with no bounds
/// to check. Tested equal to [`crc32_mpeg2`] for every byte value at every place.
#[inline(always)]
pub(crate) fn crc32_mpeg2_32(bytes: &[u8; 32]) -> u32 {
    let t = CRC32_MPEG2.table();
    let mut crc: u32 = 0xFFFF_FFFF;
    for half in [&bytes[..16], &bytes[16..]] {
        let b: &[u8; 16] = half.try_into().expect("16 bytes");
        let x = crc ^ u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
        crc = t[15][(x >> 24) as usize]
            ^ t[14][(x >> 16 & 0xFF) as usize]
            ^ t[13][(x >> 8 & 0xFF) as usize]
            ^ t[12][(x & 0xFF) as usize]
            ^ t[11][b[4] as usize]
            ^ t[10][b[5] as usize]
            ^ t[9][b[6] as usize]
            ^ t[8][b[7] as usize]
            ^ t[7][b[8] as usize]
            ^ t[6][b[9] as usize]
            ^ t[5][b[10] as usize]
            ^ t[4][b[11] as usize]
            ^ t[3][b[12] as usize]
            ^ t[2][b[13] as usize]
            ^ t[1][b[14] as usize]
            ^ t[0][b[15] as usize];
    }
    crc
}

/// CRC-32/MPEG-2 of `bytes` (see [`CRC32_MPEG2`]): the tests' reference for the unrolled one.
#[cfg(test)]
pub(crate) fn crc32_mpeg2(bytes: &[u8]) -> u32 {
    CRC32_MPEG2.checksum(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The check value of CRC-32/MPEG-2 (PROTOCOLS.md, and the CRC catalogue): if the crate's
    /// parameters or our table choice were wrong, every device frame would fail.
    #[test]
    fn the_unrolled_32_byte_crc_is_the_crates() {
        let mut bytes = [0u8; 32];
        for at in 0..32 {
            for v in 0..=255u8 {
                bytes[at] = v;
                assert_eq!(crc32_mpeg2_32(&bytes), crc32_mpeg2(&bytes), "{at} {v}");
            }
            bytes[at] = (at as u8).wrapping_mul(37);
        }
    }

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
