//! gyrolat-client: subscribe to `gyrolatd`, the daemon that tells a parked vehicle its latitude
//! from its own IMU, from another Rust program.
//!
//! A [`Subscriber`] connects to the daemon's Unix socket, checks that it speaks the protocol's
//! major version, and yields its `LATITUDE` [`Report`]s (one per `[publish] interval_s`). When
//! the daemon restarts, or the connection drops, it says so with one
//! [`Error::Disconnected`] and reconnects by itself, with a backoff from 0.1 s to 5 s, so a
//! loop over [`Subscriber::next`] keeps going for the life of the vehicle. Fields of a newer
//! daemon are kept in [`Report::extra`], never an error.
//!
//! ```
//! # use tokio::io::{AsyncReadExt, AsyncWriteExt};
//! # #[tokio::main(flavor = "current_thread")]
//! # async fn main() -> Result<(), gyrolat_client::Error> {
//! # // A stand-in for the daemon, so that the example runs: what gyrolatd sends on connect.
//! # let dir = std::env::temp_dir().join(format!("gyrolat-client-doc-{}", std::process::id()));
//! # std::fs::create_dir_all(&dir).unwrap();
//! # let socket = dir.join("gyrolat.sock");
//! # let _ = std::fs::remove_file(&socket);
//! # let listener = tokio::net::UnixListener::bind(&socket).unwrap();
//! # tokio::spawn(async move {
//! #     let (mut s, _) = listener.accept().await.unwrap();
//! #     s.write_all(concat!(
//! #         r#"{"class":"VERSION","release":"0.1.0","proto_major":1,"proto_minor":4}"#, "\n",
//! #         r#"{"class":"LATITUDE","time":"2026-12-22T08:00:00.000Z","status":"converged","#,
//! #         r#""lat_deg":50.4501,"sigma_deg":0.021,"lat_dms":"50°27'00.4\"N","window_s":300.0,"#,
//! #         r#""samples":300000,"faults":[],"frames":{"good":300000,"bad":0,"dropped":0}}"#, "\n",
//! #     ).as_bytes()).await.unwrap();
//! #     let mut rest = Vec::new();
//! #     let _ = s.read_to_end(&mut rest).await;
//! # });
//! # let path = &socket;
//! // The daemon's socket: "/run/gyrolat/gyrolat.sock" under systemd.
//! let mut sub = gyrolat_client::Subscriber::connect(path).await?;
//! println!("gyrolatd {}", sub.version().release);
//! while let Some(report) = sub.next().await {
//!     match report {
//!         Ok(r) => {
//!             let e = &r.estimate;
//!             println!("{} {:?} ± {:?}°", e.status, r.lat_dms, e.sigma_deg);
//!             if e.status == gyrolat_client::Status::Converged {
//!                 break;
//!             }
//!         }
//!         // The daemon restarted, refused a line, or sent something unreadable: the
//!         // subscriber goes on (it reconnects by itself).
//!         Err(e) => eprintln!("gyrolatd: {e}"),
//!     }
//! }
//! # std::fs::remove_dir_all(&dir).unwrap();
//! # Ok(())
//! # }
//! ```
//!
//! A process that may start before the daemon (a service ordered after it, which systemd does
//! not hold back until the socket is there) makes its subscriber with [`Subscriber::waiting`]:
//! the first connection is then waited for as a reconnection is, and
//! [`Subscriber::unreachable`] says why meanwhile.
//!
//! Besides the stream, [`Subscriber::poll`] asks for a report now and [`Subscriber::reset`]
//! restarts the daemon's averaging (which the daemon grants only to root, its own user and the
//! members of its `[publish] control_group`). The protocol itself is in the daemon's
//! `docs/INTERFACE.md` §3; [`gyrolat_proto`] holds its types.
#![warn(missing_docs, unreachable_pub)]

