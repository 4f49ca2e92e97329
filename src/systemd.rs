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
    /// In a unit test: what would be sent, one line a state, with when, instead of sending it.
    #[cfg(test)]
    heard: Option<Heard>,
}

/// What a test's [`Notifier`] was told.
#[cfg(test)]
pub(crate) type Heard = std::sync::Arc<std::sync::Mutex<Vec<(std::time::Instant, String)>>>;

impl Notifier {
    /// Reads `NOTIFY_SOCKET` and `WATCHDOG_USEC`/`WATCHDOG_PID` from the environment.
    pub(crate) fn from_env() -> Self {
        Notifier {
            watchdog: sd_notify::watchdog_enabled(),
            #[cfg(test)]
            heard: None,
        }
    }

    /// A notifier that keeps what it is told, as a service manager with `WatchdogSec=watchdog`
    /// would hear it.
    #[cfg(test)]
    pub(crate) fn heard(watchdog: Duration) -> (Self, Heard) {
        let heard = Heard::default();
        let n = Notifier {
            watchdog: Some(watchdog),
            heard: Some(heard.clone()),
        };
        (n, heard)
    }

    /// How often to send `WATCHDOG=1`: half of `WatchdogSec`, as sd_watchdog_enabled(3) advises
    /// (at most a day, so that an absurd `WATCHDOG_USEC` is still a period a timer can hold).
    pub(crate) fn watchdog_interval(&self) -> Option<Duration> {
        self.watchdog
            .map(|d| (d / 2).min(Duration::from_secs(86_400)))
            .filter(|d| !d.is_zero())
    }

    fn send(&self, states: &[NotifyState]) {
        #[cfg(test)]
        if let Some(heard) = &self.heard {
            let now = std::time::Instant::now();
            let mut heard = heard.lock().unwrap_or_else(|e| e.into_inner());
            heard.extend(states.iter().map(|s| (now, s.to_string())));
            return;
        }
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

/// The character-device groups (their `/proc/devices` names) the unit's `DeviceAllow=` lets the
/// daemon open: PC and USB-adapter serial ports, ptys, and the UARTs of the SoCs in vehicle
/// computers (as each kernel driver names its devices: `ttyAMA` Raspberry Pi and other PL011,
/// `ttyTHS` NVIDIA Jetson, `ttymxc` and `ttyLP` NXP i.MX, `ttySAC` Samsung Exynos, `ttyMSM`
/// Qualcomm, `ttyPS` Xilinx Zynq). A test holds it equal to `systemd/gyrolatd.service`.
pub(crate) const ALLOWED_DEVICE_GROUPS: [&str; 12] = [
    "ttyS", "ttyUSB", "ttyACM", "ttyAMA", "ttyXRUSB", "pts", "ttyTHS", "ttymxc", "ttyLP", "ttySAC",
    "ttyMSM", "ttyPS",
];

/// Under systemd (`INVOCATION_ID` set), when `device` is a character device of a group the
/// unit does not allow: the warning to log, with the drop-in that would allow it. The sandbox
/// would refuse the port with nothing better than "permission denied".
///
/// The group is the kernel's name for the device less its number (`ttyTHS0`: `ttyTHS`), as
/// `/sys/dev/char/MAJOR:MINOR/uevent` says it whatever link the config names: the name the
/// driver registers, which is what `DeviceAllow=char-…` matches in `/proc/devices` (the unit's
/// `ProcSubset=pid` hides that file from the daemon itself).
pub(crate) fn device_policy_advice(device: &std::path::Path) -> Option<String> {
    use nix::sys::stat::{major, minor};
    use std::os::unix::fs::{FileTypeExt, MetadataExt};
    std::env::var_os("INVOCATION_ID")?;
    let meta = std::fs::metadata(device).ok()?;
    if !meta.file_type().is_char_device() {
        return None;
    }
    let (major, minor) = (major(meta.rdev()), minor(meta.rdev()));
    let uevent = std::fs::read_to_string(format!("/sys/dev/char/{major}:{minor}/uevent")).ok()?;
    let name = uevent.lines().find_map(|l| l.strip_prefix("DEVNAME="))?;
    advice(device, name)
}

/// A device's group: its kernel name less the number (`ttyUSB0`, `pts/3`: `ttyUSB`, `pts`).
fn group_of(devname: &str) -> &str {
    devname
        .trim_end_matches(|c: char| c.is_ascii_digit())
        .trim_end_matches('/')
}

/// The advice for `device`, whose kernel name is `devname`; `None` when its group is allowed.
fn advice(device: &std::path::Path, devname: &str) -> Option<String> {
    let group = group_of(devname);
    if group.is_empty() || ALLOWED_DEVICE_GROUPS.contains(&group) {
        return None;
    }
    Some(format!(
        "{} ({devname}): its device group {group} is not one the unit's DeviceAllow= lists, so \
         the sandbox will refuse the port; to allow it, `systemctl edit gyrolatd` and add: \
         [Service] DeviceAllow=char-{group} rw",
        device.display()
    ))
}

#[cfg(test)]
mod device_tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn the_unit_allows_exactly_the_groups_the_daemon_knows() {
        let unit = include_str!("../systemd/gyrolatd.service");
        let mut allowed: Vec<&str> = unit
            .lines()
            .filter_map(|l| l.strip_prefix("DeviceAllow=char-"))
            .map(|l| l.trim_end_matches(" rw"))
            .collect();
        let mut known = ALLOWED_DEVICE_GROUPS.to_vec();
        allowed.sort();
        known.sort();
        assert_eq!(allowed, known);
    }

    #[test]
    fn a_device_s_group_is_its_name_less_the_number() {
        assert_eq!(group_of("ttyTHS0"), "ttyTHS");
        assert_eq!(group_of("ttymxc12"), "ttymxc");
        assert_eq!(group_of("pts/3"), "pts");
        assert_eq!(group_of("null"), "null");
    }

    #[test]
    fn a_group_the_unit_does_not_allow_gets_its_drop_in() {
        let dev = Path::new("/dev/imu");
        let a = advice(dev, "ttyTCU0").expect("advice");
        assert!(a.contains("systemctl edit gyrolatd"), "{a}");
        assert!(a.contains("[Service] DeviceAllow=char-ttyTCU rw"), "{a}");
        for allowed in ["ttyTHS1", "ttyS0", "ttyUSB0", "pts/7", "ttyAMA0", "ttyPS1"] {
            assert_eq!(advice(dev, allowed), None, "{allowed}");
        }
    }
}
