"""A subscriber of gyrolatd: its LATITUDE reports from the Unix socket, across daemon restarts,
and, for a client that asks, the calibrated IMU samples the daemon reads.

The protocol (the daemon's docs/INTERFACE.md section 3) is newline-delimited JSON: a VERSION
object on connect, then a LATITUDE report per ``[publish] interval_s``, and ACK or ERROR replies
to the requests ``{"cmd":"poll"}``, ``{"cmd":"reset"}`` and (protocol 1.4)
``{"cmd":"samples",...}``. Standard library only.

The sample stream, so that the port the daemon owns can still feed a logger or a filter::

    from gyrolat_client import Client
    c = Client("/run/gyrolat/gyrolat.sock")
    for s in c.samples(decimate=10):
        print(s.seq, s.time_ns, *s.gyro, *s.accel, ",".join(s.invalid), flush=True)

Each Sample has ``seq`` (the device's samples counted from 0 in this run of the daemon),
``time_ns`` (system clock, ns since the Unix epoch), ``device_s`` (the device's clock),
``gyro`` (rad/s) and ``accel`` (m/s^2, +g up at rest), IMU axes after calibration, and
``invalid`` (the names of the channels the device flagged, empty when all are valid).
``client.samples_info`` holds the daemon's latest SAMPLES_INFO (rates, units, noise figures),
``client.report`` the latest LATITUDE report that came meanwhile.

``decimate=N`` sends one sample of every N: ``mode="pick"`` every Nth as it is (its noise per
sample is the device's, so the noise density grows by sqrt(N) as the noise above the new
Nyquist frequency folds in); ``mode="mean"`` the mean of N consecutive samples (per-sample noise
divided by sqrt(N): the same density at the lower rate), and a group with a sample missing is
not sent. Both carry the seq and times of the group's last sample, so ``seq % N == N - 1``.

Two counts of what did not come: ``client.lost`` is the device's samples (before decimation)
the daemon says it dropped because this client read too slowly (its queue for the client was
full), summed over connections (the daemon counts afresh for each request); ``client.gaps`` is
every sample of this stream (one step of ``decimate`` in seq is one) missing within a run of the
daemon, whatever the cause: those ``lost``, the device's own lost frames (and the mean groups
they spoil), and those that went by while the client reconnected. Across a daemon restart seq
starts again and nothing is counted.
"""

import collections
import json
import logging
import operator
import socket
import time

__all__ = [
    "Client",
    "ClientError",
    "Incompatible",
    "Refused",
    "Report",
    "Sample",
    "CHANNELS",
    "PROTO_MAJOR",
    "DEFAULT_SOCKET",
]

#: The protocol major this client reads; a daemon of another major is refused.
PROTO_MAJOR = 1
#: Where the packaged daemon listens.
DEFAULT_SOCKET = "/run/gyrolat/gyrolat.sock"
#: Longest line of the protocol, bytes, without its newline, but for the sample stream's.
MAX_LINE = 4096
#: Longest SAMPLES or SAMPLES_INFO line, bytes, without its newline. The reader takes lines this
#: long of every class: a line's class is only known once it is read whole.
MAX_SAMPLE_LINE = 32768
#: The largest ``decimate`` the daemon takes.
MAX_DECIMATE = 10000
#: The channels of a sample, in the order of the bits of its ``invalid_mask``.
CHANNELS = ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z")
#: The first wait before reconnecting, doubled after each failure up to BACKOFF_MAX, seconds.
BACKOFF_MIN = 0.1
BACKOFF_MAX = 5.0

log = logging.getLogger("gyrolat_client")

_MODES = ("pick", "mean")
# The channel names of each mask a device can send (8 bits; only 6 are channels), made once
# so that a sample's `invalid` costs a lookup.
_INVALID = tuple(
    tuple(name for k, name in enumerate(CHANNELS) if mask >> k & 1) for mask in range(256)
)

# The LATITUDE fields of protocol 1.3: those an older daemon leaves out read as None.
_FIELDS = (
    "class time status lat_deg lat_dms sigma_deg sigma_floor_deg converged_by waited_out "
    "window_s resumed_s samples eta_s earth_rate_deg_h gravity_m_s2 faults lat_paper_deg "
    "roll_deg pitch_deg heading_deg tilt_sigma_deg heading_sigma_deg sway positions "
    "heading_spread_deg gyro_bias_deg_h gyro_bias_sigma_deg_h advice_turn_deg advice_sigma_deg "
    "advice gyro_residual_deg_h accel_residual_m_s2 frames restored device gnss"
).split()


