"""Load-aware accepting for several workers (``python -m app --workers N``, N > 1).

uvicorn's workers share one listening socket. When a connection arrives, every worker's event
loop wakes, and the first one accepts every connection pending by then: two clients that
connect at the same moment often land on the same worker while the other one idles, and each
keeps its worker for as long as it keeps its connection. For a service that is called in
bulk over a few keep-alive connections that halves the throughput of two workers (measured
before this module: of two clients sending check/batch of 10,000 tensors, both were served by
one worker in about half of the trials).

Here each worker accepts through its own reader on the shared socket, and publishes on a
board (a small file that ``python -m app`` creates and that every worker maps) how many
connections it holds. A worker that holds some while another holds none, or that holds
``MARGIN`` more than another, leaves a pending connection to it: it stops listening, looks
again every ``LOOK_S`` until the connection is gone, and takes it itself if the other has
not after ``DEFER_S`` (the other's loop may be stuck). Two workers can never both leave a
connection to each other, so the socket is always served; two clients that connect together
get a worker each, and a burst of connections stays near even. Otherwise a worker accepts
what is pending at once, as uvicorn does. (Rules measured and dropped: leaving it to any
worker holding fewer made both wait in turns, 500 requests/s against 2,000 under load with
a connection per request; leaving it only to an idle worker let one take 15 of wrk's 16
keep-alive connections; handing each connection to the worker holding the fewest cost 0.70
times the requests/s under that load.) The service's behaviour otherwise is uvicorn's: its
protocol classes serve the accepted sockets, and closing the server stops the accepting
(uvicorn then waits for the connections).

With one worker, or without the board (another launcher), uvicorn's own accepting is used.
"""

from __future__ import annotations

import asyncio
import atexit
import contextlib
import fcntl
import logging
import mmap
import os
import select
import socket
import ssl as ssl_module
import tempfile
from collections.abc import Callable
from typing import Any

import uvloop

BOARD_ENV = "TRIFOCAL_ACCEPT_BOARD"
SLOTS = 64                       # workers a board can hold; more run without balancing
_CELLS = 2                       # per slot: pid, open connections (int64 each)
_SIZE = SLOTS * _CELLS * 8
# How long a worker leaves a pending connection to a lighter one (which takes it within
# microseconds when its loop is free; a loop waiting for the GIL can take longer), and how
# often it looks meanwhile (libuv's timers count milliseconds; looking at every turn of the
# loop spent the CPU that the requests needed).
DEFER_S = 0.005
LOOK_S = 0.001
# A worker leaves a new connection to another that holds this many fewer (or none while it
# holds some). 1 was the first of the dropped rules above, under which the workers, their
# counts changing by one all the time under load, waited for each other in turns; with 2 a
# burst ends within 2 of even (wrk's 16 keep-alive connections: 8/8 or 9/7).
MARGIN = 2
# Connections accepted per wake-up at most (asyncio takes up to its backlog), so that a
# burst does not hold the loop.
BATCH = 16
# After accept() fails for lack of resources (EMFILE and the like), as asyncio waits.
RETRY_S = 1.0

logger = logging.getLogger("uvicorn.error")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:      # someone else's process has taken the pid: not ours
        return False
    return True


class Board:
    """The shared table of (pid, open connections), one slot per worker."""

    def __init__(self, path: str) -> None:
        self.path = path
        fd = os.open(path, os.O_RDWR)
        try:
            self._map = mmap.mmap(fd, _SIZE)
        finally:
            os.close(fd)
        self._cells = memoryview(self._map).cast("q")

    @classmethod
    def create(cls) -> Board:
        """A new, empty board in shared memory (/dev/shm when there is one)."""
        where = "/dev/shm" if os.path.isdir("/dev/shm") else None
        fd, path = tempfile.mkstemp(prefix="trifocal-accept-", dir=where)
        try:
            os.ftruncate(fd, _SIZE)
        finally:
            os.close(fd)
        return cls(path)

    def claim(self, pid: int) -> int | None:
        """A free slot (never used, or left by a process that is gone) for ``pid``, holding
        no connection."""
        c = self._cells
        with open(self.path, "rb") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            for slot in range(SLOTS):
                owner = c[_CELLS * slot]
                if owner == 0 or not _alive(owner):
                    c[_CELLS * slot + 1] = 0
                    c[_CELLS * slot] = pid
                    return slot
        return None

    def release(self, slot: int) -> None:
        self._cells[_CELLS * slot + 1] = 0
        self._cells[_CELLS * slot] = 0

    def publish(self, slot: int, count: int) -> None:
        self._cells[_CELLS * slot + 1] = count

    def lighter_other(self, slot: int, count: int) -> bool:
        """Whether another live worker is idle while this one holds ``count`` connections, or
        holds at least ``MARGIN`` fewer."""
        c = self._cells
        for other in range(SLOTS):
            i = _CELLS * other
            owner = c[i]
            if owner == 0 or other == slot:
                continue
            theirs = c[i + 1]
            if (theirs == 0 < count or theirs <= count - MARGIN) and _alive(owner):
                return True
        return False

    def counts(self) -> dict[int, int]:
        """pid -> open connections, of the slots in use (for tests and diagnostics)."""
        c = self._cells
        return {c[_CELLS * s]: c[_CELLS * s + 1] for s in range(SLOTS) if c[_CELLS * s] != 0}

    def unlink(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)


class _Seat:
    """One accepted connection's place in its worker's count, given back once."""

    __slots__ = ("server", "taken")

    def __init__(self, server: BalancedServer) -> None:
        self.server, self.taken = server, True

    def leave(self) -> None:
        if self.taken:
            self.taken = False
            self.server._left()


