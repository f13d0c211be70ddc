"""A wrist F/T sensor over the network: ATI Net F/T's Raw Data Transfer (RDT) over UDP.

Why RDT: it is the streaming interface of ATI's Net F/T and Axia boxes (the most common
research F/T sensors, the Mini45 of the paper among them) and several other makers copy it;
it is documented in ATI's Net F/T manual (9620-05-NET FT, section "RDT"), needs no library and
streams at up to 7 kHz, one UDP datagram per sample.

The protocol, all integers big-endian:

* request to the sensor's UDP port 49152, 8 bytes: ``uint16 0x1234`` (header),
  ``uint16 command`` (0 stop, 2 start real-time streaming, 0x42 set software bias),
  ``uint32 sample_count`` (0: until stopped);
* each sample, 36 bytes (a datagram of another length is dropped and counted): ``uint32
  rdt_sequence`` (the datagram counter), ``uint32 ft_sequence`` (the sensor's internal
  sample counter), ``uint32 status`` (0: healthy), ``int32 Fx, Fy, Fz, Tx, Ty, Tz`` in
  counts. Force = counts / counts_per_force (N),
  torque = counts / counts_per_torque (N m); both numbers belong to the sensor's calibration
  (its web page or ``netftapi2.xml``: ``cfgcpf``, ``cfgcpt``; 1e6 on most Net F/T set up in
  N and N m).

Sign: the sensor reports the load the tool side applies to it, in the sensor's frame S. That
is minus the wrench the robot applies to the held object (docs/franka.md).

:class:`NetFTClient` streams and keeps the newest sample (``poll``, non-blocking), counts lost
datagrams (gaps in ``rdt_sequence``), datagrams out of order, malformed ones and samples with
a non-zero status. A jump of the sequence that no loss explains (more than ``MAX_GAP``
forward, or backward) is not followed: one corrupt datagram must not make every later one
look old. ``RESYNC`` consecutive datagrams that continue each other there are a restarted
stream, which is then followed (counted in ``resyncs``).

A sample with a non-zero ``status`` is one the sensor itself marks faulty (ATI's RDT status
word: a saturated gauge, a hardware or configuration error, a sample taken while the box
re-initialises; the manual's status bits say which): its counts are not a wrench. The client
takes it as a new sample (``seq``, ``status`` and ``t_received`` move on, ``bad_status``
counts it) with ``wrench`` all NaN: a reading that is there but unusable, not a silent
sensor. odv's control cycle refuses a NaN reading at its boundary (odv.cycle: the observer
and the virtual model hold, the controller gives its safe output, ``bad_samples`` counts it);
under the supervisor it is the fault ``ft_nonfinite``, which stops the robot and holds it for
as long as the sensor flags its samples (odv.safety). The next healthy sample is used again
(the supervisor recovers after ``recovery_time`` of healthy samples); the driver's tare takes
healthy samples only (odv.driver.loop).

:class:`NetFTEmulator` is a sensor on 127.0.0.1 that streams what it is given (``publish``),
for tests and for the simulated scene (odv.driver.franky_scene).
"""

from __future__ import annotations

import dataclasses
import select
import socket
import struct
import threading
import time
import urllib.parse

import numpy as np

from odv import validation as val
from odv.errors import ParameterError

__all__ = ["NetFTClient", "NetFTEmulator", "NetFTConfig", "SensorSilent", "RDT_PORT"]

RDT_PORT = 49152
HEADER = 0x1234
CMD_STOP, CMD_START, CMD_BIAS = 0x0000, 0x0002, 0x0042
_REQUEST = struct.Struct(">HHI")
_RECORD = struct.Struct(">III6i")
#: the largest forward jump of rdt_sequence taken as lost datagrams: 9 s at RDT's 7 kHz (a
#: driver stops on a sensor silent for milliseconds); a larger one is not a loss
MAX_GAP = 1 << 16
#: consecutive datagrams continuing each other after a jump: a restarted stream, followed
RESYNC = 3
#: counts per N (or N m): a count coarser than 1 kN or finer than the int32 range over 1 N
#: is no sensor's calibration (a typo: 1e-300 made every reading inf)
COUNTS_RANGE = (1e-3, 2.0**31)
#: the longest wait for the first sample (s)
MAX_TIMEOUT = 60.0


class SensorSilent(RuntimeError):
    """No RDT sample arrived within the timeout."""


