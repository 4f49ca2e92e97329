//! `[record]`: what the source read, kept in rotating files that `gyrolat replay` and `gyrolat
//! allan` read as they are: a serial source's raw bytes, a CAN source's frames as a `candump -L`
//! log.
//!
//! Each session of the source (each time the device is opened) starts a file, and a file that
//! reaches a quarter of `max_mib` is closed for the next: a file is what one decoder saw, from a
//! frame boundary, so it replays to the live run's report. The name holds the UTC time it was
//! started, `gyrolat-20261217T172000.123Z.kvh1750`; the oldest of *these* names go when the
//! total would pass `max_mib` (nothing else in the folder is touched). A folder that cannot be
//! made or written, or a full disk, is logged once and stops only the recording, never the
//! estimate; it is tried again each minute (and said again once it works).

use crate::config::RecordConfig;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Files a recording is split into, at most: each closes at `max_bytes / FILES`.
const FILES: u64 = 4;
/// A failed folder or file is tried again this long after.
const RETRY: Duration = Duration::from_secs(60);
/// Written data reaches the disk at least this often.
const FLUSH: Duration = Duration::from_secs(1);
/// The names of our files start with this.
const PREFIX: &str = "gyrolat-";

/// A rolling recording of one source.
pub(crate) struct Recorder {
    config: RecordConfig,
    /// The files' extension: the protocol (`kvh1750`, `stim300`, `txt`, `candump.log`).
    ext: &'static str,
    file: Option<Open>,
    /// Set while failing: when to try again. The failure was logged.
    retry_at: Option<Instant>,
}

struct Open {
    out: BufWriter<File>,
    path: PathBuf,
    written: u64,
    flushed: Instant,
}

impl Recorder {
    /// A recorder into `config.dir`, files named `gyrolat-<start>.<ext>`. Nothing is opened
    /// until [`Recorder::start`].
    pub(crate) fn new(config: RecordConfig, ext: &'static str) -> Recorder {
        Recorder {
            config,
            ext,
            file: None,
            retry_at: None,
        }
    }

    /// Each file's size limit.
    fn file_limit(&self) -> u64 {
        (self.config.max_bytes / FILES).max(1)
    }

    /// Starts a new file (a new session of the source, or the last one full).
    pub(crate) fn start(&mut self) {
        self.close();
        if self.retry_at.is_some_and(|t| Instant::now() < t) {
            return;
        }
        match self.open() {
            Ok(open) => {
                if self.retry_at.take().is_some() {
                    tracing::info!("record: writing {} again", open.path.display());
                } else {
                    tracing::debug!("record: {}", open.path.display());
                }
                self.file = Some(open);
            }
            Err(e) => self.failed(&e),
        }
    }

    fn open(&self) -> std::io::Result<Open> {
        std::fs::create_dir_all(&self.config.dir)?;
        // Room for the new file under the limit: the oldest recordings go.
        prune(
            &self.config.dir,
            self.ext,
            self.config.max_bytes.saturating_sub(self.file_limit()),
        )?;
        let path = self
            .config
            .dir
            .join(format!("{PREFIX}{}.{}", stamp(), self.ext));
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)?;
        Ok(Open {
            out: BufWriter::with_capacity(64 * 1024, file),
            path,
            written: 0,
            flushed: Instant::now(),
        })
    }

    /// Appends what the source read.
    pub(crate) fn write(&mut self, bytes: &[u8]) {
        if self.file.is_none() {
            // The last file was full, or a failure is due to be tried again.
            if self.retry_at.is_some_and(|t| Instant::now() < t) {
                return;
            }
            self.start();
            if self.file.is_none() {
                return;
            }
        }
        let limit = self.file_limit();
        let open = self.file.as_mut().expect("checked above");
        let result = open.out.write_all(bytes).and_then(|()| {
            open.written += bytes.len() as u64;
            if open.flushed.elapsed() >= FLUSH {
                open.flushed = Instant::now();
                open.out.flush()?;
            }
            Ok(())
        });
        match result {
            Err(e) => {
                self.file = None;
                self.failed(&e);
            }
            // The next write starts the next file (none is left empty).
            Ok(()) if open.written >= limit => self.close(),
            Ok(()) => {}
        }
    }

    /// Writes out what is buffered and closes the file.
    pub(crate) fn close(&mut self) {
        if let Some(mut open) = self.file.take()
            && let Err(e) = open.out.flush()
        {
            self.failed(&e);
        }
    }

    fn failed(&mut self, e: &std::io::Error) {
        if self.retry_at.is_none() {
            tracing::warn!(
                "record: {}: {e}; not recording (the estimate goes on), trying again each minute",
                self.config.dir.display()
            );
        }
        self.retry_at = Some(Instant::now() + RETRY);
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.close();
    }
}

/// A recorder that outlives the sessions of its source (the future of each borrows it in turn).
#[derive(Clone)]
pub(crate) struct Shared(std::sync::Arc<std::sync::Mutex<Recorder>>);

impl Shared {
    pub(crate) fn new(r: Recorder) -> Shared {
        Shared(std::sync::Arc::new(std::sync::Mutex::new(r)))
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Recorder> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A new session of the source: a new file ([`Recorder::start`]), closed when the session
    /// ends however it ends (the port gone, the source stopped, a reload), so that a file is
    /// whole on disk as soon as its session is over, not only once the next one starts.
    pub(crate) fn session(&self) -> Session<'_> {
        self.lock().start();
        Session(self)
    }

