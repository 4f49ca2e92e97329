//! The Unix-socket server: socket hygiene, socket activation, and a bounded queue per client.
//!
//! Fan-out is by [`Hub::broadcast`]: each client has its own bounded queue and its own task
//! writing it to the socket. A client that stops reading fills its socket buffer, then its
//! queue; the next report that does not fit drops it. Nobody else waits for it.

use super::client_io::ClientSocket;
use super::control::{self, Peer};
use super::protocol::{self, MAX_LINE, Request, RequestError, Snapshot};
use super::samples::{self, Reader, SampleRing};
use crate::config::PublishConfig;
use bytes::BytesMut;
use futures::StreamExt;
use std::collections::HashMap;
use std::io;
use std::os::unix::fs::{FileTypeExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::SystemTime;
use tokio::io::AsyncWriteExt;
use tokio::net::{UnixListener, UnixStream};
use tokio::sync::{mpsc, watch};
use tokio_util::codec::{Decoder, FramedRead, LinesCodec, LinesCodecError};
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

/// Reports a client may have queued before it counts as not reading. With the socket's own
/// buffer ([`CLIENT_SEND_BUFFER`]) in front, a client is dropped a few hundred reports behind.
pub(crate) const CLIENT_QUEUE: usize = 64;
/// Socket send buffer asked for each client, bytes (the kernel doubles it).
pub(crate) const CLIENT_SEND_BUFFER: usize = 32 * 1024;
/// Backlog of the listening socket.
const BACKLOG: i32 = 128;

/// Why the socket could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum BindError {
    /// Another process is serving on the path.
    #[error("{0}: another gyrolatd is listening on this socket")]
    InUse(PathBuf),
    /// The path exists and is not a socket (a symbolic link is not followed): we do not
    /// delete other people's files.
    #[error("{0}: exists and is {1}, not a socket; refusing to replace it")]
    NotASocket(PathBuf, &'static str),
    /// The path is a socket that does not refuse a stream connection the way a socket nobody
    /// serves does (`ECONNREFUSED`): another program's live datagram or seqpacket socket (a
    /// path mistyped as `/dev/log`), or one we may not connect to. Not ours to remove.
    #[error(
        "{path}: a socket that is not a stale gyrolatd socket ({source}); refusing to replace it"
    )]
    Foreign {
        /// The socket path.
        path: PathBuf,
        /// What a stream connection to it gave.
        source: io::Error,
    },
    /// A system call failed.
    #[error("{path}: {what}: {source}")]
    Io {
        /// The socket path.
        path: PathBuf,
        /// What was being done.
        what: &'static str,
        /// The error.
        source: io::Error,
    },
}

/// The socket file we made; removed when dropped, if it is still ours.
#[derive(Debug)]
pub struct SocketFile {
    path: PathBuf,
    dev: u64,
    ino: u64,
}

impl SocketFile {
    /// The path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for SocketFile {
    fn drop(&mut self) {
        // Only remove the file if it is the socket we bound: another instance may have taken
        // the path over since.
        if let Ok(m) = std::fs::symlink_metadata(&self.path)
            && m.dev() == self.dev
            && m.ino() == self.ino
        {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// Binds the listening socket at `path` with permissions `mode`, the careful way: an existing
/// path is removed only when it is a socket (not a symbolic link to one) that refuses a stream
/// connection with `ECONNREFUSED`, as a socket left by a crash does; a socket someone serves,
/// of any type, and anything that is not a socket are refused and left as they are. The mode is
/// set after `bind` and before `listen`, so no one can connect before it applies.
pub fn bind(path: &Path, mode: u32) -> Result<(UnixListener, SocketFile), BindError> {
    let io_err = |what| {
        let path = path.to_path_buf();
        move |source| BindError::Io { path, what, source }
    };
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_socket() => match std::os::unix::net::UnixStream::connect(path) {
            Ok(_) => return Err(BindError::InUse(path.to_path_buf())),
            Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => {
                std::fs::remove_file(path).map_err(io_err("removing the stale socket"))?
            }
            // A live socket of another type answers EPROTOTYPE; EACCES hides what it is.
            Err(source) => {
                return Err(BindError::Foreign {
                    path: path.to_path_buf(),
                    source,
                });
            }
        },
        Ok(m) => return Err(BindError::NotASocket(path.to_path_buf(), what_is(&m))),
        Err(e) if e.kind() == io::ErrorKind::NotFound => {}
        Err(e) => return Err(io_err("checking the path")(e)),
    }
    use socket2::{Domain, SockAddr, Socket, Type};
    let socket =
        Socket::new(Domain::UNIX, Type::STREAM, None).map_err(io_err("creating the socket"))?;
    let addr = SockAddr::unix(path).map_err(io_err("making the address"))?;
    socket.bind(&addr).map_err(io_err("binding"))?;
    let meta = std::fs::symlink_metadata(path).map_err(io_err("checking the new socket"))?;
    let file = SocketFile {
        path: path.to_path_buf(),
        dev: meta.dev(),
        ino: meta.ino(),
    };
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode))
        .map_err(io_err("setting the mode"))?;
    socket.listen(BACKLOG).map_err(io_err("listening"))?;
    socket
        .set_nonblocking(true)
        .map_err(io_err("setting non-blocking"))?;
    let listener =
        UnixListener::from_std(socket.into()).map_err(io_err("registering with tokio"))?;
    Ok((listener, file))
}

