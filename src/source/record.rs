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
//! estimate; it is tried again each minute (and said again once it works). All of that runs on a
//! thread of its own ([`Shared`]): the source task only queues what it read.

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

/// What the source's reads are gathered into before they go to the writer thread: one wake-up
/// of it per 64 KiB (a third of a second of a 5 kHz KVH) or per [`FLUSH`], not per read.
const BATCH: usize = 64 * 1024;
/// Batches the writer thread may have queued: a megabyte, some seconds of a 5 kHz IMU. Past it
/// the disk is behind, and what comes is dropped (and counted) rather than waited for.
const QUEUE: usize = 16;
/// How long the source's end waits for the writer thread to write out what is queued (so that
/// stopping leaves whole files), before leaving a stalled disk to it.
const DRAIN: Duration = Duration::from_secs(1);

/// What the writer thread is asked to do, in order.
enum Job {
    /// A new session: close the file, start the next.
    Start,
    Write(Vec<u8>),
    Close,
}

/// A recorder that outlives the sessions of its source, on a thread of its own: the source task
/// only queues what it read (a copy, never a wait), so directory creation, pruning, writes and
/// flushes on a slow SD card stall neither the reports nor the watchdog on the daemon's one
/// runtime thread. A full queue drops what comes, counted and said in the log, and the
/// recording goes on in a new file once the queue takes jobs again (a file has no hole in it).
#[derive(Clone)]
pub(crate) struct Shared(std::sync::Arc<std::sync::Mutex<Queue>>);

struct Queue {
    /// `None` once the writer thread is gone (it could not start, or it panicked).
    tx: Option<std::sync::mpsc::SyncSender<Job>>,
    /// The thread's end, for the source's end to wait for ([`Shared::finish`]).
    done: Option<tokio::sync::oneshot::Receiver<()>>,
    /// Read, not yet queued, and since when.
    pending: Vec<u8>,
    since: Instant,
    /// Bytes dropped since the queue was last full, and whether the next job must start a file.
    dropped: u64,
    broken: bool,
}

impl Shared {
    /// Starts the writer thread for `r`; without a thread (the system refused one) nothing is
    /// recorded, which is logged.
    pub(crate) fn new(mut r: Recorder) -> Shared {
        Shared::spawn(move |job| match job {
            Job::Start => r.start(),
            Job::Write(bytes) => r.write(&bytes),
            Job::Close => r.close(),
        })
    }

    /// The writer thread, doing each job with `apply` in order; the recorder it owns closes its
    /// file when the queue's last handle goes.
    fn spawn(mut apply: impl FnMut(Job) + Send + 'static) -> Shared {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Job>(QUEUE);
        let (done_tx, done) = tokio::sync::oneshot::channel();
        let spawned = std::thread::Builder::new()
            .name("gyrolat-record".into())
            .spawn(move || {
                for job in rx {
                    apply(job);
                }
                let _ = done_tx.send(());
            });
        let (tx, done) = match spawned {
            Ok(_) => (Some(tx), Some(done)),
            Err(e) => {
                tracing::warn!("record: no writer thread ({e}); not recording");
                (None, None)
            }
        };
        Shared(std::sync::Arc::new(std::sync::Mutex::new(Queue {
            tx,
            done,
            pending: Vec::new(),
            since: Instant::now(),
            dropped: 0,
            broken: false,
        })))
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Queue> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A new session of the source: a new file ([`Recorder::start`]), closed when the session
    /// ends however it ends (the port gone, the source stopped, a reload), so that a file is
    /// whole on disk as soon as its session is over, not only once the next one starts.
    pub(crate) fn session(&self) -> Session<'_> {
        let mut q = self.lock();
        q.flush();
        q.send(Job::Start);
        drop(q);
        Session(self)
    }

    /// Closes the queue: what is in it is written out, and then the thread ends and says so
    /// on the channel returned (`None` if there is no thread).
    fn close(self) -> Option<tokio::sync::oneshot::Receiver<()>> {
        let mut q = self.lock();
        q.flush();
        q.tx = None;
        q.done.take()
    }

    /// The source's end: waits up to [`DRAIN`] for the queue to be written out, so that stopping
    /// leaves whole files, without holding up the runtime's thread; a stalled disk is left to
    /// the thread (logged).
    pub(crate) async fn finish(self) {
        let Some(done) = self.close() else { return };
        if tokio::time::timeout(DRAIN, done).await.is_err() {
            tracing::warn!(
                "record: the disk did not take what was queued within {DRAIN:?}; left to it"
            );
        }
    }

    /// [`Recorder::write`], gathered and queued (the lock is never contended: one source task).
    pub(crate) fn write(&self, bytes: &[u8]) {
        let mut q = self.lock();
        if q.pending.is_empty() {
            q.since = Instant::now();
        }
        q.pending.extend_from_slice(bytes);
        if q.pending.len() >= BATCH || q.since.elapsed() >= FLUSH {
            q.flush();
        }
    }
}

