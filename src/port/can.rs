//! A raw SocketCAN socket: one frame read with the kernel's drop count, its bytes as the core's
//! frame, its pending error; and a bus listened to for a while (`gyrolat probe --dbc`).

use crate::frame::can::CanFrame;
// linux/can.h as libc has it: `CAN_MTU` and `CANFD_MTU`, the sizes of `struct can_frame` and
// `struct canfd_frame` (what one `recvmsg` returns, bytes), and the `can_id` flags and masks.
use nix::libc::{
    CAN_EFF_FLAG, CAN_EFF_MASK, CAN_ERR_FLAG, CAN_ERR_MASK, CAN_MTU, CAN_RTR_FLAG, CAN_SFF_MASK,
    CANFD_MTU,
};
use nix::sys::socket::{ControlMessageOwned, MsgFlags, recvmsg};
use socketcan::Socket;
use std::io::{ErrorKind, IoSliceMut};
use std::os::fd::{AsFd, AsRawFd};

/// Takes the socket's pending error (`SO_ERROR`): `ENODEV` once its interface was removed,
/// `ENETDOWN` once it went down. `getsockopt` failing counts as an error too.
pub(crate) fn take_error(socket: &socketcan::CanFdSocket) -> Option<std::io::Error> {
    let fd = socket.as_fd();
    socket2::SockRef::from(&fd)
        .take_error()
        .unwrap_or_else(Some)
}

/// The pure core's frame of the `bytes` one read returned (a `can_frame` or a `canfd_frame`,
/// native endian), stamped with `time_s`; `None` for what no frame can be made of.
pub(crate) fn parse(bytes: &[u8], time_s: f64) -> Option<CanFrame> {
    let head: [u8; 4] = bytes.get(..4)?.try_into().ok()?;
    let can_id = u32::from_ne_bytes(head);
    let (len, flags) = (usize::from(*bytes.get(4)?), *bytes.get(5)?);
    let extended = can_id & CAN_EFF_FLAG != 0;
    let id = if extended {
        can_id & CAN_EFF_MASK
    } else {
        can_id & CAN_SFF_MASK
    };
    let data = bytes.get(8..)?;
    match bytes.len() {
        CAN_MTU if can_id & CAN_ERR_FLAG != 0 => {
            CanFrame::new_error(can_id & CAN_ERR_MASK, data, time_s).ok()
        }
        CAN_MTU if can_id & CAN_RTR_FLAG != 0 => {
            CanFrame::new_remote(id, extended, u8::try_from(len).ok()?, time_s).ok()
        }
        CAN_MTU => CanFrame::new(id, extended, data.get(..len)?, time_s).ok(),
        CANFD_MTU => CanFrame::new_fd(id, extended, flags, data.get(..len)?, time_s).ok(),
        _ => None,
    }
}

/// One frame from the socket, without blocking: its bytes into `buf`, and the socket's drop
/// count since it was made if the kernel attached it (only once it is not 0).
pub(crate) fn recv(
    fd: std::os::fd::RawFd,
    buf: &mut [u8; CANFD_MTU],
) -> std::io::Result<(usize, Option<u32>)> {
    let mut iov = [IoSliceMut::new(buf)];
    let mut cmsg = nix::cmsg_space!(u32);
    let msg = recvmsg::<()>(fd, &mut iov, Some(&mut cmsg), MsgFlags::MSG_DONTWAIT)
        .map_err(std::io::Error::from)?;
    let drops = msg.cmsgs().ok().and_then(|mut c| {
        c.find_map(|m| match m {
            ControlMessageOwned::RxqOvfl(n) => Some(n),
            _ => None,
        })
    });
    Ok((msg.bytes, drops))
}

/// Every frame `interface` hears for `seconds`, each stamped with the seconds since the
/// listening began (`gyrolat probe --dbc`): the same socket and parsing as a session's, blocking,
/// without the reopening. Error frames and remote frames are kept; `Err` if the interface cannot
/// be opened or read.
pub(crate) fn listen(interface: &str, seconds: f64) -> std::io::Result<Vec<CanFrame>> {
    use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
    let socket = socketcan::CanFdSocket::open(interface)?;
    socket.set_nonblocking(true)?;
    let start = std::time::Instant::now();
    let mut frames = Vec::new();
    let mut buf = [0u8; CANFD_MTU];
    while start.elapsed().as_secs_f64() < seconds {
        match recv(socket.as_raw_fd(), &mut buf) {
            Ok((n, _)) => frames.extend(parse(&buf[..n], start.elapsed().as_secs_f64())),
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                let mut fds = [PollFd::new(socket.as_fd(), PollFlags::POLLIN)];
                match poll(&mut fds, PollTimeout::from(50u16)) {
                    Ok(_) | Err(nix::errno::Errno::EINTR) => {}
                    Err(e) => return Err(e.into()),
                }
            }
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
        if let Some(e) = take_error(&socket).filter(|e| e.kind() != ErrorKind::NetworkDown) {
            return Err(e);
        }
    }
    Ok(frames)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::can::CanKind;

    /// A `can_frame` or `canfd_frame` as the kernel lays it out.
    fn raw(can_id: u32, len: u8, flags: u8, data: &[u8], mtu: usize) -> Vec<u8> {
        let mut b = vec![0u8; mtu];
        b[..4].copy_from_slice(&can_id.to_ne_bytes());
        b[4] = len;
        b[5] = flags;
        b[8..8 + data.len()].copy_from_slice(data);
        b
    }

    #[test]
    fn frames_parse_as_the_kernel_lays_them_out() {
        let f = parse(&raw(0x180, 3, 0, &[1, 2, 3], CAN_MTU), 1.5).unwrap();
        assert_eq!(
            (f.id(), f.is_extended(), f.data()),
            (0x180, false, &[1u8, 2, 3][..])
        );
        assert_eq!(f.kind(), CanKind::Data);
        let f = parse(
            &raw(0x1234_5678 | CAN_EFF_FLAG, 2, 0, &[9, 8], CAN_MTU),
            0.0,
        )
        .unwrap();
        assert_eq!((f.id(), f.is_extended()), (0x1234_5678, true));
        let f = parse(&raw(0x181 | CAN_RTR_FLAG, 4, 0, &[], CAN_MTU), 0.0).unwrap();
        assert_eq!(f.kind(), CanKind::Remote);
        let f = parse(&raw(0x04 | CAN_ERR_FLAG, 8, 0, &[0; 8], CAN_MTU), 0.0).unwrap();
        assert_eq!((f.kind(), f.id()), (CanKind::Error, 0x04));
        let data: Vec<u8> = (0..16).collect();
        let f = parse(&raw(0x180, 16, 0x05, &data, CANFD_MTU), 0.0).unwrap();
        assert_eq!(f.kind(), CanKind::Fd { flags: 0x05 });
        assert_eq!(f.data(), &data[..]);
        // Not a frame: a short read, a length past the payload.
        assert_eq!(parse(&[0; 10], 0.0), None);
        assert_eq!(parse(&raw(0x180, 12, 0, &[], CAN_MTU), 0.0), None);
    }
}