/// What a path that is not a socket holds, for the error.
fn what_is(m: &std::fs::Metadata) -> &'static str {
    let t = m.file_type();
    if t.is_symlink() {
        "a symbolic link"
    } else if t.is_dir() {
        "a directory"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_file() {
        "a regular file"
    } else if t.is_char_device() || t.is_block_device() {
        "a device"
    } else {
        "something else"
    }
}

/// A command from a client to the daemon.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Command {
    /// Restart averaging.
    Reset,
}

/// A line as a client's queue holds it: with its newline, so that it goes out in one write;
/// made once for all the clients it goes to.
type Line = Arc<str>;

/// `line` with its newline, for the queues.
fn framed(line: &str) -> Line {
    let mut framed = String::with_capacity(line.len() + 1);
    framed.push_str(line);
    framed.push('\n');
    Arc::from(framed)
}

struct Client {
    queue: mpsc::Sender<Line>,
    stop: CancellationToken,
}

/// What the socket serves, as the metrics' textfile tells it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Served {
    /// Clients connected to the socket.
    pub(crate) clients: usize,
    /// Samples the sample readers lost (they read too slowly), over every reader since the start.
    pub(crate) samples_lost: u64,
}

/// The set of connected clients.
pub(crate) struct Hub {
    clients: Mutex<HashMap<u64, Client>>,
    next_id: AtomicU64,
    max_clients: AtomicUsize,
    /// `[publish] control_group`.
    control_group: Mutex<Arc<str>>,
    snapshot: watch::Receiver<Snapshot>,
    commands: mpsc::Sender<Command>,
    /// The sample stream's samples, for the clients that ask.
    samples: Arc<SampleRing>,
    /// Samples the sample readers lost by reading too slowly, over every reader since the start.
    samples_lost: AtomicU64,
}

impl Hub {
    /// A hub under `publish`'s limits, serving `snapshot` for polls and forwarding client
    /// commands to `commands`.
    pub(crate) fn new(
        publish: &PublishConfig,
        snapshot: watch::Receiver<Snapshot>,
        commands: mpsc::Sender<Command>,
    ) -> Arc<Hub> {
        Arc::new(Hub {
            clients: Mutex::new(HashMap::new()),
            next_id: AtomicU64::new(1),
            max_clients: AtomicUsize::new(publish.max_clients),
            control_group: Mutex::new(Arc::from(publish.control_group.as_str())),
            snapshot,
            commands,
            samples: Arc::default(),
            samples_lost: AtomicU64::new(0),
        })
    }

    /// The latest snapshot, as a poll is answered from.
    pub(crate) fn snapshot(&self) -> Snapshot {
        *self.snapshot.borrow()
    }

    /// What the socket serves now: its clients, and the samples its readers have lost.
    pub(crate) fn served(&self) -> Served {
        Served {
            clients: self.clients(),
            samples_lost: self.samples_lost.load(Ordering::Relaxed),
        }
    }

    /// The sample stream's ring, for the core to fill.
    pub(crate) fn samples(&self) -> &Arc<SampleRing> {
        &self.samples
    }

    /// Takes up a reloaded `[publish]`'s client limit and control group. Clients already
    /// connected stay.
    pub(crate) fn configure(&self, publish: &PublishConfig) {
        self.max_clients
            .store(publish.max_clients, Ordering::Relaxed);
        *self.control_group.lock().unwrap_or_else(|e| e.into_inner()) =
            Arc::from(publish.control_group.as_str());
    }

