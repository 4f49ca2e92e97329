//! The devices' descriptors as every part of the daemon holds them: the sources read them
//! (`crate::source`), the `[nmea]` writer writes a serial port, and `gyrolat probe` listens to
//! a CAN bus. Nothing here knows of the daemon: a descriptor in, bytes or frames out.

pub(crate) mod can;
pub(crate) mod fd;
pub(crate) mod serial;