class ClientError(Exception):
    """Something the daemon said or did that this client cannot go on from by itself."""


class Incompatible(ClientError):
    """The daemon speaks another major version of the protocol."""


class Refused(ClientError):
    """The daemon's ERROR reply to a request (e.g. a reset without the right)."""


class Report:
    """A LATITUDE report: its JSON fields as attributes (``r.status``, ``r.lat_deg``, ...), and
    the object itself as ``r.raw``. ``class`` is ``r.raw["class"]`` (a Python keyword)."""

    __slots__ = ("raw",)

    def __init__(self, raw):
        self.raw = raw

    def __getattr__(self, name):
        # Only for the report's fields: not `raw` itself (unset while copy or pickle rebuild
        # a Report) nor the dunders they look for.
        if name == "raw" or name.startswith("__"):
            raise AttributeError(name)
        try:
            return self.raw[name]
        except KeyError:
            if name in _FIELDS:
                return None
            raise AttributeError(name) from None

    def __dir__(self):
        return sorted(set(_FIELDS) | set(self.raw) | {"raw"})

    def __eq__(self, other):
        return isinstance(other, Report) and self.raw == other.raw

    def __repr__(self):
        return "Report(status={!r}, lat_deg={!r}, sigma_deg={!r}, time={!r})".format(
            self.status, self.lat_deg, self.sigma_deg, self.time
        )


class Sample:
    """One IMU sample of the daemon's stream: ``seq``, ``time_ns`` (system clock, ns since the
    Unix epoch), ``device_s`` (the device's clock, s, any origin), ``gyro`` (rad/s) and ``accel``
    (m/s^2) as tuples of x, y, z, and ``invalid_mask`` (bit k for ``CHANNELS[k]``), whose names
    ``invalid`` gives: ``("gyro_x",)``, or ``()`` when all channels are valid."""

    # Thousands of these a second: no __dict__.
    __slots__ = ("seq", "time_ns", "device_s", "gyro", "accel", "invalid_mask")

    def __init__(self, seq, time_ns, device_s, gyro, accel, invalid_mask=0):
        self.seq = seq
        self.time_ns = time_ns
        self.device_s = device_s
        self.gyro = tuple(gyro)
        self.accel = tuple(accel)
        self.invalid_mask = invalid_mask

    @property
    def invalid(self):
        """The names of the channels flagged invalid, in the order of CHANNELS."""
        mask = self.invalid_mask
        if 0 <= mask < len(_INVALID):
            return _INVALID[mask]
        return tuple(name for k, name in enumerate(CHANNELS) if mask >> k & 1)

    def _key(self):
        return (self.seq, self.time_ns, self.device_s, self.gyro, self.accel, self.invalid_mask)

    def __eq__(self, other):
        if not isinstance(other, Sample):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self):
        return hash(self._key())

    def __repr__(self):
        return (
            "Sample(seq={!r}, time_ns={!r}, device_s={!r}, gyro={!r}, accel={!r}, invalid={!r})"
        ).format(self.seq, self.time_ns, self.device_s, self.gyro, self.accel, self.invalid)


def _ints(v, n):
    # `type is int`: a JSON true or 1.0 is not a count of nanoseconds.
    return type(v) is list and len(v) == n and all(type(x) is int for x in v)


def _floats(v, n):
    """The n numbers of v as floats (a JSON null as NaN), or None if v is not that."""
    if type(v) is not list or len(v) != n:
        return None
    if not all(type(x) is float or type(x) is int or x is None for x in v):
        return None
    return [float("nan") if x is None else float(x) for x in v]