    /// Whether `peer` may reset (see [`control`]), looked up off the daemon's thread.
    async fn may_reset(&self, peer: Option<Peer>) -> Result<(), String> {
        let Some(peer) = peer else {
            return Err("reset refused: the kernel gave no credentials for this client".into());
        };
        let group = self
            .control_group
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone();
        tokio::task::spawn_blocking(move || control::may_reset(peer, &group))
            .await
            .unwrap_or_else(|e| Err(format!("reset refused: the check failed ({e})")))
    }

    /// Connected clients.
    pub(crate) fn clients(&self) -> usize {
        self.lock().len()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<u64, Client>> {
        // A poisoned lock only means a panic elsewhere while holding it; the map is still
        // consistent (every operation on it is a single insert or remove).
        self.clients.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Queues a line for every client. A client whose queue is full is not reading: it is
    /// dropped, and the others are not delayed.
    pub(crate) fn broadcast(&self, line: &str) {
        let line = framed(line);
        self.lock()
            .retain(|id, c| match c.queue.try_send(line.clone()) {
                Ok(()) => true,
                Err(mpsc::error::TrySendError::Full(_)) => {
                    tracing::warn!(
                        client = id,
                        "dropping a client that is not reading its reports"
                    );
                    c.stop.cancel();
                    false
                }
                Err(mpsc::error::TrySendError::Closed(_)) => false,
            });
    }

    /// Queues a line for one client; drops it if its queue is full.
    fn send_to(&self, id: u64, line: String) {
        let mut clients = self.lock();
        if let Some(c) = clients.get(&id)
            && c.queue.try_send(framed(&line)).is_err()
        {
            tracing::warn!(
                client = id,
                "dropping a client that is not reading its replies"
            );
            c.stop.cancel();
            clients.remove(&id);
        }
    }
}

/// Accepts clients until `cancel`; each client runs in a task on `tracker`.
pub(crate) async fn serve(
    listener: UnixListener,
    hub: Arc<Hub>,
    cancel: CancellationToken,
    tracker: TaskTracker,
) {
    loop {
        let stream = tokio::select! {
            _ = cancel.cancelled() => return,
            r = listener.accept() => match r {
                Ok((stream, _)) => stream,
                Err(e) => {
                    // Out of descriptors and the like: wait a little rather than spin.
                    tracing::warn!("accepting a client: {e}");
                    tokio::time::sleep(std::time::Duration::from_millis(100)).await;
                    continue;
                }
            },
        };
        let _ = socket2::SockRef::from(&stream).set_send_buffer_size(CLIENT_SEND_BUFFER);
        let (tx, rx) = mpsc::channel(CLIENT_QUEUE);
        let stop = cancel.child_token();
        let id = hub.next_id.fetch_add(1, Ordering::Relaxed);
        let admitted = {
            let mut clients = hub.lock();
            if clients.len() >= hub.max_clients.load(Ordering::Relaxed) {
                false
            } else {
                // The VERSION greeting is the first thing in the queue.
                let _ = tx.try_send(framed(&protocol::version_line()));
                clients.insert(
                    id,
                    Client {
                        queue: tx,
                        stop: stop.clone(),
                    },
                );
                true
            }
        };
        if admitted {
            // SO_PEERCRED: who connected, as the kernel saw it then.
            let peer = stream.peer_cred().ok().map(|c| Peer {
                uid: c.uid(),
                gid: c.gid(),
            });
            tracing::debug!(client = id, ?peer, "client connected");
            tracker.spawn(client(stream, id, peer, hub.clone(), rx, stop));
        } else {
            tracing::warn!(
                "refusing a client: already {} connected (max_clients)",
                hub.clients()
            );
            tracker.spawn(refuse(stream, hub.max_clients.load(Ordering::Relaxed)));
        }
    }
}

/// Tells a client over the limit why, and closes.
async fn refuse(mut stream: UnixStream, max: usize) {
    let line = protocol::error_line(&format!("too many clients (max_clients = {max})")) + "\n";
    let write = async {
        stream.write_all(line.as_bytes()).await?;
        stream.shutdown().await
    };
    let _ = tokio::time::timeout(std::time::Duration::from_secs(1), write).await;
}

/// Request lines, capped at [`MAX_LINE`]; an over-long line or bad UTF-8 becomes an item (to be
/// answered with ERROR) instead of ending the stream as a codec error would.
struct RequestCodec(LinesCodec);

impl Decoder for RequestCodec {
    type Item = Result<String, RequestError>;
    type Error = io::Error;

    fn decode(&mut self, buf: &mut BytesMut) -> io::Result<Option<Self::Item>> {
        match self.0.decode(buf) {
            Ok(line) => Ok(line.map(Ok)),
            Err(LinesCodecError::MaxLineLengthExceeded) => Ok(Some(Err(RequestError::TooLong))),
            Err(LinesCodecError::Io(e)) if e.kind() == io::ErrorKind::InvalidData => {
                Ok(Some(Err(RequestError::Json("not UTF-8".into()))))
            }
            Err(LinesCodecError::Io(e)) => Err(e),
        }
    }
}

/// A client's `reset`: checked, then passed to the daemon. `Ok(false)` when the daemon is
/// no longer taking commands; `Err` says why the client may not.
async fn reset(hub: &Hub, peer: Option<Peer>) -> Result<bool, String> {
    hub.may_reset(peer).await?;
    Ok(hub.commands.send(Command::Reset).await.is_ok())
}

async fn client(
    stream: UnixStream,
    id: u64,
    peer: Option<Peer>,
    hub: Arc<Hub>,
    mut queue: mpsc::Receiver<Line>,
    stop: CancellationToken,
) {
    let socket = match ClientSocket::new(stream) {
        Ok(s) => s,
        Err(e) => {
            tracing::warn!(client = id, "a client's socket: {e}");
            hub.lock().remove(&id);
            return;
        }
    };
    let mut requests = FramedRead::new(
        socket.reader(),
        RequestCodec(LinesCodec::new_with_max_length(MAX_LINE)),
    );
    // A refused reset is logged once a client: one that repeats it must not flood the journal.
    let mut refused = false;
    // The sample stream, once asked for; its lines are made here, only when the socket has
    // taken the last ones.
    let mut samples: Option<Reader> = None;
    let mut lines = Vec::new();
    let mut next_write = tokio::time::Instant::now();
    loop {
        // Reports and replies first: a sample reader's reports keep the rule of every client's.
        tokio::select! {
            biased;
            _ = stop.cancelled() => break,
            line = queue.recv() => {
                let Some(line) = line else { break };
                // The write itself can block on a client that does not read; it must still end
                // when the client is dropped or the daemon stops.
                tokio::select! {
                    _ = stop.cancelled() => break,
                    r = socket.write_all(line.as_bytes()) => if r.is_err() { break },
                }
            }
            req = requests.next() => {
                let reply = match req {
                    None | Some(Err(_)) => break,
                    Some(Ok(line)) => line.and_then(|l| protocol::parse_request(&l)),
                };
                let reply = match reply {
                    Ok(Request::Poll) => protocol::latitude_line(&hub.snapshot.borrow(), SystemTime::now()),
                    // The check reads the user and group databases, which may hang (a remote
                    // NSS); the daemon's command queue may be full. Neither may keep the client
                    // from stopping.
                    Ok(Request::Reset) => {
                        let done = tokio::select! {
                            _ = stop.cancelled() => break,
                            r = reset(&hub, peer) => r,
                        };
                        match done {
                            Ok(true) => protocol::ack_line("reset"),
                            Ok(false) => break,
                            Err(why) => {
                                if !refused {
                                    tracing::info!(client = id, "{why}");
                                    refused = true;
                                }
                                protocol::error_line(&why)
                            }
                        }
                    }
                    Ok(Request::Samples(sub)) => {
                        if let Some(old) = samples.take().filter(|r| r.lost() > 0) {
                            tracing::info!(client = id, "sample reader lost {} samples", old.lost());
                        }
                        samples = sub.map(|sub| Reader::new(&hub.samples, sub));
                        tracing::debug!(client = id, ?sub, "sample stream");
                        protocol::ack_line("samples")
                    }
                    Err(e) => protocol::error_line(&e.to_string()),
                };
                hub.send_to(id, reply);
            }
            () = async { samples.as_ref().expect("only with a reader").due(next_write).await }, if samples.is_some() => {
                next_write = tokio::time::Instant::now() + samples::GAP;
                let reader = samples.as_mut().expect("only with a reader");
                let lost = reader.lost();
                lines.clear();
                reader.next_lines(&mut lines);
                hub.samples_lost.fetch_add(reader.lost() - lost, Ordering::Relaxed);
                if reader.lost() > lost && lost == 0 {
                    // Once a subscription: the count goes on in its lines.
                    tracing::info!(client = id, "a sample reader is behind: it loses the oldest samples");
                }
                tokio::select! {
                    _ = stop.cancelled() => break,
                    r = socket.write_all(&lines) => if r.is_err() { break },
                }
            }
        }
    }
    if let Some(r) = samples.filter(|r| r.lost() > 0) {
        tracing::info!(client = id, "sample reader lost {} samples", r.lost());
    }
    hub.lock().remove(&id);
    tracing::debug!(client = id, "client gone");
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    #[tokio::test]
    async fn hygiene() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.sock");
        let (listener, file) = bind(&path, 0o640).unwrap();
        let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o640);
        // Live: refused.
        assert!(matches!(bind(&path, 0o640), Err(BindError::InUse(_))));
        drop(listener);
        // Stale (the file stays, nobody listens): replaced.
        drop(file);
        std::os::unix::net::UnixListener::bind(&path)
            .map(drop)
            .unwrap();
        let (_l2, file2) = bind(&path, 0o600).unwrap();
        drop(file2);
        assert!(!path.exists());
        // Not a socket: refused, and left alone.
        std::fs::write(&path, b"precious").unwrap();
        assert!(matches!(
            bind(&path, 0o600),
            Err(BindError::NotASocket(_, "a regular file"))
        ));
        assert_eq!(std::fs::read(&path).unwrap(), b"precious");
        // A live datagram socket: not a stale one, not ours.
        std::fs::remove_file(&path).unwrap();
        let other = std::os::unix::net::UnixDatagram::bind(&path).unwrap();
        assert!(matches!(bind(&path, 0o600), Err(BindError::Foreign { .. })));
        drop(other);
        // Once nobody holds it, a stream connect is refused: stale, replaced.
        let (_l3, file3) = bind(&path, 0o600).unwrap();
        drop(file3);
    }

