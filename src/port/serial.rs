//! A serial port as the daemon's readers and writers hold it.

use std::os::fd::{AsRawFd, BorrowedFd};

/// Sets `O_NONBLOCK` on the port's descriptor. serialport opens the port non-blocking (so that
/// the open cannot wait for a carrier) and clears the flag once it has configured it, and
/// `open_native` hands over serialport's port as it is. mio-serial sets the flag again (its
/// `TryFrom<TTYPort>`), but only on the way to tokio-serial's stream, which registers the
/// descriptor with the reactor for good: what the serial source's pace and the NMEA writer do
/// without. So it is set here, as mio-serial does it.
pub(crate) fn set_nonblocking(port: &impl AsRawFd) -> std::io::Result<()> {
    use nix::fcntl::{FcntlArg, OFlag, fcntl};
    // SAFETY: the port owns the descriptor and is alive for the call.
    let fd = unsafe { BorrowedFd::borrow_raw(port.as_raw_fd()) };
    let flags = OFlag::from_bits_retain(fcntl(fd, FcntlArg::F_GETFL)?);
    fcntl(fd, FcntlArg::F_SETFL(flags | OFlag::O_NONBLOCK))?;
    Ok(())
}