class BalancedServer:
    """What uvicorn needs of an ``asyncio.Server`` (close, wait_closed), accepting on a shared
    listening socket by the rule of the module docstring."""

    def __init__(self, loop: asyncio.AbstractEventLoop, factory: Callable[[], Any],
                 sock: socket.socket, board: Board, slot: int,
                 ssl: ssl_module.SSLContext | None, backlog: int) -> None:
        self._loop, self._factory, self._sock = loop, factory, sock
        self._board, self._slot, self._ssl = board, slot, ssl
        self._fd = sock.fileno()
        self._open = 0
        self._timer: asyncio.TimerHandle | None = None
        self._closed = False
        self._starting: set[asyncio.Task[None]] = set()   # the loop keeps weak references
        sock.setblocking(False)
        sock.listen(backlog)         # the supervisor only binds it; each worker listens
        board.publish(slot, 0)
        self._poller = select.poll()
        self._poller.register(self._fd, select.POLLIN)
        self._deadline = 0.0
        self._listen()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._loop.remove_reader(self._fd)
        if self._timer is not None:
            self._timer.cancel()
        self._board.release(self._slot)

    async def wait_closed(self) -> None:
        return None

    # --- accepting ------------------------------------------------------------------------

    def _ready(self) -> None:
        """The socket is readable: a connection is pending (or was, until a worker took it)."""
        for _ in range(BATCH):
            if self._board.lighter_other(self._slot, self._open):
                if self._poller.poll(0):         # still pending: a lighter worker's
                    self._wait()
                return
            if not self._accept_one():
                return

    def _wait(self) -> None:
        """Leave the pending connection to a lighter worker: stop listening, look again."""
        self._deadline = self._loop.time() + DEFER_S
        self._pause(LOOK_S, self._look)

    def _look(self) -> None:
        self._timer = None
        if self._closed:
            return
        if not self._poller.poll(0):             # taken: listen again
            self._listen()
        elif (not self._board.lighter_other(self._slot, self._open)
                or self._loop.time() >= self._deadline):
            self._listen()
            self._accept_one()
        else:
            self._timer = self._loop.call_later(LOOK_S, self._look)

    def _pause(self, seconds: float, then: Callable[[], None]) -> None:
        self._loop.remove_reader(self._fd)
        self._timer = self._loop.call_later(seconds, then)

    def _listen(self) -> None:
        self._loop.add_reader(self._fd, self._ready)

    def _resume(self) -> None:
        self._timer = None
        if not self._closed:
            self._listen()

    def _accept_one(self) -> bool:
        """Accept one pending connection; False when there was none (or accept failed)."""
        try:
            conn, _ = self._sock.accept()
        except (BlockingIOError, InterruptedError, ConnectionAbortedError):
            return False                 # none pending, or another worker took it
        except OSError as exc:           # out of descriptors or buffers: wait, then retry
            logger.error("accepting a connection failed (%s); retrying in %.0f s", exc, RETRY_S)
            self._pause(RETRY_S, self._resume)
            return False
        conn.setblocking(False)
        self._open += 1
        self._board.publish(self._slot, self._open)
        task = self._loop.create_task(self._serve(conn, _Seat(self)))
        self._starting.add(task)
        task.add_done_callback(self._starting.discard)
        return True

    async def _serve(self, conn: socket.socket, seat: _Seat) -> None:
        def protocol() -> Any:
            proto = self._factory()
            lost = proto.connection_lost

            def connection_lost(exc: Exception | None) -> None:
                try:
                    lost(exc)
                finally:
                    seat.leave()

            proto.connection_lost = connection_lost
            return proto

        try:
            await self._loop.connect_accepted_socket(protocol, conn, ssl=self._ssl)
        except Exception:  # noqa: BLE001 - a connection that fails to start is dropped
            conn.close()
            seat.leave()

    def _left(self) -> None:
        self._open -= 1
        if not self._closed:
            self._board.publish(self._slot, self._open)


class BalancedLoop(uvloop.Loop):
    """uvloop, with ``create_server(sock=...)`` (how uvicorn serves from several workers)
    accepting through a ``BalancedServer`` when the board is set."""

    # one signature for the stubs' overloads: the ones uvicorn uses are host/port or sock=
    async def create_server(  # type: ignore[override]
            self, protocol_factory: Any, host: Any = None, port: Any = None,
            *args: Any, sock: socket.socket | None = None,
            ssl: ssl_module.SSLContext | None = None, backlog: int = 100,
            **kwargs: Any) -> Any:
        path = os.environ.get(BOARD_ENV)
        if (sock is not None and path and not args and not kwargs and host is None
                and port is None):
            board = Board(path)
            slot = board.claim(os.getpid())
            if slot is not None:
                return BalancedServer(self, protocol_factory, sock, board, slot, ssl, backlog)
            logger.warning("the accept board is full; this worker accepts as uvicorn does")
        return await super().create_server(protocol_factory, host, port, *args, sock=sock,
                                           ssl=ssl, backlog=backlog, **kwargs)


def new_event_loop() -> asyncio.AbstractEventLoop:
    """The loop factory of ``python -m app`` (uvicorn's ``loop`` setting)."""
    return BalancedLoop()


def board_for_workers(workers: int) -> Board | None:
    """For several workers, a board, named in the environment the workers inherit and
    removed when this process exits; None for one worker, or when no board can be made
    (no writable shared memory or temporary directory: uvicorn's own accepting then)."""
    if workers <= 1:
        return None
    try:
        board = Board.create()
    except OSError as exc:
        logger.warning("no accept board (%s): connections go to whichever worker wakes", exc)
        return None
    os.environ[BOARD_ENV] = board.path
    atexit.register(board.unlink)
    return board
