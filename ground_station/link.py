"""MAVLink links: one small interface over pymavlink connections, an in-memory pair and a lossy wrapper,
with MAVLink 2 signing on any of them (`Link.sign`).

Every link encodes and decodes with pymavlink's MAVLink 2 class, so both ends of the in-memory pair
parse real frames, exactly as they would off a socket. A link only moves frames; the mission protocol
lives in `ground_station.protocol`.

Every link has a `Clock` (``link.clock``) that the protocol client and the simulated vehicle read
instead of `time.monotonic`. Real links use the wall clock. ``memory_pair(clock=VirtualClock())``
gives a pair on a *virtual* clock: everything runs in the caller's thread, the simulated vehicle is a
`VirtualClock` actor (no thread), frames take ``latency`` virtual seconds, and time jumps to the next
event whenever every party waits. Firmware-true timeouts (ArduPilot's 1 s re-request, 8 s give-up)
then cost no wall time, and a seeded `FaultyLink` gives the same outcome on every run and every
machine, however loaded.
"""

from __future__ import annotations

import collections
import contextlib
import hashlib
import os
import queue
import random
import sys
import threading
import time
from collections.abc import Callable, Collection
from typing import Any

os.environ.setdefault("MAVLINK20", "1")  # mission_type only exists in MAVLink 2

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from missionplanner.errors import MissionPlannerError  # noqa: E402

__all__ = [
    "REAL_CLOCK",
    "Clock",
    "FaultyLink",
    "Link",
    "LinkError",
    "MemoryLink",
    "PymavlinkLink",
    "VirtualClock",
    "memory_pair",
    "mavlink",
    "open_link",
    "signing_key",
]

#: Called with ("tx" | "rx", raw frame bytes, time.time()) for every frame a link moves.
Tap = Callable[[str, bytes, float], None]

# The largest MAVLink 2 frame is 280 bytes; a UDP datagram may carry several.
_READ_SIZE = 65535

# MAVLink 2 signing timestamps count 10 µs units from 2015-01-01 00:00 UTC.
_SIGNING_EPOCH = 1420070400


def signing_key(secret: str) -> bytes:
    """The 32-byte MAVLink 2 signing key for ``secret``.

    64 hex digits are the key itself; anything else is a passphrase, hashed with SHA-256 (as MAVProxy's
    ``signing setup PASSPHRASE`` does), so both ends can be given the same words.

    >>> signing_key("00" * 32) == bytes(32)
    True
    >>> len(signing_key("correct horse battery staple"))
    32
    """
    if not secret:
        raise LinkError("empty MAVLink signing key")
    text = secret.strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    return hashlib.sha256(secret.encode()).digest()


