"""The serial link to the microcontroller: frames out, replies in, reconnects with back-off.

One I/O thread owns the port. It opens it, greets the firmware (HELLO, answered by STATUS),
writes queued frames, reads and decodes replies (timestamped on arrival, matched to their
requests by sequence number for the round-trip time), and drops the port when it fails (a
vanished USB device, EIO on a pty whose other side closed) or when the device stops answering,
then retries with exponential back-off. The owner (bridge_node) only calls send() and poll().
No rclpy.
"""

from __future__ import annotations

import contextlib
import os
import select
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace
from enum import StrEnum

from foosball_bridge.protocol import (
    MIN_PROTOCOL_VERSION,
    FrameDecoder,
    Hello,
    Message,
    MsgType,
    Nack,
    ProtocolError,
    Status,
    decode_message,
    encode_message,
)


class LinkState(StrEnum):
    DOWN = 'down'  # no port open; the next attempt is scheduled
    CONNECTING = 'connecting'  # port open, HELLO sent, waiting for the STATUS
    UP = 'up'  # handshake done; frames flow


@dataclass
class LinkStats:
    """Counters of the link since it was created (all connections together)."""

    state: LinkState = LinkState.DOWN
    frames_sent: int = 0
    frames_received: int = 0
    crc_errors: int = 0  # candidate frames with a bad CRC (corrupted bytes)
    dropped_bytes: int = 0  # bytes skipped while resynchronising
    bad_frames: int = 0  # valid CRC but a payload that cannot be decoded
    unmatched_replies: int = 0  # replies to no pending request (too late, or a stray seq)
    reply_timeouts: int = 0  # requests that got no reply within reply_timeout
    connects: int = 0  # successful handshakes
    disconnects: int = 0
    rtt_last: float = float('nan')  # seconds
    rtt_mean: float = float('nan')  # exponentially weighted, over about 50 replies
    rtt_max: float = float('nan')
    last_error: str = ''
    firmware_version: int = 0  # protocol version the firmware reported


@dataclass(frozen=True)
class Reply:
    """A decoded message from the microcontroller."""

    message: Message
    seq: int
    received_at: float  # clock() when the frame was decoded
    request_type: int | None  # type of the request it answers; None when unmatched
    rtt: float | None
    request_index: int | None = None  # send()'s number of that request


@dataclass(frozen=True)
class LinkEvent:
    """The link came up (with the firmware's STATUS to the HELLO) or an up link went down
    (why); failed attempts to connect only show in LinkStats.last_error."""

    up: bool
    detail: str
    status: Status | None = None


def open_serial(port: str, baud: int, write_timeout: float):
    """Open a serial device (a tty or pty path) non-blocking for reads."""
    import serial

    handle = serial.Serial(port=port, baudrate=baud, timeout=0, write_timeout=write_timeout,
                           exclusive=True)
    handle.reset_input_buffer()
    return handle


