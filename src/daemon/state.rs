//! `[state]`: the estimator's checkpoint and the last converged result in one file, so that a
//! restart (an upgrade, the watchdog, an ignition cycle) goes on with its window and a power
//! cycle still knows where the vehicle was (INTERFACE.md `[state]`, METHOD.md §17).
//!
//! The file is a header line, `gyrolat-state <version> <crc32 of the body, hex> <body bytes>`,
//! and a JSON body. It is replaced atomically: written to `<file>.tmp` beside it, fsynced,
//! renamed over the file, the folder fsynced; a kill at any moment leaves the old file or the
//! new one, and at most that one temporary. The work is done on tokio's blocking pool, one write
//! at a time, never on the daemon's thread; a write still going when the next is due makes the
//! next wait for the one after. The stop's write waits for the one in flight and is itself
//! waited for, both within [`STOP_WAIT`]: a disk that stalls longer keeps the write before it,
//! and the process exits on time all the same.
//!
//! Only the daemon's own file is ever replaced: one that starts with our header line of a
//! version we know, owned by us. Anything else at the path (a directory, another program's
//! file, a newer daemon's) is logged once and left as it is, and nothing is kept. A file of ours
//! whose body does not check (truncated, bits flipped) is logged and replaced.

use crate::config::StateConfig;
use crate::estimator::Checkpoint;
use crate::publish::protocol::Restored;
use std::io::Write;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use tokio::sync::{OwnedSemaphorePermit, Semaphore};

/// The header's first word.
const MAGIC: &str = "gyrolat-state";
/// The body's layout; a file of another is not ours to read or replace.
const VERSION: u32 = 1;
/// A state file larger than this is not ours (the largest window, 100 000 blocks, is some
/// 60 MB of JSON).
const MAX_BYTES: u64 = 256 * 1024 * 1024;
/// The CRC of the body.
const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);
/// How long the stop's write may take, with the wait for a write in flight: with the clients'
/// 2 s grace (at the same time) and the runtime's 2 s at exit, well within the unit's
/// `TimeoutStopSec=10s`.
pub(super) const STOP_WAIT: Duration = Duration::from_secs(4);

/// How a state file is put on the disk: [`write`], or in a test, a writer of its own.
pub(crate) type Disk = fn(&Path, &Stored) -> std::io::Result<()>;

/// The body of a state file.
#[derive(serde::Serialize, serde::Deserialize)]
pub(crate) struct Stored {
    /// When it was written, Unix seconds.
    pub written_unix_s: f64,
    /// The window to go on from; `None` when there was none (no data, moving, a reset).
    pub checkpoint: Option<Checkpoint>,
    /// The last converged result, however old.
    pub converged: Option<Restored>,
}

/// The state file of a running daemon: whether it may be written, and the write in flight.
pub(crate) struct Store {
    file: PathBuf,
    /// False when something not ours is at the path (logged): nothing is written.
    ours: bool,
    /// One permit: held by the write in flight.
    slot: Arc<Semaphore>,
    /// A write failed (logged once): the next success says so.
    failing: Arc<AtomicBool>,
    disk: Disk,
}

impl Store {
    /// The store at `config.file`, written by `disk`, and what the file there held if it is
    /// ours and checks. Nothing here fails the daemon: every problem is logged once and
    /// averaging starts afresh.
    pub(crate) fn open(config: &StateConfig, disk: Disk) -> (Store, Option<Stored>) {
        let mut store = Store {
            file: config.file.clone(),
            ours: true,
            slot: Arc::new(Semaphore::new(1)),
            failing: Arc::new(AtomicBool::new(false)),
            disk,
        };
        let shown = config.file.display();
        let stored = match read(&config.file) {
            Ok(stored) => stored,
            Err(Unread::Foreign(why)) => {
                tracing::warn!(
                    "state: {shown} {why}: left as it is, and no state is kept (remove it, or set \
                     [state] file elsewhere)"
                );
                store.ours = false;
                None
            }
            Err(Unread::Damaged(why)) => {
                tracing::warn!(
                    "state: {shown}: {why}; averaging starts afresh (it will be replaced)"
                );
                None
            }
        };
        (store, stored)
    }