@dataclasses.dataclass(frozen=True)
class NetFTConfig:
    """Where the sensor is and how its counts scale: ``netft://HOST[:PORT]?cpf=..&cpt=..``.

    ``counts_per_force`` (counts per N), ``counts_per_torque`` (counts per N m), ``timeout``:
    how long :meth:`NetFTClient.start` waits for the first sample (s).
    """

    host: str
    port: int = RDT_PORT
    counts_per_force: float = 1.0e6
    counts_per_torque: float = 1.0e6
    timeout: float = 0.5

    def __post_init__(self) -> None:
        if not self.host:
            raise ParameterError("host", "must name the sensor", self.host)
        val.host("host", self.host)
        if not (isinstance(self.port, int) and not isinstance(self.port, bool)
                and 0 < self.port < 65536):
            raise ParameterError("port", "must be a UDP port (1-65535)", self.port)
        for name in ("counts_per_force", "counts_per_torque", "timeout"):
            v = getattr(self, name)
            if not (isinstance(v, float | int) and not isinstance(v, bool) and np.isfinite(v)
                    and v > 0):
                raise ParameterError(name, "must be a number > 0", v)
        lo, hi = COUNTS_RANGE
        for name in ("counts_per_force", "counts_per_torque"):
            v = getattr(self, name)
            if not lo <= v <= hi:
                raise ParameterError(name, f"must be in [{lo:g}, {hi:.3g}] counts per unit (a "
                                     "sensor's calibration, e.g. 1e6)", v)
        if self.timeout > MAX_TIMEOUT:
            raise ParameterError("timeout", f"must be <= {MAX_TIMEOUT:g} s", self.timeout)

    @classmethod
    def from_url(cls, url: str) -> NetFTConfig:
        """``netft://192.168.1.1``, ``netft://127.0.0.1:50000?cpf=1000000&cpt=1000000``."""
        try:
            u = urllib.parse.urlsplit(url)
        except ValueError:  # e.g. an unclosed IPv6 bracket
            raise ParameterError("ft", "must be netft://HOST[:PORT][?cpf=N&cpt=N]",
                                 url) from None
        if u.scheme != "netft" or not u.hostname:
            raise ParameterError("ft", "must be netft://HOST[:PORT][?cpf=N&cpt=N]", url)
        q = urllib.parse.parse_qs(u.query)
        unknown = set(q) - {"cpf", "cpt", "timeout"}
        if unknown:
            raise ParameterError("ft", f"unknown option {sorted(unknown)[0]!r} (valid: cpf, "
                                 "cpt, timeout)", url)
        kw = {}
        for key, name in (("cpf", "counts_per_force"), ("cpt", "counts_per_torque"),
                          ("timeout", "timeout")):
            if key in q:
                try:
                    kw[name] = float(q[key][-1])
                except ValueError:
                    raise ParameterError(f"ft: {key}", "must be a number", q[key][-1]) from None
        try:
            port = RDT_PORT if u.port is None else u.port  # :0 is refused, not the default
        except ValueError:
            raise ParameterError("ft", "has an invalid port", url) from None
        return cls(u.hostname, port, **kw)


class NetFTClient:
    """Streams RDT samples from a Net F/T; the newest one is kept.

    After :meth:`start`: ``wrench`` (6, [f; n] in the sensor frame, N and N m, the sensor's
    sign; all NaN for a sample the sensor flags with a non-zero status, module doc), ``seq``
    (its rdt_sequence), ``ft_sequence``, ``status``, ``t_received``
    (``time.perf_counter()`` at its arrival), and the counters ``received``, ``lost``,
    ``out_of_order``, ``bad_status``. :meth:`poll` takes every datagram waiting, without
    blocking; :meth:`wait` blocks for the next one.
    """

    def __init__(self, config: NetFTConfig) -> None:
        self.config = config
        self._scale = np.array([1.0 / config.counts_per_force] * 3
                               + [1.0 / config.counts_per_torque] * 3)
        self._buf = bytearray(64)
        self._sock: socket.socket | None = None
        self.wrench = np.zeros(6)
        self.seq = -1
        self.ft_sequence = 0
        self.status = 0
        self.t_received = 0.0
        self.received = self.lost = self.out_of_order = self.bad_status = 0
        self.malformed = self.resyncs = 0
        self._stray_next, self._stray_run = -1, 0  # the datagrams after a jump

    # ------------------------------------------------------------------ set-up
    def start(self) -> None:
        """Ask the sensor to stream; :class:`SensorSilent` if no sample comes within the
        timeout, ``OSError`` if the address cannot be reached."""
        c = self.config
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.connect((c.host, c.port))
            s.setblocking(False)
            s.send(_REQUEST.pack(HEADER, CMD_START, 0))
        except OSError:
            s.close()
            raise
        self._sock = s
        if not self.wait(c.timeout):
            self.close()
            raise SensorSilent(f"F/T sensor at {c.host}:{c.port} sent no RDT sample within "
                               f"{c.timeout:g} s")

    def bias(self) -> None:
        """The sensor's own software bias (zeroes its reading); odv tares in software instead
        (odv.driver.loop), so this is for users who prefer the sensor's."""
        if self._sock is not None:
            self._sock.send(_REQUEST.pack(HEADER, CMD_BIAS, 0))

    def close(self) -> None:
        """Stop the stream and close the socket (idempotent)."""
        s, self._sock = self._sock, None
        if s is not None:
            try:
                s.send(_REQUEST.pack(HEADER, CMD_STOP, 0))
            except OSError:
                pass
            s.close()

    def __enter__(self) -> NetFTClient:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ streaming
    def poll(self) -> bool:
        """Take every datagram waiting (no blocking); whether a new sample arrived."""
        s = self._sock
        if s is None:
            return False
        new = False
        while True:
            try:
                n = s.recv_into(self._buf)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # e.g. ICMP port unreachable: the sensor went away
                break
            if n != _RECORD.size:
                self.malformed += 1
            elif self._take():
                new = True
        return new

    def wait(self, timeout: float) -> bool:
        """Block up to ``timeout`` s for a new sample; whether one arrived."""
        s = self._sock
        if s is None:
            return False
        end = time.perf_counter() + timeout
        while True:
            if self.poll():
                return True
            left = end - time.perf_counter()
            if left <= 0.0:
                return False
            select.select([s], [], [], left)

    def _take(self) -> bool:
        rdt, ft, status, *counts = _RECORD.unpack_from(self._buf)
        if self.seq >= 0:
            gap = (rdt - self.seq) & 0xFFFFFFFF
            if gap == 0 or gap > MAX_GAP:  # a repeat, an older datagram or a jump: dropped,
                run = self._stray_run + 1 if rdt == self._stray_next else 1
                self._stray_next, self._stray_run = (rdt + 1) & 0xFFFFFFFF, run
                if gap == 0 or run < RESYNC:  # unless it is a restarted stream
                    self.out_of_order += 1
                    return False
                self.resyncs += 1
            else:
                self.lost += gap - 1
            self._stray_run = 0
        self.received += 1
        self.seq, self.ft_sequence, self.status = rdt, ft, status
        if status != 0:  # the sensor marks the sample faulty: no wrench (module doc)
            self.bad_status += 1
            self.wrench.fill(np.nan)
        else:
            np.multiply(counts, self._scale, out=self.wrench)
        self.t_received = time.perf_counter()
        return True