#[cfg(feature = "bridge")]
pub mod bridge;
mod cadence;
pub use cadence::{Cadence, SILENT_AFTER};
pub use gyrolat_proto::{
    self as proto, ConvergedBy, Decimation, Estimate, Fault, Faults, Frames, ImuSample,
    PROTO_MAJOR, RestoredReport, SampleBatch, SamplesInfo, Status, Version,
};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};
use tokio::net::UnixStream;
use tokio::net::unix::{OwnedReadHalf, OwnedWriteHalf};

/// A `LATITUDE` report: the estimate (`r.estimate.status`, `r.estimate.lat_deg`,
/// `r.estimate.sigma_deg`, …), its time, the frame counts, and the fields this version does not
/// know in `r.extra`.
pub type Report = gyrolat_proto::Latitude;

/// The first wait before reconnecting; doubled after each failed attempt.
pub const BACKOFF_MIN: Duration = Duration::from_millis(100);
/// The longest wait between two attempts to reconnect.
pub const BACKOFF_MAX: Duration = Duration::from_secs(5);
/// How long a request ([`Subscriber::poll`], [`Subscriber::reset`]) waits for its answer, and a
/// new connection for the daemon's `VERSION` (under socket activation the kernel accepts before
/// the daemon runs).
pub const TIMEOUT: Duration = Duration::from_secs(10);

/// What can go wrong. Only [`Error::Connect`] (from [`Subscriber::connect`]) and
/// [`Error::Incompatible`] end a subscription; after any other, [`Subscriber::next`] goes on.
#[derive(Debug)]
pub enum Error {
    /// The socket could not be reached, or the daemon did not greet.
    Connect {
        /// The socket.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The daemon speaks another major version of the protocol: this client cannot read it.
    Incompatible {
        /// The daemon's `proto_major`.
        proto_major: u32,
    },
    /// The connection dropped (the daemon stopped or restarted); the next call reconnects.
    Disconnected(std::io::Error),
    /// A line from the daemon that is not a message this version can read.
    Parse(serde_json::Error),
    /// The daemon's `ERROR` reply: a request refused (a `reset` without the right), or the
    /// connection refused (`max_clients`).
    Server(String),
    /// No answer to a request within [`TIMEOUT`].
    Timeout,
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Error::Connect { path, source } => {
                write!(f, "cannot subscribe at {}: {source}", path.display())?;
                if source.kind() == std::io::ErrorKind::PermissionDenied {
                    f.write_str(" (subscribers join group gyrolat)")?;
                }
                Ok(())
            }
            Error::Incompatible { proto_major } => write!(
                f,
                "the daemon speaks protocol {proto_major}.x; this client reads {PROTO_MAJOR}.x"
            ),
            Error::Disconnected(e) => write!(f, "disconnected ({e}); reconnecting"),
            Error::Parse(e) => write!(f, "unreadable line from the daemon: {e}"),
            Error::Server(m) => write!(f, "the daemon says: {m}"),
            Error::Timeout => write!(f, "no answer within {} s", TIMEOUT.as_secs()),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Connect { source, .. } | Error::Disconnected(source) => Some(source),
            Error::Parse(e) => Some(e),
            _ => None,
        }
    }
}

/// One message from the daemon.
enum Message {
    Version(Version),
    Report(Box<Report>),
    SamplesInfo(Box<SamplesInfo>),
    Samples(Box<SampleBatch>),
    Ack(String),
    Error(String),
    /// A class this version does not know: ignored.
    Other,
}

impl Message {
    fn parse(line: &[u8]) -> Result<Message, serde_json::Error> {
        let v: serde_json::Value = serde_json::from_slice(line)?;
        let text = |key: &str| {
            v.get(key)
                .and_then(|m| m.as_str())
                .unwrap_or("")
                .to_string()
        };
        Ok(match v.get("class").and_then(|c| c.as_str()) {
            Some("VERSION") => Message::Version(serde_json::from_value(v)?),
            Some("LATITUDE") => Message::Report(Box::new(serde_json::from_value(v)?)),
            Some("SAMPLES_INFO") => Message::SamplesInfo(Box::new(serde_json::from_value(v)?)),
            Some("SAMPLES") => Message::Samples(Box::new(serde_json::from_value(v)?)),
            Some("ACK") => Message::Ack(text("cmd")),
            Some("ERROR") => Message::Error(text("message")),
            _ => Message::Other,
        })
    }
}