def _batch(m):
    """The samples of a SAMPLES line, or None when its fields do not fit its ``n`` (a line not
    written by a gyrolatd): checked whole first, so that a bad line yields nothing."""
    n, seq, step = m.get("n"), m.get("seq"), m.get("step")
    t, dev = m.get("time_ns"), m.get("device_s")
    lost = m.get("lost", 0)
    if not (
        type(n) is int
        and n > 0
        and type(seq) is int
        and type(step) is int
        and step > 0
        and type(t) is int
        and type(dev) in (int, float)
        and type(lost) is int
        and lost >= 0
    ):
        return None
    time_steps, device_steps = m.get("time_step_ns"), m.get("device_step_ns")
    invalid = m.get("invalid")
    if not (_ints(time_steps, n - 1) and _ints(device_steps, n - 1) and _ints(invalid, n)):
        return None
    if min(invalid) < 0:
        return None
    gyro, accel = _floats(m.get("gyro"), 3 * n), _floats(m.get("accel"), 3 * n)
    if gyro is None or accel is None:
        return None
    samples = []
    device_ns = 0
    for i in range(n):
        if i:
            t += time_steps[i - 1]
            device_ns += device_steps[i - 1]
        j = 3 * i
        samples.append(
            Sample(
                seq + i * step,
                t,
                # The daemon's own sum: the first time plus the integer steps, once scaled.
                dev + device_ns * 1e-9,
                gyro[j : j + 3],
                accel[j : j + 3],
                invalid[i],
            )
        )
    return samples


class _Connection:
    """One connection: the socket and the bytes read and not yet taken as lines."""

    def __init__(self, path, timeout):
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            self.sock.settimeout(timeout)
            self.sock.connect(path)
        except BaseException:
            self.sock.close()
            raise
        # The lines are taken from `buf` at `start` without moving the rest: a 64 KiB read may
        # hold many lines, and copying the tail for each would be quadratic. `scanned` is how
        # far past `start` is known to hold no newline, so that a long line is searched once.
        self.buf = bytearray()
        self.start = 0
        self.scanned = 0

    def read(self, timeout):
        """The next message (a dict); OSError when the connection is gone, socket.timeout when
        nothing came in ``timeout`` seconds (None: wait). Any line may be up to MAX_SAMPLE_LINE
        bytes; a longer one ends the connection."""
        self.sock.settimeout(timeout)
        buf = self.buf
        while True:
            end = buf.find(b"\n", self.start + self.scanned)
            if end >= 0:
                break
            self.scanned = len(buf) - self.start
            if self.scanned > MAX_SAMPLE_LINE:
                raise ConnectionError("a line over the protocol's limit")
            if self.start:
                # Only the cut line is left: to the front with it, at most one line per read.
                del buf[: self.start]
                self.start = 0
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError("the daemon closed the connection")
            buf += chunk
        # Whole lines are held to the limit as well, so that how the bytes came does not matter.
        if end - self.start > MAX_SAMPLE_LINE:
            raise ConnectionError("a line over the protocol's limit")
        line = buf[self.start : end]
        self.start, self.scanned = end + 1, 0
        try:
            message = json.loads(line)
        except ValueError as e:
            log.warning("unreadable line from the daemon: %s", e)
            return {}
        return message if isinstance(message, dict) else {}

    def send(self, cmd, **args):
        self.sock.sendall(json.dumps(dict(cmd=cmd, **args)).encode() + b"\n")

    def close(self):
        self.sock.close()