    /// [`Recorder::write`] (the lock is never contended: one source task).
    pub(crate) fn write(&self, bytes: &[u8]) {
        self.lock().write(bytes);
    }
}

/// One session's file, open while this lives ([`Shared::session`]).
pub(crate) struct Session<'a>(&'a Shared);

impl Drop for Session<'_> {
    fn drop(&mut self) {
        self.0.lock().close();
    }
}

/// The UTC time now, as the file names have it.
fn stamp() -> String {
    let format = time::macros::format_description!(
        "[year][month][day]T[hour][minute][second].[subsecond digits:3]Z"
    );
    time::OffsetDateTime::now_utc()
        .format(&format)
        .unwrap_or_else(|_| "0".into())
}

/// One of our recordings: `gyrolat-<stamp>.<ext>`, the stamp as [`stamp`] writes it.
fn ours(name: &str, ext: &str) -> bool {
    let Some(middle) = name
        .strip_prefix(PREFIX)
        .and_then(|n| n.strip_suffix(ext))
        .and_then(|n| n.strip_suffix('.'))
    else {
        return false;
    };
    let b = middle.as_bytes();
    b.len() == 20
        && b[8] == b'T'
        && b[15] == b'.'
        && b[19] == b'Z'
        && b.iter()
            .enumerate()
            .all(|(i, c)| matches!(i, 8 | 15 | 19) || c.is_ascii_digit())
}

/// Deletes the oldest of our recordings in `dir` until they total at most `keep` bytes.
fn prune(dir: &Path, ext: &str, keep: u64) -> std::io::Result<()> {
    let mut files: Vec<(String, u64)> = std::fs::read_dir(dir)?
        .filter_map(Result::ok)
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let meta = e.metadata().ok()?;
            (meta.is_file() && ours(&name, ext)).then_some((name, meta.len()))
        })
        .collect();
    // The stamp sorts as the time does.
    files.sort();
    let mut total: u64 = files.iter().map(|f| f.1).sum();
    for (name, len) in files {
        if total <= keep {
            break;
        }
        std::fs::remove_file(dir.join(&name))?;
        total -= len;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn recorder(dir: &Path, max_bytes: u64) -> Recorder {
        let config = RecordConfig {
            dir: dir.to_path_buf(),
            max_bytes,
        };
        Recorder::new(config, "kvh1750")
    }

    fn listing(dir: &Path) -> Vec<(String, u64)> {
        let mut v: Vec<(String, u64)> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| {
                let e = e.unwrap();
                (
                    e.file_name().into_string().unwrap(),
                    e.metadata().unwrap().len(),
                )
            })
            .collect();
        v.sort();
        v
    }

    #[test]
    fn names_are_ours_only_when_they_are_exactly_ours() {
        let name = format!("{PREFIX}{}.kvh1750", stamp());
        assert!(ours(&name, "kvh1750"), "{name}");
        assert!(!ours(&name, "stim300"));
        for other in [
            "gyrolat-notes.kvh1750",
            "gyrolat-20261217T172000.123Z.kvh1750.bak",
            "mine-20261217T172000.123Z.kvh1750",
            "gyrolat-2026121xT172000.123Z.kvh1750",
            "gyrolat-20261217T172000.123Z.candump.log",
        ] {
            assert!(!ours(other, "kvh1750"), "{other}");
        }
    }

    #[test]
    fn it_rotates_and_keeps_at_most_max_bytes_of_its_own_files() {
        let dir = tempfile::tempdir().unwrap();
        // Another program's file, even one that looks nearly like ours, is never touched.
        std::fs::write(dir.path().join("gyrolat-notes.kvh1750"), vec![0u8; 5000]).unwrap();
        let mut r = recorder(dir.path(), 4000);
        r.start();
        let chunk = [7u8; 100];
        for _ in 0..200 {
            r.write(&chunk);
            // Distinct stamps (milliseconds) for each file.
            std::thread::sleep(Duration::from_millis(2));
        }
        r.close();
        let files = listing(dir.path());
        let ours: Vec<&(String, u64)> = files
            .iter()
            .filter(|f| f.0 != "gyrolat-notes.kvh1750")
            .collect();
        let total: u64 = ours.iter().map(|f| f.1).sum();
        assert!(total <= 4000, "{files:?}");
        assert!(
            ours.iter().all(|f| f.1 == 1000),
            "files of a quarter each: {files:?}"
        );
        assert_eq!(ours.len(), 4, "{files:?}");
        assert!(files.contains(&("gyrolat-notes.kvh1750".into(), 5000)));
    }

    #[test]
    fn a_folder_it_cannot_make_stops_only_the_recording() {
        let dir = tempfile::tempdir().unwrap();
        let blocked = dir.path().join("file");
        std::fs::write(&blocked, b"not a folder").unwrap();
        let mut r = recorder(&blocked.join("record"), 1 << 20);
        r.start();
        r.write(b"bytes");
        assert!(r.file.is_none() && r.retry_at.is_some());
        assert_eq!(std::fs::read(&blocked).unwrap(), b"not a folder");
    }
}
