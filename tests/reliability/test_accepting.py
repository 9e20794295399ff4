"""Load-aware accepting over several workers (app/accepting.py): the board's bookkeeping, the
rule on a shared socket in one process, and two clients of a 2-worker service landing on
different workers."""

from __future__ import annotations

import asyncio
import http.client
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from app import accepting
from app.accepting import BalancedServer, Board
from bench.faults import _big_call
from bench.load.service import io_read_bytes
from tests.reliability.servers import running_service

pytestmark = pytest.mark.timeout(120)


@pytest.fixture
def board() -> Board:
    b = Board.create()
    yield b
    b.unlink()


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_board_claims_publishes_and_releases(board: Board) -> None:
    me = os.getpid()
    a, b = board.claim(me), board.claim(me)
    assert a is not None and b is not None and a != b
    assert not board.lighter_other(a, 0)                  # both idle: nobody is lighter
    assert board.lighter_other(a, 1)                      # b idle while a holds one
    board.publish(b, 1)
    assert not board.lighter_other(a, 1) and not board.lighter_other(a, 2)
    assert board.lighter_other(a, 1 + accepting.MARGIN)   # b holds MARGIN fewer
    board.publish(a, 1 + accepting.MARGIN)
    assert not board.lighter_other(b, 1)
    board.release(b)
    assert not board.lighter_other(a, 5)                  # a released slot is nobody
    assert board.claim(me) == b                           # and is taken again


def test_no_two_workers_leave_a_connection_to_each_other(board: Board) -> None:
    a, b = board.claim(os.getpid()), board.claim(os.getpid())
    assert a is not None and b is not None
    for x in range(8):
        for y in range(8):
            board.publish(a, x)
            board.publish(b, y)
            assert not (board.lighter_other(a, x) and board.lighter_other(b, y)), (x, y)


def test_board_ignores_and_reuses_the_slots_of_dead_workers(board: Board) -> None:
    mine = board.claim(os.getpid())
    gone = board.claim(_dead_pid())
    assert mine is not None and gone is not None and mine != gone
    board.publish(gone, 0)
    assert not board.lighter_other(mine, 5)      # a dead worker's 0 does not count
    assert board.claim(os.getpid()) == gone      # its slot goes to the next claimant


def test_a_full_board_gives_no_slot(board: Board) -> None:
    for _ in range(accepting.SLOTS):
        assert board.claim(os.getpid()) is not None
    assert board.claim(os.getpid()) is None


class _Held(asyncio.Protocol):
    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport

    def connection_lost(self, exc: Exception | None) -> None:
        pass


def _counts(board: Board, slots: list[int]) -> list[int]:
    return [board._cells[accepting._CELLS * s + 1] for s in slots]


async def _wait_for(predicate: object, timeout: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():  # type: ignore[operator]
            return True
        await asyncio.sleep(0.002)
    return False


def _listening() -> socket.socket:
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    return sock


def test_two_servers_on_one_socket_share_the_connections(board: Board) -> None:
    """Two acceptors on one listening socket (as two workers' are), connections opened one
    after another: the second goes to the other one, and the counts stay within MARGIN,
    whichever of them wakes first (the loop always wakes the same one first, which alone
    would take them all); closing a connection gives its seat back."""
    async def run() -> None:
        loop = asyncio.get_running_loop()
        sock = _listening()
        dup = sock.dup()
        slots = [board.claim(os.getpid()), board.claim(os.getpid())]
        assert None not in slots
        servers = [BalancedServer(loop, _Held, s, board, slot, None, 16)
                   for s, slot in zip((sock, dup), slots, strict=True)]
        port = sock.getsockname()[1]
        try:
            for trial in range(5):
                clients = []
                for k in range(6):
                    c = socket.create_connection(("127.0.0.1", port))
                    clients.append(c)
                    assert await _wait_for(lambda k=k: sum(_counts(board, slots)) == k + 1)
                    counts = _counts(board, slots)
                    assert min(counts) > 0 or k == 0, (trial, k, counts)   # both serve
                    assert max(counts) - min(counts) <= accepting.MARGIN, (trial, k, counts)
                for c in clients:
                    c.close()
                assert await _wait_for(lambda: _counts(board, slots) == [0, 0])
        finally:
            for s in servers:
                s.close()
            sock.close()
            dup.close()
        assert board.counts() == {}                  # closed servers leave the board

    asyncio.run(run())


class _Watched(BalancedServer):
    """A BalancedServer that records each time it leaves a connection to another worker."""

    def __init__(self, *args: object) -> None:
        self.waits = 0
        super().__init__(*args)  # type: ignore[arg-type]

    def _wait(self) -> None:
        self.waits += 1
        super()._wait()


def test_a_busier_server_still_accepts_when_no_other_does(board: Board) -> None:
    """Another live worker is idle but does not accept (its loop is stuck): the connection is
    taken after the deferral, not left waiting."""
    async def run() -> None:
        loop = asyncio.get_running_loop()
        sock = _listening()
        slot = board.claim(os.getpid())
        quiet = board.claim(os.getpid())            # a worker that never accepts
        assert slot is not None and quiet is not None
        server = _Watched(loop, _Held, sock, board, slot, None, 16)
        port = sock.getsockname()[1]
        try:
            first = socket.create_connection(("127.0.0.1", port))
            assert await _wait_for(lambda: _counts(board, [slot]) == [1])
            assert server.waits == 0                         # it held none: no waiting
            second = socket.create_connection(("127.0.0.1", port))
            assert await _wait_for(lambda: _counts(board, [slot]) == [2])
            assert server.waits == 1                         # it waited its turn, once
            board.release(quiet)                             # the other is gone: then
            third = socket.create_connection(("127.0.0.1", port))   # no waiting
            assert await _wait_for(lambda: _counts(board, [slot]) == [3])
            assert server.waits == 1
            for c in (first, second, third):
                c.close()
        finally:
            server.close()
            sock.close()

    asyncio.run(run())


def test_two_clients_of_two_workers_are_served_by_both() -> None:
    """Two connections opened one after the other to a 2-worker service: each worker reads
    one request body, in every trial (uvicorn alone put both on one worker in about half of
    the trials)."""
    call = _big_call()
    assert call.body is not None
    with running_service(workers=2) as service:
        pids = service.worker_pids()
        assert len(pids) == 2
        board_path = [line.split("=", 1)[1] for line in
                      Path(f"/proc/{pids[0]}/environ").read_bytes().decode().split("\0")
                      if line.startswith(accepting.BOARD_ENV + "=")]
        assert board_path and Path(board_path[0]).exists()
        for trial in range(6):
            before = {pid: io_read_bytes(pid) for pid in pids}
            conns = []
            for _ in range(2):
                c = http.client.HTTPConnection("127.0.0.1", service.port, timeout=60)
                c.connect()
                conns.append(c)
                time.sleep(0.05)
            for c in conns:
                c.request("POST", call.path, body=call.body,
                          headers={"Content-Type": "application/json"})
            for c in conns:
                response = c.getresponse()
                assert response.status == 200
                response.read()
                c.close()
            read = {pid: io_read_bytes(pid) - n for pid, n in before.items()}
            assert all(n >= len(call.body) for n in read.values()), (trial, read)
    assert not Path(board_path[0]).exists()      # the supervisor removes the board