class SerialLink:
    """Frames to and from the microcontroller over a serial port, kept up by an I/O thread."""

    def __init__(self, port: str, baud: int, hello: Hello, *, reply_timeout: float = 0.25,
                 backoff_min: float = 0.1, backoff_max: float = 2.0,
                 write_timeout: float = 0.1,
                 opener: Callable | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.port = port
        self.baud = baud
        self.hello = hello
        self.reply_timeout = reply_timeout
        self.backoff_min = backoff_min
        self.backoff_max = backoff_max
        self.write_timeout = write_timeout
        self._opener = opener or open_serial
        self._clock = clock
        self._lock = threading.Lock()
        # Held while frames are taken from the queue and written, by whichever thread writes:
        # frames leave in the order they were queued.
        self._write_lock = threading.Lock()
        self._stats = LinkStats()
        self._seq = 0
        self._index = 0  # requests queued so far (sequence numbers wrap, this does not)
        self._outbound: deque[tuple[int, int, bytes, int]] = deque()  # (seq, type, frame, index)
        self._pending: dict[int, tuple[int, float, int]] = {}  # seq -> (type, sent at, index)
        self._waiters: dict[int, tuple[threading.Event, list]] = {}
        self._inbound: deque[Reply | LinkEvent] = deque()
        self._written: deque[tuple[int, float]] = deque(maxlen=256)  # (index, written at)
        self._handle = None
        self._decoder = FrameDecoder()
        self._decoder_base = (0, 0)  # decoder counters of earlier connections
        self._backoff = backoff_min
        self._next_attempt = 0.0
        self._hello_seq: int | None = None
        self._hello_deadline = 0.0
        self._unanswered_since: float | None = None
        self._stop = threading.Event()
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        self._thread: threading.Thread | None = None

    # --- owner side -----------------------------------------------------------------------

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name='serial-link', daemon=True)
        self._thread.start()

    def close(self, timeout: float = 1.0) -> None:
        """Stop the I/O thread and close the port (frames still queued are written first)."""
        self._stop.set()
        self._wake()
        if self._thread is not None:
            self._thread.join(timeout)
        self._close_port()
        for fd in (self._wake_r, self._wake_w):
            with contextlib.suppress(OSError):
                os.close(fd)

    @property
    def state(self) -> LinkState:
        return self._stats.state

    def stats(self) -> LinkStats:
        """A snapshot of the counters."""
        with self._lock:
            return replace(self._stats)

    def send(self, message: Message) -> int | None:
        """Queue a message and write it at once from the caller's thread (a hop to the I/O
        thread costs a millisecond or more on a busy machine); its request index (increasing,
        see Reply.request_index), or None when the link is not up (nothing is queued then:
        commands must not be sent late). A failed write is left to the I/O thread, which
        drops the link."""
        with self._lock:
            if self._stats.state != LinkState.UP:
                return None
            self._queue(message)
            index = self._index
        try:
            if self._handle is not None:
                self._write_outbound()
        except Exception:  # the port failed: the I/O thread finds out and reconnects
            pass
        self._wake()
        return index

    def send_and_wait(self, message: Message, timeout: float) -> Reply | None:
        """Send and wait up to timeout for the reply (None: link down or no reply)."""
        event, box = threading.Event(), []
        with self._lock:
            if self._stats.state != LinkState.UP:
                return None
            seq = self._queue(message)
            self._waiters[seq] = (event, box)
        self._wake()
        event.wait(timeout)
        with self._lock:
            self._waiters.pop(seq, None)
        return box[0] if box else None

    def written_at(self, index: int) -> float | None:
        """When the request `index` (send's return value) was written to the port (the link's
        clock), or None if it was not (yet; only the latest 256 frames are remembered)."""
        with self._lock:
            for written, at in reversed(self._written):
                if written == index:
                    return at
                if written < index:
                    return None
        return None

    def poll(self) -> list[Reply | LinkEvent]:
        """Replies and link events since the last call, in order of arrival."""
        items = []
        with self._lock:
            while self._inbound:
                items.append(self._inbound.popleft())
        return items

    # --- shared helpers (called with the lock held) -----------------------------------------

    def _queue(self, message: Message) -> int:
        seq = self._seq
        self._seq = (self._seq + 1) & 0xFF
        self._index += 1
        self._outbound.append((seq, int(message.TYPE), encode_message(message, seq), self._index))
        return seq

    def _wake(self) -> None:
        with contextlib.suppress(OSError):
            os.write(self._wake_w, b'x')

    # --- I/O thread -----------------------------------------------------------------------

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                if self._handle is None:
                    self._connect()
                else:
                    self._service()
            except OSError as error:  # SerialException: vanished device, EIO, write timeout
                self._drop(f'serial port failed: {error}')
            except Exception as error:  # the thread must survive anything the port does
                self._drop(f'link error: {error!r}')
        if self._handle is not None:
            with contextlib.suppress(Exception):
                self._write_outbound()

    def _connect(self) -> None:
        delay = self._next_attempt - self._clock()
        if delay > 0:
            self._wait(min(delay, 0.1))
            return
        try:
            handle = self._opener(self.port, self.baud, self.write_timeout)
        except Exception as error:  # missing device, permissions, busy
            self._schedule_retry(f'cannot open {self.port}: {error}')
            return
        self._handle = handle
        self._decoder.reset()
        with self._lock:
            self._pending.clear()
            self._outbound.clear()
            self._unanswered_since = None
            self._stats.state = LinkState.CONNECTING
            self._hello_seq = self._queue(self.hello)
        self._hello_deadline = self._clock() + self.reply_timeout
        self._write_outbound(handshake=True)

    def _service(self) -> None:
        now = self._clock()
        deadline = self._hello_deadline if self.state == LinkState.CONNECTING else (
            (self._unanswered_since or now) + self.reply_timeout)
        timeout = min(max(deadline - now, 0.001), 0.05)
        fd = self._handle.fileno()
        readable, _, _ = select.select([fd, self._wake_r], [], [], timeout)
        if self._wake_r in readable:
            with contextlib.suppress(OSError):
                os.read(self._wake_r, 4096)
        if fd in readable:
            data = self._handle.read(self._handle.in_waiting or 1)
            if data:
                self._received(data)
        if self._handle is None:
            return
        self._write_outbound(handshake=self.state == LinkState.CONNECTING)
        self._check_timeouts()

    def _received(self, data: bytes) -> None:
        now = self._clock()
        frames = self._decoder.feed(data)
        decoder = self._decoder.stats
        with self._lock:
            stats = self._stats
            stats.crc_errors = self._decoder_base[0] + decoder.crc_errors
            stats.dropped_bytes = self._decoder_base[1] + decoder.dropped_bytes
        for frame in frames:
            try:
                message = decode_message(frame)
            except ProtocolError:
                with self._lock:
                    self._stats.bad_frames += 1
                continue
            self._deliver(message, frame.seq, now)

    def _deliver(self, message: Message, seq: int, now: float) -> None:
        up_event = None
        with self._lock:
            stats = self._stats
            stats.frames_received += 1
            self._unanswered_since = None
            pending = self._pending.pop(seq, None)
            request_type, rtt, index = None, None, None
            if pending is not None:
                request_type, rtt, index = pending[0], now - pending[1], pending[2]
                stats.rtt_last = rtt
                if stats.rtt_mean == stats.rtt_mean:  # not NaN
                    stats.rtt_mean = 0.98 * stats.rtt_mean + 0.02 * rtt
                else:
                    stats.rtt_mean = rtt
                if not stats.rtt_max >= rtt:
                    stats.rtt_max = rtt
            else:
                stats.unmatched_replies += 1
            reply = Reply(message, seq, now, request_type, rtt, index)
            if stats.state == LinkState.CONNECTING:
                if seq != self._hello_seq:
                    return  # a stray reply from before this connection
                up_event = self._handshake_answered(message)
            if up_event is None or up_event.up:
                self._inbound.append(reply)
            waiter = self._waiters.get(seq)
            if waiter is not None:
                waiter[1].append(reply)
                waiter[0].set()
        if up_event is not None and not up_event.up:
            self._drop(up_event.detail)

    def _handshake_answered(self, message: Message) -> LinkEvent:
        """The firmware's answer to HELLO (lock held): up, or a reason to give up."""
        if isinstance(message, Nack):
            return LinkEvent(False, f'firmware refused HELLO: {message.error_name}')
        if not isinstance(message, Status):
            return LinkEvent(False, f'firmware answered HELLO with {type(message).__name__}')
        if message.version < MIN_PROTOCOL_VERSION:
            return LinkEvent(False, f'firmware speaks protocol {message.version}, '
                                    f'this host needs at least {MIN_PROTOCOL_VERSION}')
        stats = self._stats
        stats.state = LinkState.UP
        stats.connects += 1
        stats.firmware_version = message.version
        stats.last_error = ''
        self._backoff = self.backoff_min
        event = LinkEvent(True, f'firmware {message.firmware_text}, protocol {message.version}',
                          message)
        self._inbound.append(event)
        return event

    def _write_outbound(self, handshake: bool = False) -> None:
        with self._write_lock:
            self._write_queued(handshake)

    def _write_queued(self, handshake: bool) -> None:
        while True:
            with self._lock:
                if not self._outbound:
                    return
                seq, msg_type, data, index = self._outbound.popleft()
                if handshake and msg_type != MsgType.HELLO:
                    continue
            handle = self._handle
            if handle is None:
                return
            with self._lock:  # before the write: the reply can beat a lock taken after it
                start = self._clock()
                self._pending[seq] = (msg_type, start, index)
                if self._unanswered_since is None:
                    self._unanswered_since = start
            handle.write(data)
            with self._lock:
                self._written.append((index, self._clock()))
                self._stats.frames_sent += 1

    def _check_timeouts(self) -> None:
        now = self._clock()
        if self.state == LinkState.CONNECTING:
            if now > self._hello_deadline:
                self._drop(f'no answer to HELLO within {self.reply_timeout:g} s')
            return
        with self._lock:
            expired = [seq for seq, (_, sent, _) in self._pending.items()
                       if now - sent > self.reply_timeout]
            for seq in expired:
                del self._pending[seq]
            self._stats.reply_timeouts += len(expired)
            silent = (self._unanswered_since is not None
                      and now - self._unanswered_since > self.reply_timeout)
        if silent:
            self._drop(f'device stopped answering (no reply for {self.reply_timeout:g} s)')

    def _drop(self, reason: str) -> None:
        """Close the port after a failure and schedule the next attempt."""
        was_up = self.state == LinkState.UP
        self._close_port()
        with self._lock:
            decoder = self._decoder.stats
            self._decoder_base = (self._decoder_base[0] + decoder.crc_errors,
                                  self._decoder_base[1] + decoder.dropped_bytes)
            self._decoder = FrameDecoder()
            self._pending.clear()
            self._outbound.clear()
            if was_up:  # failed attempts only update last_error
                self._stats.disconnects += 1
                self._inbound.append(LinkEvent(False, reason))
        self._schedule_retry(reason)

    def _schedule_retry(self, reason: str) -> None:
        with self._lock:
            self._stats.state = LinkState.DOWN
            self._stats.last_error = reason
            self._next_attempt = self._clock() + self._backoff
            self._backoff = min(self._backoff * 2, self.backoff_max)

    def _close_port(self) -> None:
        handle, self._handle = self._handle, None
        if handle is not None:
            with contextlib.suppress(Exception):
                handle.close()

    def _wait(self, seconds: float) -> None:
        """Sleep, waking early for close()."""
        with contextlib.suppress(OSError, ValueError):
            select.select([self._wake_r], [], [], seconds)
            os.read(self._wake_r, 4096)