class Client:
    """A subscription to gyrolatd at ``path``. ``timeout`` bounds a request's wait for its answer
    and a new connection's wait for the daemon's VERSION, seconds.

    ``reports()`` yields the reports for as long as it is iterated, reconnecting across daemon
    restarts; only the first connection's failure is raised (a wrong path, a user not in group
    gyrolat), and ``Incompatible``. ``samples()`` does the same for the IMU samples (protocol
    1.4), asking for them again on each new connection.

    Both read the one connection: iterate one of them at a time. ``poll()`` and ``reset()`` may
    be called between two samples; the sample lines they read meanwhile are kept for samples().
    """

    def __init__(self, path=DEFAULT_SOCKET, timeout=10.0):
        self.path = str(path)
        self.timeout = timeout
        #: The daemon's VERSION object, from the latest connection.
        self.version = None
        #: How many times the client has reconnected.
        self.reconnects = 0
        #: The latest LATITUDE report read, as a Report; None until one came. samples() keeps
        #: only this one of the reports that come between the samples.
        self.report = None
        #: The daemon's latest SAMPLES_INFO object (rates, decimation, units, noise figures).
        self.samples_info = None
        #: Samples the daemon dropped because this client read too slowly, over all connections
        #: and requests (each batch's `lost` is its subscription's count so far, from 0).
        self.lost = 0
        #: Samples missing from seq within a run of the daemon, whatever lost them (``lost``
        #: included); see the module's docstring.
        self.gaps = 0
        self._conn = None
        self._queued = []
        # The connection a samples() stream has asked on, and the sample lines poll() or
        # reset() read from it meanwhile.
        self._stream_conn = None
        self._stash = collections.deque()
        # The connection the latest samples request went on.
        self._asked = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        """Closes the connection (the next call opens another)."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def _open(self):
        conn = _Connection(self.path, self.timeout)
        try:
            first = conn.read(self.timeout)
        except BaseException:
            conn.close()
            raise
        if first.get("class") == "ERROR":
            conn.close()
            raise Refused(first.get("message", ""))
        if first.get("class") != "VERSION":
            conn.close()
            raise ConnectionError("the first line from the daemon is not VERSION")
        if first.get("proto_major") != PROTO_MAJOR:
            conn.close()
            raise Incompatible(
                "the daemon speaks protocol {}.x; this client reads {}.x".format(
                    first.get("proto_major"), PROTO_MAJOR
                )
            )
        self._conn, self.version = conn, first

    def _connected(self):
        if self._conn is None:
            self._open()
        return self._conn

    def _reconnect(self):
        """Waits for the daemon and connects again, with backoff, for as long as it takes."""
        wait = BACKOFF_MIN
        while True:
            time.sleep(wait)
            try:
                self._open()
            except Incompatible:
                raise
            except (OSError, ClientError) as e:
                log.debug("gyrolatd at %s not back yet: %s", self.path, e)
                wait = min(wait * 2, BACKOFF_MAX)
                continue
            self.reconnects += 1
            log.warning("reconnected to gyrolatd at %s", self.path)
            return

    def reports(self):
        """Yields each LATITUDE report as a Report, across daemon restarts."""
        self._connected()
        while True:
            while self._queued:
                yield self._queued.pop(0)
            if self._conn is None:
                # A request failed, or close() was called, between two reports.
                self._reconnect()
            try:
                message = self._conn.read(None)
            except OSError as e:
                log.warning("lost gyrolatd at %s (%s); reconnecting", self.path, e)
                self.close()
                self._reconnect()
                continue
            kind = message.get("class")
            if kind == "LATITUDE":
                self.report = Report(message)
                yield self.report
            elif kind == "ERROR":
                log.warning("gyrolatd says: %s", message.get("message"))

    def samples(self, decimate=1, mode="pick"):
        """Yields the daemon's IMU samples as Sample objects, one of every ``decimate`` (1 to
        MAX_DECIMATE) by ``mode`` ("pick" or "mean"), across daemon restarts. Raises ValueError
        for a bad argument at once, and Refused when the daemon refuses the request (a daemon
        older than protocol 1.4). The request goes out when iteration starts; leaving the loop
        stops the stream, so the connection serves reports() again."""
        try:
            # Any integer (a numpy one too), but not True.
            if isinstance(decimate, bool):
                raise TypeError
            decimate = operator.index(decimate)
        except TypeError:
            raise ValueError("decimate is an integer, not {!r}".format(decimate)) from None
        if not 1 <= decimate <= MAX_DECIMATE:
            raise ValueError("decimate is from 1 to {}, not {}".format(MAX_DECIMATE, decimate))
        if mode not in _MODES:
            raise ValueError('mode is "pick" or "mean", not {!r}'.format(mode))
        return self._sample_stream(decimate, mode)

    def _gone(self, e):
        log.warning("lost gyrolatd at %s (%s); reconnecting", self.path, e)
        self.close()

    def _sample_stream(self, decimate, mode):
        self._connected()
        conn = None  # the connection the request went on
        asking = False  # its ACK has not come yet
        stale = False  # the connection had a stream before: lines before the ACK are its
        conn_lost = 0  # the subscription's `lost`: the daemon counts from 0 for each request
        run = None  # the daemon's run, from the connection's SAMPLES_INFO
        last = None  # (run, seq) of the latest sample, for the gaps
        try:
            while True:
                if self._stash:
                    message = self._stash.popleft()
                else:
                    if self._conn is None:
                        # The daemon went, or close() was called, between two samples.
                        self._reconnect()
                    if self._conn is not conn:
                        # A new connection knows nothing of the stream: ask again.
                        conn, asking, run, conn_lost = self._conn, True, None, 0
                        stale, self._asked = self._asked is conn, conn
                        try:
                            conn.send("samples", decimate=decimate, mode=mode)
                        except OSError as e:
                            self._gone(e)
                            continue
                        self._stream_conn = conn
                    try:
                        message = conn.read(None)
                    except OSError as e:
                        self._gone(e)
                        continue
                kind = message.get("class")
                if asking and stale and kind in ("SAMPLES", "SAMPLES_INFO"):
                    # The end of an earlier stream on this connection (its `lost`, its seq).
                    continue
                if kind == "SAMPLES":
                    batch = _batch(message)
                    if batch is None:
                        log.warning("a SAMPLES line whose fields do not fit its n; skipped")
                        continue
                    lost = message.get("lost", 0)
                    if lost > conn_lost:
                        self.lost += lost - conn_lost
                        conn_lost = lost
                    first = batch[0].seq
                    if last is not None and run is not None and last[0] == run:
                        step = message["step"]
                        if first - last[1] > step:
                            self.gaps += (first - last[1]) // step - 1
                        elif first <= last[1]:
                            log.warning("seq went back from %d to %d in one run", last[1], first)
                    last = (run, batch[-1].seq)
                    yield from batch
                elif kind == "LATITUDE":
                    self.report = Report(message)
                elif kind == "SAMPLES_INFO":
                    self.samples_info = message
                    if last is not None and last[0] is not None and message.get("run") != last[0]:
                        log.info("samples of another run of gyrolatd: seq starts again")
                    run = message.get("run")
                    log.debug("gyrolatd's samples: %s", message)
                elif kind == "ACK" and message.get("cmd") == "samples":
                    asking = False
                elif kind == "ERROR":
                    if asking:
                        self._stream_conn = None
                        raise Refused(self._why_not(message.get("message", "")))
                    log.warning("gyrolatd says: %s", message.get("message"))
        finally:
            # Left or closed: the daemon stops sending, so that reports() and the requests do
            # not read through samples nobody wants (best effort; the line may be gone).
            if self._stream_conn is conn:
                self._stream_conn = None
                self._stash.clear()
                if conn is not None and conn is self._conn:
                    try:
                        conn.send("samples", enable=False)
                    except OSError:
                        pass

    def _why_not(self, message):
        minor = (self.version or {}).get("proto_minor")
        if isinstance(minor, int) and minor < 4:
            return "{} (gyrolatd speaks protocol 1.{}; the sample stream is 1.4)".format(
                message, minor
            )
        return message

    def _request(self, cmd, answer):
        conn = self._connected()
        deadline = time.monotonic() + self.timeout
        try:
            conn.send(cmd)
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise socket.timeout("no answer to {!r} within {} s".format(cmd, self.timeout))
                m = conn.read(left)
                if conn is self._stream_conn and m.get("class") in ("SAMPLES", "SAMPLES_INFO"):
                    # A samples() stream is live on this connection: its lines wait for it.
                    self._stash.append(m)
                    continue
                result = answer(m)
                if result is not None:
                    return result
        except socket.timeout:
            raise
        except OSError:
            self.close()
            raise

    def poll(self):
        """Asks for a report now and returns the first one that comes after the request (a
        periodic report already on its way may be it)."""

        def answer(m):
            if m.get("class") == "LATITUDE":
                self.report = Report(m)
                return self.report
            if m.get("class") == "ERROR":
                raise Refused(m.get("message", ""))
            return None

        return self._request("poll", answer)

    def reset(self):
        """Restarts the daemon's averaging; raises Refused with the daemon's reason when it
        refuses. Reports that come meanwhile are kept for reports()."""

        def answer(m):
            kind = m.get("class")
            if kind == "ACK" and m.get("cmd") == "reset":
                return True
            if kind == "ERROR":
                raise Refused(m.get("message", ""))
            if kind == "LATITUDE":
                self.report = Report(m)
                self._queued.append(self.report)
            return None

        self._request("reset", answer)