/// A connection: its halves, and the line being read.
struct Conn {
    reader: BufReader<OwnedReadHalf>,
    writer: OwnedWriteHalf,
    line: Vec<u8>,
}

impl Conn {
    /// The next line's message; an I/O error when the connection is no longer usable.
    /// Cancel-safe: a line cut short by a dropped future goes on at the next call.
    async fn read(&mut self) -> std::io::Result<Result<Message, serde_json::Error>> {
        use std::io::{Error, ErrorKind};
        // One byte over the longest line (the sample stream's), and its newline, so that a
        // longer line is seen.
        let limit = gyrolat_proto::MAX_SAMPLE_LINE + 2;
        let room = limit.saturating_sub(self.line.len()) as u64;
        let n = (&mut self.reader)
            .take(room)
            .read_until(b'\n', &mut self.line)
            .await?;
        if self.line.last() != Some(&b'\n') {
            let why = if self.line.len() >= limit {
                "a line over the protocol's limit"
            } else if n == 0 && self.line.is_empty() {
                "the daemon closed the connection"
            } else {
                "the daemon closed the connection mid-line"
            };
            return Err(Error::new(ErrorKind::UnexpectedEof, why));
        }
        let message = Message::parse(&self.line[..self.line.len() - 1]);
        self.line.clear();
        Ok(message)
    }

    async fn send(&mut self, request: &str) -> std::io::Result<()> {
        self.writer
            .write_all(format!("{request}\n").as_bytes())
            .await
    }
}

/// Connects and reads the greeting.
async fn open(path: &Path) -> Result<(Conn, Version), Error> {
    use std::io::{Error as Io, ErrorKind};
    let connect = |source| Error::Connect {
        path: path.to_path_buf(),
        source,
    };
    let stream = UnixStream::connect(path).await.map_err(connect)?;
    let (r, w) = stream.into_split();
    let mut conn = Conn {
        reader: BufReader::new(r),
        writer: w,
        line: Vec::new(),
    };
    let first = tokio::time::timeout(TIMEOUT, conn.read())
        .await
        .map_err(|_| connect(Io::new(ErrorKind::TimedOut, "no VERSION from the daemon")))?
        .map_err(connect)?;
    match first {
        Ok(Message::Version(v)) if v.proto_major == PROTO_MAJOR => Ok((conn, v)),
        Ok(Message::Version(v)) => Err(Error::Incompatible {
            proto_major: v.proto_major,
        }),
        Ok(Message::Error(m)) => Err(Error::Server(m)),
        Ok(_) => Err(connect(Io::new(
            ErrorKind::InvalidData,
            "the first line is not VERSION",
        ))),
        Err(e) => Err(Error::Parse(e)),
    }
}

/// A subscription to `gyrolatd`'s reports. See the [crate] documentation.
pub struct Subscriber {
    path: PathBuf,
    conn: Option<Conn>,
    version: Version,
    /// Reports that came while a request waited for its answer, next out of [`Self::next`].
    queued: VecDeque<Report>,
    backoff: Duration,
    /// The longest wait between two attempts ([`BACKOFF_MAX`] unless set).
    backoff_max: Duration,
    /// When the next attempt to reconnect is due: kept across calls, so that a caller that
    /// drops [`Self::next`] (a timeout around it) does not start the wait again each time.
    next_attempt: Option<tokio::time::Instant>,
    reconnects: u64,
    /// A connection has been made (a [`Self::waiting`] subscriber has none at first): the
    /// next one is a reconnection.
    connected_once: bool,
    /// Why the latest attempt to reach the daemon failed, while none has succeeded since.
    unreachable: Option<Error>,
    /// Set after [`Error::Incompatible`]: nothing more to read.
    ended: bool,
    /// The connection (by [`Self::reconnects`]) a [`Samples`] asked the stream on, to be
    /// stopped once it is gone.
    streaming: Option<u64>,
}