    /// Writes `stored` in the background, unless a write is still going or the path is not
    /// ours (false then). Errors are logged once until a write works again.
    pub(crate) fn save(&self, stored: Stored) -> bool {
        if !self.ours {
            return false;
        }
        let Ok(slot) = self.slot.clone().try_acquire_owned() else {
            return false;
        };
        let writer = self.writer(slot);
        tokio::task::spawn_blocking(move || writer.write(&stored));
        true
    }

    /// The stop's write of `stored`: once the write in flight has ended, and waited for, both
    /// within [`STOP_WAIT`] (a warning if not: the file keeps the write before).
    pub(crate) async fn save_last(&self, stored: Stored) {
        if !self.ours {
            return;
        }
        let write = async {
            let Ok(slot) = self.slot.clone().acquire_owned().await else {
                return;
            };
            let writer = self.writer(slot);
            let _ = tokio::task::spawn_blocking(move || writer.write(&stored)).await;
        };
        if tokio::time::timeout(STOP_WAIT, write).await.is_err() {
            tracing::warn!(
                "state: the last write to {} did not end within {STOP_WAIT:?} (a stalled \
                 disk?); stopping without it",
                self.file.display()
            );
        }
    }

    /// What a write needs, to run on another thread.
    fn writer(&self, slot: OwnedSemaphorePermit) -> Writer {
        Writer {
            file: self.file.clone(),
            disk: self.disk,
            failing: self.failing.clone(),
            _slot: slot,
        }
    }
}

/// One write of the state file, holding the store's slot until it ends.
struct Writer {
    file: PathBuf,
    disk: Disk,
    failing: Arc<AtomicBool>,
    _slot: OwnedSemaphorePermit,
}

impl Writer {
    /// Writes `stored`, logs a failure once until a write works again, and lets the slot go.
    fn write(self, stored: &Stored) {
        match (self.disk)(&self.file, stored) {
            Ok(()) if self.failing.swap(false, Ordering::AcqRel) => {
                tracing::info!("state: writing {} again", self.file.display());
            }
            Ok(()) => {}
            Err(e) if !self.failing.swap(true, Ordering::AcqRel) => {
                tracing::warn!(
                    "state: {}: {e}; not kept until it works (the estimate goes on)",
                    self.file.display()
                );
            }
            Err(_) => {}
        }
    }
}

/// Why a state file was not read.
#[derive(Debug)]
enum Unread {
    /// Not ours: never replaced.
    Foreign(String),
    /// Ours, but its body does not check.
    Damaged(String),
}

/// Whether `meta` is a regular file of this process's user.
fn owned(meta: &std::fs::Metadata) -> Result<(), Unread> {
    if !meta.file_type().is_file() {
        return Err(Unread::Foreign("is not a regular file".into()));
    }
    if meta.uid() != nix::unistd::geteuid().as_raw() {
        return Err(Unread::Foreign(format!("belongs to uid {}", meta.uid())));
    }
    if meta.len() > MAX_BYTES {
        return Err(Unread::Foreign(format!("is {} bytes", meta.len())));
    }
    Ok(())
}

/// The stored state at `path`: `Ok(None)` if there is no file.
fn read(path: &Path) -> Result<Option<Stored>, Unread> {
    let meta = match std::fs::symlink_metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(Unread::Foreign(format!("cannot be looked at ({e})"))),
    };
    owned(&meta)?;
    let bytes =
        std::fs::read(path).map_err(|e| Unread::Foreign(format!("cannot be read ({e})")))?;
    let Some(newline) = bytes.iter().position(|&b| b == b'\n') else {
        return Err(Unread::Foreign("is not a gyrolat state file".into()));
    };
    let header = std::str::from_utf8(&bytes[..newline]).unwrap_or("");
    let words: Vec<&str> = header.split(' ').collect();
    let (version, crc, len) = match words[..] {
        [MAGIC, version, crc, len] => (version, crc, len),
        _ => return Err(Unread::Foreign("is not a gyrolat state file".into())),
    };
    if version.parse() != Ok(VERSION) {
        return Err(Unread::Foreign(format!(
            "is a state file of version {version}, not {VERSION}"
        )));
    }
    let body = &bytes[newline + 1..];
    if len.parse() != Ok(body.len()) {
        return Err(Unread::Damaged(format!(
            "truncated ({} bytes of {len})",
            body.len()
        )));
    }
    if u32::from_str_radix(crc, 16) != Ok(CRC.checksum(body)) {
        return Err(Unread::Damaged("its checksum does not match".into()));
    }
    serde_json::from_slice(body)
        .map(Some)
        .map_err(|e| Unread::Damaged(format!("unreadable ({e})")))
}

