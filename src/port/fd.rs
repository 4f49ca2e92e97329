//! A non-blocking descriptor, waited on and read without the reactor holding it.

use std::os::fd::RawFd;

/// Waits until `fd` (non-blocking, open for as long as this waits: the caller owns it) has
/// something to read, registered with the reactor for the wait only.
pub(crate) async fn readable(fd: RawFd) -> std::io::Result<()> {
    /// The descriptor, borrowed: the registration must not close it.
    struct Borrowed(RawFd);
    impl std::os::fd::AsRawFd for Borrowed {
        fn as_raw_fd(&self) -> RawFd {
            self.0
        }
    }
    // SAFETY: the caller owns `fd` and keeps it open while this runs, and the registration is
    // dropped before this returns.
    let registered = unsafe {
        tokio::io::unix::AsyncFd::register_with_interest(
            Borrowed(fd),
            tokio::io::Interest::READABLE,
        )
    }?;
    registered.readable().await.map(drop)
}

/// Reads once from `fd` into `buf`'s spare room, at most `max` bytes (room is made first),
/// without zeroing the room first: the bytes read are the only ones `buf` gains.
pub(crate) fn read_into(
    fd: RawFd,
    buf: &mut bytes::BytesMut,
    max: usize,
) -> std::io::Result<usize> {
    buf.reserve(max);
    let spare = &mut buf.spare_capacity_mut()[..max];
    // SAFETY: `spare` is `max` writable bytes that `buf` owns; read(2) writes at most that many
    // and says how many it wrote, and only those are taken into `buf` below.
    let n = unsafe { nix::libc::read(fd, spare.as_mut_ptr().cast(), spare.len()) };
    if n < 0 {
        return Err(std::io::Error::last_os_error());
    }
    let n = n as usize;
    // SAFETY: read(2) initialised the first `n` bytes of the spare room.
    unsafe { buf.set_len(buf.len() + n) };
    Ok(n)
}
