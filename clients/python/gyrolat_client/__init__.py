"""A subscriber of gyrolatd: its LATITUDE reports from the Unix socket, across daemon restarts.

The protocol (the daemon's docs/INTERFACE.md section 3) is newline-delimited JSON: a VERSION
object on connect, then a LATITUDE report per ``[publish] interval_s``, and ACK or ERROR replies
to the requests ``{"cmd":"poll"}`` and ``{"cmd":"reset"}``. Standard library only.
"""

import json
import logging
import socket
import time

__all__ = [
    "Client",
    "ClientError",
    "Incompatible",
    "Refused",
    "Report",
    "PROTO_MAJOR",
    "DEFAULT_SOCKET",
]

#: The protocol major this client reads; a daemon of another major is refused.
PROTO_MAJOR = 1
#: Where the packaged daemon listens.
DEFAULT_SOCKET = "/run/gyrolat/gyrolat.sock"
#: Longest line of the protocol, bytes, without its newline.
MAX_LINE = 4096
#: The first wait before reconnecting, doubled after each failure up to BACKOFF_MAX, seconds.
BACKOFF_MIN = 0.1
BACKOFF_MAX = 5.0

log = logging.getLogger("gyrolat_client")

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


class _Connection:
    """One connection: the socket and what has been read of the line being read."""

    def __init__(self, path, timeout):
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            self.sock.settimeout(timeout)
            self.sock.connect(path)
        except BaseException:
            self.sock.close()
            raise
        self.buf = b""

    def read(self, timeout):
        """The next message (a dict); OSError when the connection is gone, socket.timeout when
        nothing came in ``timeout`` seconds (None: wait)."""
        self.sock.settimeout(timeout)
        while b"\n" not in self.buf:
            if len(self.buf) > MAX_LINE + 1:
                raise ConnectionError("a line over the protocol's limit")
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError("the daemon closed the connection")
            self.buf += chunk
        line, self.buf = self.buf.split(b"\n", 1)
        try:
            message = json.loads(line)
        except ValueError as e:
            log.warning("unreadable line from the daemon: %s", e)
            return {}
        return message if isinstance(message, dict) else {}

    def send(self, cmd):
        self.sock.sendall(json.dumps({"cmd": cmd}).encode() + b"\n")

    def close(self):
        self.sock.close()


class Client:
    """A subscription to gyrolatd at ``path``. ``timeout`` bounds a request's wait for its answer
    and a new connection's wait for the daemon's VERSION, seconds.

    ``reports()`` yields the reports for as long as it is iterated, reconnecting across daemon
    restarts; only the first connection's failure is raised (a wrong path, a user not in group
    gyrolat), and ``Incompatible``.
    """

    def __init__(self, path=DEFAULT_SOCKET, timeout=10.0):
        self.path = str(path)
        self.timeout = timeout
        #: The daemon's VERSION object, from the latest connection.
        self.version = None
        #: How many times the client has reconnected.
        self.reconnects = 0
        self._conn = None
        self._queued = []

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
                yield Report(message)
            elif kind == "ERROR":
                log.warning("gyrolatd says: %s", message.get("message"))

    def _request(self, cmd, answer):
        conn = self._connected()
        deadline = time.monotonic() + self.timeout
        try:
            conn.send(cmd)
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise socket.timeout("no answer to {!r} within {} s".format(cmd, self.timeout))
                result = answer(conn.read(left))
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
                return Report(m)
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
                self._queued.append(Report(m))
            return None

        self._request("reset", answer)