class Clock:
    """The wall clock (`time.monotonic`); `VirtualClock` is the simulated one."""

    virtual = False

    def monotonic(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        time.sleep(max(0.0, seconds))


#: The clock of every real link.
REAL_CLOCK = Clock()


class VirtualClock(Clock):
    """Simulated time for links made by ``memory_pair(clock=...)``, with its actors.

    An actor has ``step(now)`` (handle what has arrived, do what is due) and ``next_wakeup()``
    (virtual time of its next timer, or None). Whoever waits on a virtual link runs the actors; when
    nothing is due, time jumps to the earliest of the actors' wake-ups, the frames in flight and the
    waiter's own deadline. Not thread-safe: use one thread per clock.
    """

    virtual = True

    def __init__(self, start: float = 0.0) -> None:
        self.now = float(start)
        self.actors: list[Any] = []
        self.links: list[MemoryLink] = []
        self._stepping = False

    def monotonic(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.run_until(self.now + max(0.0, seconds))

    def add_actor(self, actor: Any) -> None:
        if actor not in self.actors:
            self.actors.append(actor)

    def remove_actor(self, actor: Any) -> None:
        if actor in self.actors:
            self.actors.remove(actor)

    def step_actors(self) -> None:
        """Let every actor handle what is due now (never re-entered from an actor's own receive)."""
        if self._stepping:
            return
        self._stepping = True
        try:
            for actor in list(self.actors):
                actor.step(self.now)
        finally:
            self._stepping = False

    def next_event(self) -> float | None:
        """The earliest future virtual time anything happens: an actor's timer or a frame's arrival.
        What is already due has had its chance in `step_actors` (or waits for a reader)."""
        now = self.now
        times = [t for t in (a.next_wakeup() for a in self.actors) if t is not None and t > now]
        times += [t for t in (link.next_arrival() for link in self.links) if t is not None and t > now]
        return min(times, default=None)

    def advance(self, deadline: float) -> bool:
        """Jump to the next event if it is no later than ``deadline`` (True), else to ``deadline`` (False)."""
        nxt = self.next_event()
        if nxt is None or nxt > deadline:
            self.now = max(self.now, deadline)
            return False
        self.now = nxt
        return True

    def run_until(self, t: float) -> None:
        """Run the actors until virtual time ``t``."""
        while True:
            self.step_actors()
            if not self.advance(t):
                self.step_actors()
                return


class LinkError(MissionPlannerError):
    """A connection cannot be opened or has failed (bad connection string, port in use, device gone)."""

    exit_code = 10


class Link:
    """A bidirectional MAVLink 2 link: send messages, receive messages with a timeout.

    Subclasses implement `_write` (raw bytes out) and `_read` (raw bytes in, waiting at most
    ``timeout``). Messages are packed and parsed here with pymavlink's own MAVLink class.

    Parameters
    ----------
    source_system, source_component
        The MAVLink identity of this end (stamped into every frame it sends).
    """

    def __init__(self, *, source_system: int, source_component: int) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self.mav.robust_parsing = True  # skip garbage instead of raising, as on a noisy radio
        self._pending: collections.deque[Any] = collections.deque()
        self._taps: list[Tap] = []
        self._send_lock = threading.Lock()
        self.closed = False
        self.clock: Clock = REAL_CLOCK

    def next_event(self) -> float | None:
        """When this end next has something to do by itself (held frames of a `FaultyLink`), or None."""
        return None

    # --- identity ---------------------------------------------------------------------------
    @property
    def source_system(self) -> int:
        return int(self.mav.srcSystem)

    @property
    def source_component(self) -> int:
        return int(self.mav.srcComponent)

    # --- raw hook ---------------------------------------------------------------------------
    def add_tap(self, tap: Tap) -> None:
        """Call ``tap(direction, frame_bytes, unix_time)`` for every frame sent ("tx") or received ("rx")."""
        self._taps.append(tap)

    def _tap(self, direction: str, data: bytes) -> None:
        if self._taps:
            now = time.time()
            for tap in self._taps:
                tap(direction, bytes(data), now)

    # --- signing ----------------------------------------------------------------------------
    def sign(self, key: bytes, *, link_id: int = 0, accept_unsigned: Collection[str] = ("RADIO_STATUS",)) -> None:
        """Sign every frame this end sends with ``key`` (MAVLink 2 signing) and drop received frames
        that are not signed with it, or that replay an old timestamp (duplicates, reordered frames).

        Parameters
        ----------
        key
            32 bytes, the same at both ends (see `signing_key`).
        link_id
            This link's id in the signature (one per physical link of a system).
        accept_unsigned
            Message names taken even unsigned: by default RADIO_STATUS, which telemetry radios inject
            themselves (ArduPilot accepts it unsigned too).
        """
        if len(key) != 32:
            raise LinkError(f"a MAVLink signing key has 32 bytes, not {len(key)}")
        if not 0 <= int(link_id) <= 255:
            raise LinkError(f"signing link id {link_id} is outside 0…255")
        allowed = {getattr(mavlink, f"MAVLINK_MSG_ID_{name}") for name in accept_unsigned}
        s = self.mav.signing
        s.secret_key = bytes(key)
        s.link_id = int(link_id)
        s.sign_outgoing = True
        # our clock bounds the timestamps we accept from a new stream (at most a minute old)
        s.timestamp = max(int(s.timestamp), int((time.time() - _SIGNING_EPOCH) * 100_000))
        s.allow_unsigned_callback = lambda _mav, msg_id: msg_id in allowed

    @property
    def signed(self) -> bool:
        """Whether this end signs its frames and checks the other end's."""
        return self.mav.signing.secret_key is not None

    def signing_problem(self) -> str | None:
        """What the frames received so far say about a signing mismatch, or None if nothing does."""
        s = self.mav.signing
        if not self.signed:
            if s.sig_count:
                return ("the other end signs its frames (MAVLink 2 signing) and may ignore our unsigned ones: "
                        "give the signing key")
            return None
        if s.goodsig_count:
            return None
        if s.badsig_count:
            return f"{s.badsig_count} frame(s) had a signature that does not match our key: is it the same key?"
        if s.reject_count:
            return f"{s.reject_count} unsigned frame(s) dropped: the other end does not sign (no key set there?)"
        return None

    # --- sending ----------------------------------------------------------------------------
    def pack(self, msg: Any) -> bytes:
        """Encode one message as a MAVLink 2 frame with this end's identity and next sequence number."""
        with self._send_lock:
            buf = msg.pack(self.mav)
            self.mav.seq = (self.mav.seq + 1) % 256
        return bytes(buf)

    def send(self, msg: Any) -> None:
        """Send one pymavlink message (build it with ``link.mav.<name>_encode(...)``)."""
        self.send_bytes(self.pack(msg))

    def send_bytes(self, frame: bytes) -> None:
        """Send an already packed frame."""
        if self.closed:
            raise LinkError(f"{self!r} is closed")
        self._tap("tx", frame)
        self._write(frame)

    # --- receiving --------------------------------------------------------------------------
    def recv(self, timeout: float = 0.0) -> Any | None:
        """The next message, or None when none arrives within ``timeout`` seconds."""
        now = self.clock.monotonic
        deadline = now() + max(0.0, timeout)
        while True:
            if self._pending:
                return self._pending.popleft()
            if self.closed:
                return None
            data = self._read(max(0.0, deadline - now()))
            if data:
                self._tap("rx", data)
                msgs = self.mav.parse_buffer(data)
                if msgs:
                    self._pending.extend(m for m in msgs if m.get_type() != "BAD_DATA")
                continue
            if now() >= deadline:
                return None

    def close(self) -> None:
        self.closed = True

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- transport --------------------------------------------------------------------------
    def _write(self, frame: bytes) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _read(self, timeout: float) -> bytes:  # pragma: no cover - abstract
        raise NotImplementedError


class MemoryLink(Link):
    """One end of an in-memory link (see `memory_pair`); thread-safe, byte-exact frames.

    On a `VirtualClock`, frames arrive ``latency`` virtual seconds after they were sent, and waiting
    in `recv` runs the clock's actors and advances virtual time.
    """

    def __init__(self, *, source_system: int, source_component: int, name: str = "memory",
                 clock: VirtualClock | None = None, latency: float = 0.0) -> None:
        super().__init__(source_system=source_system, source_component=source_component)
        self.inbox: queue.Queue[bytes] = queue.Queue()
        self.peer: MemoryLink | None = None
        self.name = name
        self.latency = float(latency)
        self._vclock = clock
        # virtual mode: (arrival time, order, frame), in arrival order
        self._flight: collections.deque[tuple[float, int, bytes]] = collections.deque()
        self._order = 0
        if clock is not None:
            self.clock = clock
            clock.links.append(self)

    def next_arrival(self) -> float | None:
        """Virtual time of the first frame still on its way here (virtual clock only)."""
        now = self._vclock.now if self._vclock is not None else 0.0
        for t, _, _ in self._flight:  # in arrival order: one latency per link
            if t > now:
                return t
        return None

    def _write(self, frame: bytes) -> None:
        peer = self.peer
        if peer is None or peer.closed:
            return
        if self._vclock is not None:
            self._order += 1
            peer._flight.append((self._vclock.now + self.latency, self._order, frame))
        else:
            peer.inbox.put(frame)

    def _pop_due(self) -> bytes:
        assert self._vclock is not None
        if self._flight and self._flight[0][0] <= self._vclock.now:
            return self._flight.popleft()[2]
        return b""

    def _read(self, timeout: float) -> bytes:
        clock = self._vclock
        if clock is not None:
            deadline = clock.now + max(0.0, timeout)
            while True:
                data = self._pop_due()
                if data or clock._stepping:  # an actor's own receive never runs the clock
                    return data
                clock.step_actors()
                data = self._pop_due()
                if data:
                    return data
                if timeout <= 0 or not clock.advance(deadline):
                    return b""
        try:
            return self.inbox.get(timeout=timeout) if timeout > 0 else self.inbox.get_nowait()
        except queue.Empty:
            return b""

    def __repr__(self) -> str:
        return f"MemoryLink({self.name}, sysid={self.source_system})"


def memory_pair(
    *, gcs: tuple[int, int] = (255, 190), vehicle: tuple[int, int] = (1, 1),
    clock: VirtualClock | None = None, latency: float = 0.0,
) -> tuple[MemoryLink, MemoryLink]:
    """Two connected in-memory ends: (ground-station end, vehicle end).

    Parameters
    ----------
    gcs, vehicle
        (system id, component id) of each end; 190 is MAV_COMP_ID_MISSIONPLANNER.
    clock
        A `VirtualClock` to run the pair on simulated time; None = wall clock (threads).
    latency
        One-way delay of every frame, virtual seconds (virtual clock only).

    Examples
    --------
    On the wall clock, each end is read from its own thread (here, both from this one):

    >>> gcs, vehicle = memory_pair()
    >>> gcs.send(gcs.mav.heartbeat_encode(6, 8, 0, 0, 0))
    >>> vehicle.recv(timeout=0.1).get_type()
    'HEARTBEAT'

    On a virtual clock a frame arrives ``latency`` virtual seconds after it was sent, and a wait jumps
    to the next event instead of sleeping:

    >>> clock = VirtualClock()
    >>> a, b = memory_pair(clock=clock, latency=0.05)
    >>> a.send(a.mav.heartbeat_encode(6, 8, 0, 0, 0))
    >>> b.recv(timeout=0.01) is None, b.recv(timeout=1.0).get_type(), round(clock.monotonic(), 3)
    (True, 'HEARTBEAT', 0.05)
    """
    a = MemoryLink(source_system=gcs[0], source_component=gcs[1], name="gcs", clock=clock, latency=latency)
    b = MemoryLink(source_system=vehicle[0], source_component=vehicle[1], name="vehicle", clock=clock,
                   latency=latency)
    a.peer, b.peer = b, a
    return a, b


class PymavlinkLink(Link):
    """A pymavlink connection (``udpin:``, ``udpout:``, ``tcp:``, ``tcpin:``, serial device) as a `Link`.

    pymavlink opens the transport and resolves the address; framing stays here so every kind of
    link packs and parses the same way.
    """

    def __init__(self, url: str, *, source_system: int, source_component: int, baud: int = 57600) -> None:
        super().__init__(source_system=source_system, source_component=source_component)
        self.url = url
        try:
            # pymavlink prints its retries ("[Errno 111] Connection refused sleeping") on stdout, which
            # would break --json: they go to stderr
            with contextlib.redirect_stdout(sys.stderr):
                self.conn = mavutil.mavlink_connection(
                    url, baud=baud, source_system=source_system, source_component=source_component,
                    dialect="ardupilotmega", autoreconnect=False)
        except Exception as exc:  # pymavlink raises OSError, ValueError, SerialException...
            raise LinkError(f"cannot open MAVLink connection {url!r}: {exc}") from exc
        if not hasattr(self.conn, "write") or not hasattr(self.conn, "recv"):
            raise LinkError(f"connection {url!r} is not a live link (a log file?)")

    @property
    def local_address(self) -> tuple[str, int] | None:
        """(host, port) the socket is bound to, e.g. to learn the port of ``udpin:127.0.0.1:0``."""
        port = getattr(self.conn, "port", None)
        try:
            return port.getsockname()  # type: ignore[union-attr]
        except (AttributeError, OSError):
            return None

    def _write(self, frame: bytes) -> None:
        try:
            self.conn.write(frame)
        except OSError as exc:
            raise LinkError(f"cannot write to {self.url!r}: {exc}") from exc

    def _read(self, timeout: float) -> bytes:
        try:
            data = self.conn.recv(_READ_SIZE)
            if not data and timeout > 0:
                self.conn.select(timeout)
                data = self.conn.recv(_READ_SIZE)
        except OSError as exc:
            if self.closed:
                return b""
            raise LinkError(f"cannot read from {self.url!r}: {exc}") from exc
        if isinstance(data, str):  # pymavlink returns "" for "nothing yet"
            return data.encode() if data else b""
        return bytes(data)

    def close(self) -> None:
        if not self.closed:
            super().close()
            try:
                self.conn.close()
            except OSError:
                pass

    def __repr__(self) -> str:
        return f"PymavlinkLink({self.url!r}, sysid={self.source_system})"


_NETWORK_PREFIXES = ("udpin:", "udpout:", "udp:", "udpbcast:", "tcp:", "tcpin:")


def _check_address(url: str) -> None:
    """Refuse a network connection string whose port is not 0…65535 or whose host does not resolve,
    before pymavlink sees it (it would fail later, with a traceback or in silence)."""
    import socket

    prefix = next((p for p in _NETWORK_PREFIXES if url.startswith(p)), None)
    if prefix is None:
        return
    host, sep, port_text = url[len(prefix):].rpartition(":")
    if not sep:
        raise LinkError(f"cannot open MAVLink connection {url!r}: expected {prefix}HOST:PORT")
    try:
        port = int(port_text)
    except ValueError:
        raise LinkError(f"cannot open MAVLink connection {url!r}: port {port_text!r} is not a number") from None
    listening = prefix in ("udpin:", "tcpin:")
    if not (0 if listening else 1) <= port <= 65535:
        raise LinkError(f"cannot open MAVLink connection {url!r}: port {port} is outside "
                        f"{0 if listening else 1}…65535")
    try:
        socket.getaddrinfo(host or "0.0.0.0", port)
    except (socket.gaierror, UnicodeError) as exc:
        raise LinkError(f"cannot open MAVLink connection {url!r}: unknown host {host!r} ({exc})") from None


def open_link(
    url: str, *, source_system: int = 255, source_component: int = 190, baud: int = 57600,
    signing: bytes | None = None,
) -> PymavlinkLink:
    """Open any pymavlink connection string as a `Link`.

    Parameters
    ----------
    url
        ``udpin:HOST:PORT`` (listen), ``udpout:HOST:PORT`` (send to), ``tcp:HOST:PORT``,
        ``tcpin:HOST:PORT`` or a serial device such as ``/dev/ttyUSB0`` (with ``baud``).
    source_system, source_component
        This end's MAVLink identity; the defaults are a ground station (255, MAV_COMP_ID_MISSIONPLANNER).
    signing
        A 32-byte MAVLink 2 signing key (`signing_key`): sign what we send, drop what is not signed
        with it (`Link.sign`). None: unsigned.
    """
    if not url or not isinstance(url, str):
        raise LinkError(f"empty MAVLink connection string {url!r}")
    _check_address(url)
    link = PymavlinkLink(url, source_system=source_system, source_component=source_component, baud=baud)
    if signing is not None:
        try:
            link.sign(signing)
        except LinkError:
            link.close()
            raise
    return link


class FaultyLink(Link):
    """Wraps a link and drops, duplicates, delays and reorders its frames, each at a rate, seeded.

    Faults apply to sent frames, received messages, or both (``direction``), so the wrapper works on
    either end of a link. Duplicates are byte-identical (same sequence number), as a radio repeats them.

    Parameters
    ----------
    inner
        The link to wrap; it keeps its identity and taps.
    drop, duplicate, delay, reorder
        Probabilities per frame, each in [0, 1].
    delay_s
        How long a delayed frame is held, seconds.
    reorder_s
        How long a frame held back for reordering waits for a later frame to overtake it.
    seed
        Seed of the fault RNG, so a lossy run can be repeated exactly.
    direction
        ``"both"``, ``"tx"`` or ``"rx"``.
    """

    def __init__(
        self,
        inner: Link,
        *,
        drop: float = 0.0,
        duplicate: float = 0.0,
        delay: float = 0.0,
        reorder: float = 0.0,
        delay_s: float = 0.05,
        reorder_s: float = 0.05,
        seed: int | None = 0,
        direction: str = "both",
    ) -> None:
        for name, rate in (("drop", drop), ("duplicate", duplicate), ("delay", delay), ("reorder", reorder)):
            if not 0.0 <= rate <= 1.0:
                raise ValueError(f"FaultyLink: {name} rate must be in [0, 1], got {rate}")
        if direction not in ("both", "tx", "rx"):
            raise ValueError(f"FaultyLink: direction must be 'both', 'tx' or 'rx', got {direction!r}")
        # no super().__init__: identity, encoder and taps are the inner link's
        self.inner = inner
        self.mav = inner.mav
        self.clock = inner.clock
        self.closed = False
        self.rates = {"drop": drop, "duplicate": duplicate, "delay": delay, "reorder": reorder}
        self.delay_s, self.reorder_s = delay_s, reorder_s
        self.direction = direction
        self.rng = random.Random(seed)
        self._lock = threading.Lock()
        self._rx_ready: collections.deque[Any] = collections.deque()
        # held frames: [release_time, payload, kind]; kind "reorder" is released by the next frame too
        self._held: dict[str, list[list[Any]]] = {"tx": [], "rx": []}
        self.counts: collections.Counter[str] = collections.Counter()

    def add_tap(self, tap: Tap) -> None:
        self.inner.add_tap(tap)

    def pack(self, msg: Any) -> bytes:
        return self.inner.pack(msg)

    def _fault(self, side: str, payload: Any) -> list[Any]:
        """What passes now for one frame; may hold it back. Caller holds the lock."""
        if self.direction not in ("both", side):
            return [payload]
        r = self.rng
        if r.random() < self.rates["drop"]:
            self.counts[f"{side}_drop"] += 1
            return []
        out = [payload]
        if r.random() < self.rates["duplicate"]:
            self.counts[f"{side}_duplicate"] += 1
            out.append(payload)
        now = self.clock.monotonic()
        if r.random() < self.rates["delay"]:
            self.counts[f"{side}_delay"] += 1
            self._held[side].append([now + self.delay_s, out.pop(), "delay"])
        elif r.random() < self.rates["reorder"]:
            self.counts[f"{side}_reorder"] += 1
            self._held[side].append([now + self.reorder_s, out.pop(), "reorder"])
        elif out:
            # a frame that passes overtakes every frame held back for reordering
            overtaken = [h for h in self._held[side] if h[2] == "reorder"]
            self._held[side] = [h for h in self._held[side] if h[2] != "reorder"]
            out.extend(h[1] for h in overtaken)
        return out

    def _due(self, side: str) -> list[Any]:
        now = self.clock.monotonic()
        due = [h for h in self._held[side] if h[0] <= now]
        if due:
            self._held[side] = [h for h in self._held[side] if h[0] > now]
        return [h[1] for h in due]

    def next_event(self) -> float | None:
        with self._lock:
            return min((h[0] for h in self._held["rx"] + self._held["tx"]), default=None)

    def _flush_tx(self) -> None:
        with self._lock:
            frames = self._due("tx")
        for frame in frames:
            self.inner.send_bytes(frame)

    def send(self, msg: Any) -> None:
        self.send_bytes(self.pack(msg))

    def send_bytes(self, frame: bytes) -> None:
        with self._lock:
            frames = self._due("tx") + self._fault("tx", frame)
        for f in frames:
            self.inner.send_bytes(f)

    def recv(self, timeout: float = 0.0) -> Any | None:
        deadline = self.clock.monotonic() + max(0.0, timeout)
        polled = False
        while True:
            self._flush_tx()  # held outgoing frames must leave even while this end only listens
            with self._lock:
                self._rx_ready.extend(self._due("rx"))
                if self._rx_ready:
                    return self._rx_ready.popleft()
                soonest = min((h[0] for h in self._held["rx"] + self._held["tx"]), default=None)
            now = self.clock.monotonic()
            if now >= deadline and polled:
                return None
            wait = max(0.0, deadline - now)
            if soonest is not None:
                wait = min(wait, max(0.0, soonest - now))
            msg = self.inner.recv(timeout=wait)
            polled = True
            if msg is not None:
                with self._lock:
                    self._rx_ready.extend(self._fault("rx", msg))

    def close(self) -> None:
        self.closed = True
        self.inner.close()

    def __repr__(self) -> str:
        rates = ", ".join(f"{k}={v}" for k, v in self.rates.items() if v)
        return f"FaultyLink({self.inner!r}, {rates})"