/// The temporary beside `path`.
fn temporary(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".tmp");
    path.with_file_name(name)
}

/// Replaces `path` with `stored`, atomically (module doc).
pub(crate) fn write(path: &Path, stored: &Stored) -> std::io::Result<()> {
    let body = serde_json::to_vec(stored).map_err(std::io::Error::other)?;
    let tmp = temporary(path);
    // A temporary left by a kill is ours to replace only if it is ours: empty (killed before
    // its first write) or starting with our header.
    if let Ok(meta) = std::fs::symlink_metadata(&tmp) {
        let ours = owned(&meta).is_ok()
            && (meta.len() == 0
                || std::fs::read(&tmp).is_ok_and(|b| b.starts_with(MAGIC.as_bytes())));
        if !ours {
            return Err(std::io::Error::other(format!(
                "{} is in the way and not ours",
                tmp.display()
            )));
        }
        std::fs::remove_file(&tmp)?;
    }
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&tmp)?;
    let header = format!(
        "{MAGIC} {VERSION} {:08x} {}\n",
        CRC.checksum(&body),
        body.len()
    );
    let written = f
        .write_all(header.as_bytes())
        .and_then(|()| f.write_all(&body))
        .and_then(|()| f.sync_all());
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    drop(f);
    std::fs::rename(&tmp, path)?;
    // The rename itself reaches the disk with the folder.
    if let Some(dir) = path.parent() {
        std::fs::File::open(dir)?.sync_all()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stored() -> Stored {
        Stored {
            written_unix_s: 1.0e9,
            checkpoint: None,
            converged: Some(Restored {
                lat_deg: 41.5,
                sigma_deg: 0.1,
                heading_deg: Some(12.0),
                at_unix_s: 1.0e9,
            }),
        }
    }

    #[test]
    fn what_is_written_reads_back_and_damage_is_told_from_foreign() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("state");
        write(&path, &stored()).unwrap();
        let back = read(&path).unwrap().unwrap();
        assert_eq!(back.converged, stored().converged);
        assert!(!temporary(&path).exists());
        let good = std::fs::read(&path).unwrap();
        // A flipped bit in the body, a truncation: ours, damaged.
        let mut flipped = good.clone();
        *flipped.last_mut().unwrap() ^= 4;
        std::fs::write(&path, &flipped).unwrap();
        assert!(matches!(read(&path), Err(Unread::Damaged(_))));
        std::fs::write(&path, &good[..good.len() - 3]).unwrap();
        assert!(matches!(read(&path), Err(Unread::Damaged(_))));
        // Empty, random, a newer daemon's, a folder: not ours.
        for other in [&b""[..], b"\x01\x02random\n\xff", b"gyrolat-state 2 0 0\n"] {
            std::fs::write(&path, other).unwrap();
            assert!(matches!(read(&path), Err(Unread::Foreign(_))), "{other:?}");
        }
        std::fs::remove_file(&path).unwrap();
        std::fs::create_dir(&path).unwrap();
        assert!(matches!(read(&path), Err(Unread::Foreign(_))));
    }

    #[test]
    fn a_temporary_not_ours_is_never_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("state");
        std::fs::write(temporary(&path), b"someone's notes").unwrap();
        assert!(write(&path, &stored()).is_err());
        assert_eq!(std::fs::read(temporary(&path)).unwrap(), b"someone's notes");
        // A kill's leftover (our header, cut short) is replaced.
        std::fs::write(temporary(&path), b"gyrolat-state 1 00").unwrap();
        write(&path, &stored()).unwrap();
        assert!(!temporary(&path).exists() && read(&path).unwrap().is_some());
    }
}