impl std::fmt::Debug for Subscriber {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Subscriber")
            .field("path", &self.path)
            .field("connected", &self.conn.is_some())
            .field("version", &self.version)
            .field("reconnects", &self.reconnects)
            .field("unreachable", &self.unreachable)
            .finish()
    }
}

impl Subscriber {
    /// Connects to the daemon's socket at `path` and reads its `VERSION`. Fails when the socket
    /// cannot be reached (a wrong path, or a user not in group `gyrolat`), or when the daemon
    /// speaks another major version; later losses are reconnected by [`Self::next`].
    pub async fn connect(path: impl AsRef<Path>) -> Result<Subscriber, Error> {
        let mut sub = Subscriber::waiting(path);
        let (conn, version) = open(&sub.path).await?;
        (sub.conn, sub.version) = (Some(conn), version);
        (sub.next_attempt, sub.connected_once) = (None, true);
        Ok(sub)
    }

    /// A subscriber to the daemon's socket at `path` that connects at its first call (of
    /// [`Self::next`] or a [`Samples`]'), at once if the daemon is there, and otherwise waits
    /// for it as a reconnection does (the same backoff, as long as it takes): for a process that
    /// may start before the daemon. Meanwhile [`Self::unreachable`] says why it is waiting, and
    /// [`Self::version`] is empty (`proto_major` 0).
    pub fn waiting(path: impl AsRef<Path>) -> Subscriber {
        Subscriber {
            path: path.as_ref().to_path_buf(),
            conn: None,
            version: Version {
                class: String::new(),
                release: String::new(),
                proto_major: 0,
                proto_minor: 0,
            },
            queued: VecDeque::new(),
            backoff: BACKOFF_MIN,
            backoff_max: BACKOFF_MAX,
            next_attempt: Some(tokio::time::Instant::now()),
            reconnects: 0,
            connected_once: false,
            unreachable: None,
            ended: false,
            streaming: None,
        }
    }

    /// Whether a connection to the daemon is open now.
    pub fn is_connected(&self) -> bool {
        self.conn.is_some()
    }

    /// Why the latest attempt to reach the daemon failed ([`Error::Connect`]: no socket, a
    /// refused connection, a user not in group `gyrolat`), while no attempt has succeeded since.
    pub fn unreachable(&self) -> Option<&Error> {
        self.unreachable.as_ref()
    }

    /// Caps the wait between two attempts to reconnect at `max` (at least [`BACKOFF_MIN`];
    /// [`BACKOFF_MAX`] by default): a bridge that must be back within a few seconds of the
    /// daemon's return sets it lower.
    pub fn set_backoff_max(&mut self, max: Duration) {
        self.backoff_max = max.max(BACKOFF_MIN);
    }

    /// The daemon's `VERSION`, from the latest connection.
    pub fn version(&self) -> &Version {
        &self.version
    }

    /// How many times the subscriber has reconnected (a [`Self::waiting`] one's first
    /// connection is not a reconnection).
    pub fn reconnects(&self) -> u64 {
        self.reconnects
    }

