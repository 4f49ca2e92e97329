//! A CAN or CAN FD frame with its receive time: the pure type the DBC decoder and the candump
//! reader share. No socketcan types here; the CAN source converts at the edge.

/// Largest standard (11-bit) identifier.
pub(crate) const SFF_MAX: u32 = 0x7FF;
/// Largest extended (29-bit) identifier.
pub(crate) const EFF_MAX: u32 = 0x1FFF_FFFF;
/// Payload of a classical CAN frame, bytes.
pub(crate) const CAN_MAX_LEN: usize = 8;
/// Payload of a CAN FD frame, bytes.
pub(crate) const CANFD_MAX_LEN: usize = 64;
/// The payload lengths a CAN FD frame can have (DLC 0–15, ISO 11898-1:2015).
pub(crate) const CANFD_LENGTHS: [usize; 16] =
    [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];

/// What kind of frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CanKind {
    /// A classical data frame, 0–8 bytes.
    Data,
    /// A remote (RTR) frame: no payload, only a length code (0–8).
    Remote,
    /// A CAN FD frame with its flags nibble (BRS = 1, ESI = 2, FDF = 4, as in `canfd_frame`).
    Fd {
        /// The flags, 0–15.
        flags: u8,
    },
    /// A Linux error frame: the id is the error class (without `CAN_ERR_FLAG`), the payload the
    /// error details.
    Error,
}

/// Why a frame cannot be made.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CanFrameError {
    /// An identifier too big for its format.
    #[error("identifier {id:#x} does not fit a {} id", if *extended { "29-bit" } else { "11-bit" })]
    Id {
        /// The id.
        id: u32,
        /// Extended format.
        extended: bool,
    },
    /// A payload too long for the frame kind, or not a CAN FD length.
    #[error("a payload of {len} bytes is not valid for this frame kind")]
    Length {
        /// Bytes given.
        len: usize,
    },
    /// FD flags over 4 bits.
    #[error("CAN FD flags {0:#x} do not fit a nibble")]
    Flags(u8),
}

/// A CAN frame and the time it was received. Fields are private so that every frame is a valid
/// one: the constructors check the id range and the payload length.
///
/// ```text
/// id (11 or 29 bit) | extended? | kind (data, remote, FD + flags, error) | len | data[0..len] | time_s
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CanFrame {
    id: u32,
    extended: bool,
    kind: CanKind,
    len: u8,
    data: [u8; CANFD_MAX_LEN],
    time_s: f64,
}

fn check_id(id: u32, extended: bool) -> Result<(), CanFrameError> {
    if id > if extended { EFF_MAX } else { SFF_MAX } {
        return Err(CanFrameError::Id { id, extended });
    }
    Ok(())
}

impl CanFrame {
    fn make(
        id: u32,
        extended: bool,
        kind: CanKind,
        data: &[u8],
        time_s: f64,
    ) -> Result<CanFrame, CanFrameError> {
        let mut buf = [0u8; CANFD_MAX_LEN];
        buf[..data.len()].copy_from_slice(data);
        Ok(CanFrame {
            id,
            extended,
            kind,
            len: data.len() as u8,
            data: buf,
            time_s,
        })
    }

    /// A classical data frame of 0–8 bytes.
    pub fn new(
        id: u32,
        extended: bool,
        data: &[u8],
        time_s: f64,
    ) -> Result<CanFrame, CanFrameError> {
        check_id(id, extended)?;
        if data.len() > CAN_MAX_LEN {
            return Err(CanFrameError::Length { len: data.len() });
        }
        Self::make(id, extended, CanKind::Data, data, time_s)
    }

    /// A CAN FD frame; `data.len()` must be one of `CANFD_LENGTHS`.
    pub fn new_fd(
        id: u32,
        extended: bool,
        flags: u8,
        data: &[u8],
        time_s: f64,
    ) -> Result<CanFrame, CanFrameError> {
        check_id(id, extended)?;
        if flags > 0x0F {
            return Err(CanFrameError::Flags(flags));
        }
        if !CANFD_LENGTHS.contains(&data.len()) {
            return Err(CanFrameError::Length { len: data.len() });
        }
        Self::make(id, extended, CanKind::Fd { flags }, data, time_s)
    }

    /// A remote frame asking for `len` (0–8) bytes.
    pub fn new_remote(
        id: u32,
        extended: bool,
        len: u8,
        time_s: f64,
    ) -> Result<CanFrame, CanFrameError> {
        check_id(id, extended)?;
        if usize::from(len) > CAN_MAX_LEN {
            return Err(CanFrameError::Length { len: len.into() });
        }
        let mut f = Self::make(id, extended, CanKind::Remote, &[], time_s)?;
        f.len = len;
        Ok(f)
    }

    /// A Linux error frame: error `class` (29 bits) and up to 8 detail bytes.
    pub fn new_error(class: u32, data: &[u8], time_s: f64) -> Result<CanFrame, CanFrameError> {
        check_id(class, true)?;
        if data.len() > CAN_MAX_LEN {
            return Err(CanFrameError::Length { len: data.len() });
        }
        Self::make(class, true, CanKind::Error, data, time_s)
    }

    /// The identifier (11 or 29 bits; the error class for an error frame).
    pub fn id(&self) -> u32 {
        self.id
    }

    /// Extended (29-bit) identifier format.
    pub fn is_extended(&self) -> bool {
        self.extended
    }

    /// The frame kind.
    pub fn kind(&self) -> CanKind {
        self.kind
    }

    /// The payload (empty for a remote frame).
    pub fn data(&self) -> &[u8] {
        match self.kind {
            CanKind::Remote => &[],
            _ => &self.data[..usize::from(self.len)],
        }
    }

    /// The length code: payload bytes, or for a remote frame the length it asks for.
    pub(crate) fn len(&self) -> usize {
        usize::from(self.len)
    }

    /// True when [`CanFrame::len`] is 0.
    pub(crate) fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Receive time, s (any origin; candump logs use the Unix epoch).
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// The same frame with another receive time.
    pub fn with_time(mut self, time_s: f64) -> CanFrame {
        self.time_s = time_s;
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constructors_reject_invalid_frames() {
        assert!(CanFrame::new(0x7FF, false, &[1; 8], 0.0).is_ok());
        assert!(CanFrame::new(0x800, false, &[], 0.0).is_err());
        assert!(CanFrame::new(0x1FFF_FFFF, true, &[], 0.0).is_ok());
        assert!(CanFrame::new(0x2000_0000, true, &[], 0.0).is_err());
        assert!(CanFrame::new(1, false, &[0; 9], 0.0).is_err());
        assert!(CanFrame::new_fd(1, false, 5, &[0; 12], 0.0).is_ok());
        assert!(CanFrame::new_fd(1, false, 5, &[0; 13], 0.0).is_err());
        assert!(CanFrame::new_fd(1, false, 0x10, &[0; 12], 0.0).is_err());
        let r = CanFrame::new_remote(1, false, 4, 0.0).unwrap();
        assert_eq!((r.len(), r.data()), (4, &[][..]));
        assert!(CanFrame::new_remote(1, false, 9, 0.0).is_err());
        let f = CanFrame::new(0x123, false, &[0xDE, 0xAD], 1.5).unwrap();
        assert_eq!(
            (f.id(), f.is_extended(), f.data(), f.time_s()),
            (0x123, false, &[0xDE, 0xAD][..], 1.5)
        );
        assert_eq!(f.with_time(2.0).time_s(), 2.0);
    }
}
