//! A client's socket, registered for reading only.
//!
//! Tokio's `UnixStream` asks epoll for both directions, edge-triggered: each time a client reads
//! what was sent to it, its socket turns writable again and the daemon is woken for nothing. A
//! sample reader at 5 kHz makes that a wake-up per line (docs/BENCHMARKS.md). Here the socket
//! is registered for reading; a write goes straight to the socket, and only one that finds the
//! socket's buffer full waits for room, on a registration of its own (a `dup` of the socket,
//! asked for writability) made for that wait and dropped after it.

use std::io::{self, Read, Write};
use std::os::unix::net::UnixStream;
use std::pin::Pin;
use std::task::{Context, Poll, ready};
use tokio::io::unix::AsyncFd;
use tokio::io::{AsyncRead, Interest, ReadBuf};

/// A client's socket.
pub(crate) struct ClientSocket(AsyncFd<UnixStream>);

impl ClientSocket {
    /// Takes over a connected (non-blocking) socket from tokio.
    pub(crate) fn new(stream: tokio::net::UnixStream) -> io::Result<ClientSocket> {
        let stream = stream.into_std()?;
        // SAFETY: the `AsyncFd` owns the stream, whose descriptor stays open and the same until
        // it is dropped with it.
        let fd = unsafe { AsyncFd::register_with_interest(stream, Interest::READABLE) }?;
        Ok(ClientSocket(fd))
    }

    /// The reading side, for a codec.
    pub(crate) fn reader(&self) -> Reading<'_> {
        Reading(&self.0)
    }

    /// Writes all of `bytes`, waiting for room when the socket's buffer is full. Cancel-safe
    /// only in that a cancelled write leaves a line cut short: the caller drops the client then.
    pub(crate) async fn write_all(&self, mut bytes: &[u8]) -> io::Result<()> {
        while !bytes.is_empty() {
            let mut socket = self.0.get_ref();
            match socket.write(bytes) {
                Ok(0) => return Err(io::ErrorKind::WriteZero.into()),
                Ok(n) => bytes = &bytes[n..],
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => self.room().await?,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }

    /// Waits until the socket will take more: epoll reports a socket that is writable when it
    /// is registered, so room made since the failed write is not missed.
    async fn room(&self) -> io::Result<()> {
        let dup = self.0.get_ref().try_clone()?;
        // SAFETY: as in `new`: the registration owns the duplicate it watches.
        let dup = unsafe { AsyncFd::register_with_interest(dup, Interest::WRITABLE) }?;
        dup.writable().await?.retain_ready();
        Ok(())
    }
}

/// [`ClientSocket`]'s reading side.
pub(crate) struct Reading<'a>(&'a AsyncFd<UnixStream>);

impl AsyncRead for Reading<'_> {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        loop {
            let mut guard = ready!(self.0.poll_read_ready(cx))?;
            let unfilled = buf.initialize_unfilled();
            match guard.try_io(|fd| {
                let mut socket = fd.get_ref();
                socket.read(unfilled)
            }) {
                Ok(Ok(n)) => {
                    buf.advance(n);
                    return Poll::Ready(Ok(()));
                }
                Ok(Err(e)) => return Poll::Ready(Err(e)),
                Err(_would_block) => continue,
            }
        }
    }
}