impl Queue {
    /// Queues what is gathered.
    fn flush(&mut self) {
        if !self.pending.is_empty() {
            let bytes = std::mem::replace(&mut self.pending, Vec::with_capacity(BATCH));
            self.send(Job::Write(bytes));
        }
    }

    fn send(&mut self, job: Job) {
        let Some(tx) = &self.tx else { return };
        // After a loss, what follows goes into a new file.
        let job = if self.broken && !matches!(job, Job::Start) {
            match tx.try_send(Job::Start) {
                Ok(()) => job,
                Err(e) => return self.refused(e, job_len(&job)),
            }
        } else {
            job
        };
        let len = job_len(&job);
        match tx.try_send(job) {
            Ok(()) if self.broken => {
                tracing::warn!(
                    "record: {} bytes not recorded while the disk was behind; recording again, \
                     in a new file",
                    self.dropped
                );
                (self.broken, self.dropped) = (false, 0);
            }
            Ok(()) => {}
            Err(e) => self.refused(e, len),
        }
    }

    /// A job the queue did not take (`len` bytes of data lost).
    fn refused<T>(&mut self, e: std::sync::mpsc::TrySendError<T>, len: u64) {
        match e {
            std::sync::mpsc::TrySendError::Full(_) => {
                if !self.broken {
                    tracing::warn!(
                        "record: the disk is behind; dropping what cannot be queued (the \
                         estimate goes on)"
                    );
                }
                self.broken = true;
                self.dropped += len;
            }
            std::sync::mpsc::TrySendError::Disconnected(_) => {
                tracing::warn!("record: the writer thread is gone; not recording");
                self.tx = None;
            }
        }
    }
}

fn job_len(job: &Job) -> u64 {
    match job {
        Job::Write(b) => b.len() as u64,
        Job::Start | Job::Close => 0,
    }
}

impl Drop for Queue {
    fn drop(&mut self) {
        // What is gathered goes to the thread, which ends once its queue is empty and closed.
        // Nothing waits for it here: the source's end does, off the runtime ([`Shared::finish`]).
        self.flush();
    }
}

/// One session's file, open while this lives ([`Shared::session`]).
pub(crate) struct Session<'a>(&'a Shared);

impl Drop for Session<'_> {
    fn drop(&mut self) {
        let mut q = self.0.lock();
        q.flush();
        q.send(Job::Close);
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

    /// A writer thread stuck on the disk never holds up the source: writes past the queue are
    /// dropped and counted, and the recording goes on in a new file once the disk catches up.
    #[test]
    fn a_stalled_disk_drops_and_counts_instead_of_waiting() {
        let (entered_tx, entered) = std::sync::mpsc::channel::<()>();
        let (release_tx, release) = std::sync::mpsc::channel::<()>();
        let (seen_tx, seen) = std::sync::mpsc::channel::<String>();
        let mut stalled = true;
        let shared = Shared::spawn(move |job| {
            if stalled {
                // The disk is stuck on the first job until the test says otherwise.
                let _ = entered_tx.send(());
                let _ = release.recv();
                stalled = false;
            }
            let _ = seen_tx.send(match job {
                Job::Start => "start".into(),
                Job::Write(b) => b[0].to_string(),
                Job::Close => "close".into(),
            });
        });
        let session = shared.session();
        entered.recv().unwrap();
        // Twice what the queue holds, from another thread: none of them may wait.
        let (done_tx, done) = std::sync::mpsc::channel();
        let writer = shared.clone();
        std::thread::spawn(move || {
            for i in 0..2 * QUEUE {
                writer.write(&vec![(i % 200) as u8; BATCH]);
            }
            // Its handle gone before it says so: the last one is then the test's.
            drop(writer);
            let _ = done_tx.send(());
        });
        done.recv_timeout(Duration::from_secs(10))
            .expect("a write waited for the stalled disk");
        {
            let q = shared.lock();
            assert!(q.broken);
            assert_eq!(q.dropped, (BATCH * QUEUE) as u64, "the queue holds {QUEUE}");
        }
        release_tx.send(()).unwrap();
        let drained: Vec<String> = (0..=QUEUE)
            .map(|_| seen.recv_timeout(Duration::from_secs(10)).unwrap())
            .collect();
        assert_eq!(drained[0], "start");
        assert_eq!(drained[QUEUE], ((QUEUE - 1) % 200).to_string());
        // The disk caught up: what comes next is in a new file, with nothing missing inside it.
        shared.write(&[201; 10]);
        drop(session);
        assert!(!shared.lock().broken);
        shared.close().unwrap().blocking_recv().unwrap();
        let rest: Vec<String> = seen.try_iter().collect();
        assert_eq!(rest, ["start", "201", "close"], "after the stall");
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