class NetFTEmulator:
    """An RDT sensor on ``host`` (127.0.0.1 by default; port 0: any free one): answers the
    start/stop/bias requests and streams each wrench given to :meth:`publish` (in the sensor
    frame, the sensor's sign, N and N m) to the client that asked, in counts.

    :meth:`silence` stops it streaming without telling the client (a pulled cable, a crashed
    box); :meth:`close` stops it. ``bias_offset`` is added to every sample (a real sensor's
    offset, which the client's tare must remove).
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 0,
                 counts_per_force: float = 1.0e6, counts_per_torque: float = 1.0e6,
                 bias_offset: np.ndarray | None = None) -> None:
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((host, port))
        self.host, self.port = self._sock.getsockname()
        self._cpf, self._cpt = counts_per_force, counts_per_torque
        self.bias_offset = np.zeros(6) if bias_offset is None else np.asarray(bias_offset, float)
        self._zero = np.zeros(6)
        self._client: tuple[str, int] | None = None
        self._silent = False
        self._rdt = 0
        self._ft = 0
        self.sent = 0
        self._lock = threading.Lock()
        self._running = True
        self._thread = threading.Thread(target=self._serve, name="netft-emulator", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return f"netft://{self.host}:{self.port}?cpf={float(self._cpf)!r}&cpt={float(self._cpt)!r}"

    def _serve(self) -> None:
        while self._running:
            r, _, _ = select.select([self._sock], [], [], 0.05)
            if not r:
                continue
            try:
                data, addr = self._sock.recvfrom(64)
            except OSError:  # e.g. ICMP "port unreachable" after a client went away
                continue
            if len(data) != _REQUEST.size:
                continue
            header, cmd, _count = _REQUEST.unpack(data)
            if header != HEADER:
                continue
            with self._lock:
                if cmd == CMD_START:
                    self._client = addr
                elif cmd == CMD_STOP and addr == self._client:
                    self._client = None

    def publish(self, wrench_S: np.ndarray, status: int = 0) -> None:
        """One sample: the load on the sensor in its frame (N, N m), with the RDT status word
        ``status`` (0: healthy; non-zero: a sample the sensor flags, its counts sent as
        they are)."""
        self._ft += 1
        with self._lock:
            client = None if self._silent else self._client
        if client is None:
            return
        w = np.asarray(wrench_S, dtype=float) + self.bias_offset
        counts = np.rint(w * np.array([self._cpf] * 3 + [self._cpt] * 3)).astype(np.int64)
        counts = np.clip(counts, -(2 ** 31), 2 ** 31 - 1)
        self._rdt = (self._rdt + 1) & 0xFFFFFFFF
        rec = _RECORD.pack(self._rdt, self._ft & 0xFFFFFFFF, status & 0xFFFFFFFF,
                           *(int(c) for c in counts))
        try:
            self._sock.sendto(rec, client)
            self.sent += 1
        except OSError:
            pass

    def skip(self, n: int = 1) -> None:
        """Lose the next n datagrams (their sequence numbers are used up)."""
        self._rdt = (self._rdt + n) & 0xFFFFFFFF

    def silence(self) -> None:
        """Stop streaming, as a sensor whose cable was pulled."""
        with self._lock:
            self._silent = True

    def resume(self) -> None:
        """Stream again after :meth:`silence` (the cable plugged back in)."""
        with self._lock:
            self._silent = False

    @property
    def streaming(self) -> bool:
        with self._lock:
            return self._client is not None and not self._silent

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=1.0)
        self._sock.close()

    def __enter__(self) -> NetFTEmulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
