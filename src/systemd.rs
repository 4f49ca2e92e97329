//! What the daemon says to systemd and takes from it: the notification protocol (sd_notify:
//! `READY=1`, `STATUS=`, `WATCHDOG=1`, `RELOADING=1`, `STOPPING=1`; nothing when
//! `NOTIFY_SOCKET` is not set) and the listening socket of socket activation.

use sd_notify::NotifyState;
use std::io;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use tokio::net::UnixListener;

/// Sends notifications to the service manager, if there is one.
#[derive(Clone, Debug)]
pub(crate) struct Notifier {
    watchdog: Option<Duration>,
}

impl Notifier {
    /// Reads `NOTIFY_SOCKET` and `WATCHDOG_USEC`/`WATCHDOG_PID` from the environment.
    pub(crate) fn from_env() -> Self {
        Notifier {
            watchdog: sd_notify::watchdog_enabled(),
        }
    }

    /// How often to send `WATCHDOG=1`: half of `WatchdogSec`, as sd_watchdog_enabled(3) advises
    /// (at most a day, so that an absurd `WATCHDOG_USEC` is still a period a timer can hold).
    pub(crate) fn watchdog_interval(&self) -> Option<Duration> {
        self.watchdog
            .map(|d| (d / 2).min(Duration::from_secs(86_400)))
            .filter(|d| !d.is_zero())
    }

    fn send(&self, states: &[NotifyState]) {
        if let Err(e) = sd_notify::notify(states) {
            tracing::debug!("sd_notify: {e}");
        }
    }

    /// `READY=1` with a status line.
    pub(crate) fn ready(&self, status: &str) {
        self.send(&[NotifyState::Ready, NotifyState::Status(status)]);
    }

    /// `STATUS=…`.
    pub(crate) fn status(&self, status: &str) {
        self.send(&[NotifyState::Status(status)]);
    }

    /// `WATCHDOG=1`.
    pub(crate) fn watchdog(&self) {
        self.send(&[NotifyState::Watchdog]);
    }

    /// `RELOADING=1` with the monotonic time systemd asks for.
    pub(crate) fn reloading(&self) {
        match NotifyState::monotonic_usec_now() {
            Ok(now) => self.send(&[NotifyState::Reloading, now]),
            Err(_) => self.send(&[NotifyState::Reloading]),
        }
    }

    /// `STOPPING=1`.
    pub(crate) fn stopping(&self) {
        self.send(&[NotifyState::Stopping]);
    }
}

/// Whether [`listener`] has taken the descriptor systemd passed.
static TAKEN: AtomicBool = AtomicBool::new(false);

/// The listening socket systemd passed (socket activation, `LISTEN_FDS`/`LISTEN_PID`), if any;
/// inside the runtime. The descriptor is taken once: a second call is an error, never a second
/// owner of it.
pub fn listener() -> io::Result<Option<UnixListener>> {
    let Some(fd) = sd_notify::listen_fds()?.next() else {
        return Ok(None);
    };
    if TAKEN.swap(true, Ordering::SeqCst) {
        return Err(io::Error::new(
            io::ErrorKind::AlreadyExists,
            "the socket systemd passed is taken already",
        ));
    }
    use std::os::fd::FromRawFd;
    // SAFETY: systemd hands this process the descriptors from 3 on, and nothing else in the
    // process owns fd 3 (listen_fds checked LISTEN_PID is ours); `TAKEN` makes this the only
    // time it is taken.
    let socket = unsafe { socket2::Socket::from_raw_fd(fd) };
    if socket.domain()? != socket2::Domain::UNIX || socket.r#type()? != socket2::Type::STREAM {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            "the socket systemd passed is not a Unix stream socket",
        ));
    }
    socket.set_nonblocking(true)?;
    UnixListener::from_std(socket.into()).map(Some)
}