    /// The next report, or what kept it: `None` only after [`Error::Incompatible`]. A lost
    /// connection gives one [`Error::Disconnected`], and the next call waits for the daemon
    /// (reconnecting with backoff, for as long as it takes).
    pub async fn next(&mut self) -> Option<Result<Report, Error>> {
        if let Some(r) = self.queued.pop_front() {
            return Some(Ok(r));
        }
        if self.ended {
            return None;
        }
        loop {
            if let Err(e) = self.stop_samples().await {
                return Some(Err(e));
            }
            let conn = match &mut self.conn {
                Some(c) => c,
                None => match self.reconnect().await {
                    Ok(c) => c,
                    Err(e) => return Some(Err(e)),
                },
            };
            match conn.read().await {
                Ok(Ok(Message::Report(r))) => return Some(Ok(*r)),
                Ok(Ok(Message::Error(m))) => return Some(Err(Error::Server(m))),
                Ok(Ok(_)) => {}
                Ok(Err(e)) => return Some(Err(Error::Parse(e))),
                Err(e) => {
                    self.conn = None;
                    return Some(Err(Error::Disconnected(e)));
                }
            }
        }
    }

    /// Asks for a report now (`{"cmd":"poll"}`) and returns the first one that comes after the
    /// request is sent (a periodic report already on its way may be it).
    pub async fn poll(&mut self) -> Result<Report, Error> {
        self.request("poll", |m| match m {
            Message::Report(r) => Some(Ok(*r)),
            Message::Error(m) => Some(Err(Error::Server(m))),
            _ => None,
        })
        .await
    }

    /// Restarts the daemon's averaging (`{"cmd":"reset"}`): `Ok` on its `ACK`,
    /// [`Error::Server`] with the daemon's reason when it refuses (a peer that is not root, the
    /// daemon's user, or in its `[publish] control_group`).
    pub async fn reset(&mut self) -> Result<(), Error> {
        let mut reports = Vec::new();
        let answer = self
            .request("reset", |m| match m {
                Message::Ack(cmd) if cmd == "reset" => Some(Ok(())),
                Message::Error(m) => Some(Err(Error::Server(m))),
                Message::Report(r) => {
                    reports.push(*r);
                    None
                }
                _ => None,
            })
            .await;
        self.queued.extend(reports);
        answer
    }