    #[test]
    fn request_codec_survives_long_lines_and_bad_utf8() {
        let mut c = RequestCodec(LinesCodec::new_with_max_length(MAX_LINE));
        let mut buf = BytesMut::new();
        buf.extend_from_slice(&vec![b'x'; 10_000]);
        buf.extend_from_slice(b"\n{\"cmd\":\"poll\"}\n\xff\xfe\n");
        let mut items = Vec::new();
        while let Some(item) = c.decode(&mut buf).unwrap() {
            items.push(item);
        }
        assert_eq!(
            items,
            vec![
                Err(RequestError::TooLong),
                Ok("{\"cmd\":\"poll\"}".to_string()),
                Err(RequestError::Json("not UTF-8".into()))
            ]
        );
    }

    proptest::proptest! {
        /// Any bytes, cut anywhere: the codec yields lines, each parsed to a request or an
        /// error (never a panic), and never holds more than one capped line and one chunk.
        #[test]
        fn any_bytes_give_requests_or_errors_and_a_capped_buffer(
            bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..20_000),
            cuts in proptest::collection::vec(1usize..3000, 1..20),
        ) {
            let mut c = RequestCodec(LinesCodec::new_with_max_length(MAX_LINE));
            let mut buf = BytesMut::new();
            let (mut at, mut k) = (0, 0);
            let newlines = bytes.iter().filter(|&&b| b == b'\n').count();
            let mut items = 0;
            while at < bytes.len() {
                let end = (at + cuts[k % cuts.len()]).min(bytes.len());
                buf.extend_from_slice(&bytes[at..end]);
                while let Some(item) = c.decode(&mut buf).unwrap() {
                    items += 1;
                    if let Ok(line) = item {
                        let _ = protocol::parse_request(&line);
                    }
                }
                proptest::prop_assert!(buf.len() <= MAX_LINE + 3000, "{} bytes held", buf.len());
                (at, k) = (end, k + 1);
            }
            // One item per line ended, whatever was in it, and one for an over-long line that
            // has not ended yet.
            proptest::prop_assert!(items == newlines || items == newlines + 1, "{items} items, {newlines} lines");
        }
    }
}