    /// Stops a sample stream that a [`Samples`] now gone asked for on this connection, so that
    /// its lines do not go on coming for nothing (a new connection has none).
    async fn stop_samples(&mut self) -> Result<(), Error> {
        if self.streaming.take() == Some(self.reconnects)
            && let Some(conn) = &mut self.conn
            && let Err(e) = conn.send(r#"{"cmd":"samples","enable":false}"#).await
        {
            self.conn = None;
            return Err(Error::Disconnected(e));
        }
        Ok(())
    }

    /// Sends `{"cmd":cmd}` and reads until `answer` says what came back; reports read on the way
    /// are the callback's to keep or drop.
    async fn request<T>(
        &mut self,
        cmd: &str,
        mut answer: impl FnMut(Message) -> Option<Result<T, Error>>,
    ) -> Result<T, Error> {
        self.stop_samples().await?;
        if self.conn.is_none() {
            let (conn, version) = open(&self.path).await?;
            (self.conn, self.version) = (Some(conn), version);
            self.connected();
        }
        let conn = self.conn.as_mut().expect("connected above");
        let exchange = async {
            conn.send(&format!(r#"{{"cmd":"{cmd}"}}"#)).await?;
            loop {
                if let Ok(m) = conn.read().await?
                    && let Some(a) = answer(m)
                {
                    return Ok(a);
                }
            }
        };
        match tokio::time::timeout(TIMEOUT, exchange).await {
            Ok(Ok(a)) => a,
            Ok(Err(e)) => {
                self.conn = None;
                Err(Error::Disconnected(e))
            }
            Err(_) => Err(Error::Timeout),
        }
    }

    /// The calibrated samples of the daemon's IMU, every one of them: see [`Samples`].
    pub fn samples(&mut self) -> Samples<'_> {
        self.samples_with(1, Decimation::Pick)
    }

    /// Every `decimate`-th sample (1 to [`proto::MAX_DECIMATE`]), picked or the mean of
    /// `decimate` (INTERFACE.md §3, "Samples", says what each does to the noise).
    pub fn samples_with(&mut self, decimate: u32, mode: Decimation) -> Samples<'_> {
        Samples {
            request: format!(
                r#"{{"cmd":"samples","decimate":{decimate},"mode":"{}"}}"#,
                mode.as_str()
            ),
            sub: self,
            asked_on: None,
            awaiting_ack: false,
            pending: VecDeque::new(),
            info: None,
            lost: 0,
            told_lost: 0,
            report: None,
        }
    }

    /// Waits for the daemon and connects again, doubling the wait after each failure.
    async fn reconnect(&mut self) -> Result<&mut Conn, Error> {
        loop {
            let backoff = self.backoff;
            let at =
                *(self.next_attempt).get_or_insert_with(|| tokio::time::Instant::now() + backoff);
            tokio::time::sleep_until(at).await;
            self.next_attempt = None;
            match open(&self.path).await {
                Ok((conn, version)) => {
                    self.backoff = BACKOFF_MIN;
                    self.connected();
                    self.version = version;
                    return Ok(self.conn.insert(conn));
                }
                Err(e @ Error::Incompatible { .. }) => {
                    self.ended = true;
                    return Err(e);
                }
                Err(e) => {
                    self.backoff = (self.backoff * 2).min(self.backoff_max);
                    self.unreachable = Some(e);
                }
            }
        }
    }

    /// Counts a new connection: a reconnection unless it is the first.
    fn connected(&mut self) {
        if self.connected_once {
            self.reconnects += 1;
        }
        self.connected_once = true;
        self.unreachable = None;
    }
}

/// The sample stream of a [`Subscriber`] ([`Subscriber::samples`]): the daemon's calibrated
/// samples one by one, for as long as it is read, across daemon restarts (the request is made
/// again on each new connection; `seq` starts again from 0 in a new run of the daemon, whose
/// [`SamplesInfo::run`] is another). The stream's [`SamplesInfo`] is in [`Self::info`], the
/// latest `LATITUDE` report that came meanwhile in [`Self::report`]. Cancel-safe once its
/// request is written: a `next` cut short while reading loses nothing (one cut short in the
/// request's own write of some 50 bytes may leave a broken line, which the daemon refuses with
/// an `ERROR`). When dropped, the stream is stopped at the subscriber's next call.
pub struct Samples<'a> {
    sub: &'a mut Subscriber,
    request: String,
    /// The connection the request was made on.
    asked_on: Option<u64>,
    /// Its `ACK` has not come yet: sample lines before it are an earlier stream's.
    awaiting_ack: bool,
    pending: VecDeque<ImuSample>,
    info: Option<SamplesInfo>,
    lost: u64,
    /// The connection's own count, as its last line told it.
    told_lost: u64,
    report: Option<Report>,
}

impl std::fmt::Debug for Samples<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Samples")
            .field("request", &self.request)
            .field("info", &self.info)
            .field("lost", &self.lost)
            .finish()
    }
}

impl Samples<'_> {
    /// The next sample, or what kept it: `None` only after [`Error::Incompatible`]. A lost
    /// connection gives one [`Error::Disconnected`], and the next call reconnects and asks
    /// again; a refused request is [`Error::Server`].
    pub async fn next(&mut self) -> Option<Result<ImuSample, Error>> {
        loop {
            if let Some(s) = self.pending.pop_front() {
                return Some(Ok(s));
            }
            if self.sub.ended {
                return None;
            }
            if self.sub.conn.is_none()
                && let Err(e) = self.sub.reconnect().await
            {
                return Some(Err(e));
            }
            let on = self.sub.reconnects;
            let conn = self.sub.conn.as_mut().expect("connected above");
            if self.asked_on != Some(on) {
                if let Err(e) = conn.send(&self.request).await {
                    self.sub.conn = None;
                    return Some(Err(Error::Disconnected(e)));
                }
                (self.asked_on, self.told_lost, self.awaiting_ack) = (Some(on), 0, true);
                self.sub.streaming = Some(on);
                continue;
            }
            match conn.read().await {
                Ok(Ok(Message::Ack(cmd))) if cmd == "samples" => self.awaiting_ack = false,
                // An earlier stream's last lines, on a connection that had one.
                Ok(Ok(Message::Samples(_) | Message::SamplesInfo(_))) if self.awaiting_ack => {}
                Ok(Ok(Message::Samples(b))) => {
                    self.lost += b.lost.saturating_sub(self.told_lost);
                    self.told_lost = self.told_lost.max(b.lost);
                    match b.samples() {
                        Some(samples) => self.pending.extend(samples),
                        None => {
                            let e = "a SAMPLES line whose arrays do not fit its n";
                            return Some(Err(Error::Parse(serde::de::Error::custom(e))));
                        }
                    }
                }
                Ok(Ok(Message::SamplesInfo(i))) => self.info = Some(*i),
                Ok(Ok(Message::Report(r))) => self.report = Some(*r),
                Ok(Ok(Message::Error(m))) => return Some(Err(Error::Server(m))),
                Ok(Ok(_)) => {}
                Ok(Err(e)) => return Some(Err(Error::Parse(e))),
                Err(e) => {
                    self.sub.conn = None;
                    return Some(Err(Error::Disconnected(e)));
                }
            }
        }
    }

    /// The stream's latest `SAMPLES_INFO`: rate, axes, device, noise figures.
    pub fn info(&self) -> Option<&SamplesInfo> {
        self.info.as_ref()
    }

    /// The device's samples (before decimation) the daemon said this reader lost (it did not
    /// read fast enough), over every connection. A device's own losses are not in it: they are
    /// gaps in `seq`, as these are.
    pub fn lost(&self) -> u64 {
        self.lost
    }

    /// The latest `LATITUDE` report that came with the samples.
    pub fn report(&self) -> Option<&Report> {
        self.report.as_ref()
    }

    /// The subscriber the stream reads on (whether it is connected, why not).
    pub fn subscriber(&self) -> &Subscriber {
        self.sub
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio::io::{AsyncBufReadExt, AsyncWriteExt};

    const VERSION: &str = r#"{"class":"VERSION","release":"t","proto_major":1,"proto_minor":4}"#;
    const REPORT: &str = r#"{"class":"LATITUDE","time":"t","status":"converging"}"#;

    /// A stand-in daemon at `path`: greets each connection, sends one report, then hangs up.
    async fn serve_once(listener: &tokio::net::UnixListener) {
        let (mut s, _) = listener.accept().await.unwrap();
        s.write_all(format!("{VERSION}\n{REPORT}\n").as_bytes())
            .await
            .unwrap();
    }

    /// Sample lines that come before the request's `ACK` are an earlier stream's: not handed
    /// out, and their `lost` not counted.
    #[tokio::test(flavor = "current_thread")]
    async fn samples_before_the_ack_are_an_earlier_stream_s() {
        let dir = std::env::temp_dir().join(format!("gyrolat-client-ack-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s.sock");
        let _ = std::fs::remove_file(&path);
        let listener = tokio::net::UnixListener::bind(&path).unwrap();
        let batch = |seq: u64, lost: u64| {
            format!(
                r#"{{"class":"SAMPLES","seq":{seq},"n":1,"step":1,"time_ns":5,"time_step_ns":[],"device_s":1.0,"device_step_ns":[],"gyro":[1,2,3],"accel":[0,0,9.8],"invalid":[0],"lost":{lost}}}"#
            )
        };
        let server = async {
            let (s, _) = listener.accept().await.unwrap();
            let (r, mut w) = s.into_split();
            w.write_all(format!("{VERSION}\n").as_bytes())
                .await
                .unwrap();
            let mut r = BufReader::new(r);
            let mut request = String::new();
            r.read_line(&mut request).await.unwrap();
            assert!(request.contains(r#""cmd":"samples""#), "{request}");
            let lines = [
                batch(999, 7),
                r#"{"class":"ACK","cmd":"samples"}"#.into(),
                batch(0, 0),
                batch(1, 2),
            ];
            for l in lines {
                w.write_all(format!("{l}\n").as_bytes()).await.unwrap();
            }
            let _ = r.read_line(&mut request).await;
        };
        let reader = async {
            let mut sub = Subscriber::connect(&path).await.unwrap();
            let mut samples = sub.samples();
            let a = samples.next().await.unwrap().unwrap();
            let b = samples.next().await.unwrap().unwrap();
            ((a.seq, b.seq), samples.lost())
        };
        let (got, ()) = tokio::join!(reader, server);
        assert_eq!(got, ((0, 1), 2));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A caller that gives `next()` only a short while each time (a timer in its select!) still
    /// reconnects once the daemon is back, though the backoff has grown past that while.
    #[tokio::test(flavor = "current_thread")]
    async fn a_next_cut_short_again_and_again_still_reconnects() {
        let dir = std::env::temp_dir().join(format!("gyrolat-client-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s.sock");
        let _ = std::fs::remove_file(&path);
        let listener = tokio::net::UnixListener::bind(&path).unwrap();
        let server = async {
            serve_once(&listener).await;
            listener
        };
        let (sub, listener) = tokio::join!(Subscriber::connect(&path), server);
        let mut sub = sub.unwrap();
        assert!(sub.next().await.unwrap().is_ok());
        assert!(matches!(
            sub.next().await,
            Some(Err(Error::Disconnected(_)))
        ));
        // The daemon is away for 2 s: the backoff grows to 1.6 s and more.
        drop(listener);
        std::fs::remove_file(&path).unwrap();
        let cut = Duration::from_millis(300);
        let away = tokio::time::Instant::now() + Duration::from_secs(2);
        while tokio::time::Instant::now() < away {
            assert!(tokio::time::timeout(cut, sub.next()).await.is_err());
        }
        let listener = tokio::net::UnixListener::bind(&path).unwrap();
        let back = async {
            for _ in 0..100 {
                if let Ok(Some(r)) = tokio::time::timeout(cut, sub.next()).await {
                    return Some(r);
                }
            }
            None
        };
        let (r, ()) = tokio::join!(back, serve_once(&listener));
        assert!(matches!(r, Some(Ok(_))), "{r:?}");
        assert_eq!(sub.reconnects(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A subscriber made before the daemon is there says why it cannot reach it, waits with
    /// the reconnection's backoff (capped here), and connects once the daemon comes: its first
    /// connection, not a reconnection.
    #[tokio::test(flavor = "current_thread")]
    async fn a_waiting_subscriber_connects_once_the_daemon_comes() {
        let dir = std::env::temp_dir().join(format!("gyrolat-client-wait-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s.sock");
        let _ = std::fs::remove_file(&path);
        let mut sub = Subscriber::waiting(&path);
        sub.set_backoff_max(Duration::from_millis(400));
        assert!(!sub.is_connected() && sub.unreachable().is_none());
        assert_eq!(sub.version().proto_major, 0);
        let cut = Duration::from_millis(300);
        for _ in 0..4 {
            assert!(tokio::time::timeout(cut, sub.next()).await.is_err());
        }
        let why = sub.unreachable().expect("why it waits").to_string();
        assert!(why.contains("s.sock"), "{why}");
        let listener = tokio::net::UnixListener::bind(&path).unwrap();
        let (r, ()) = tokio::join!(
            tokio::time::timeout(Duration::from_secs(2), sub.next()),
            serve_once(&listener)
        );
        assert!(matches!(r, Ok(Some(Ok(_)))), "{r:?}");
        assert!(sub.unreachable().is_none());
        assert_eq!(sub.version().proto_major, 1);
        assert_eq!(sub.reconnects(), 0);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
