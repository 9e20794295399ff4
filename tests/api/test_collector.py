"""app.runtime.settle: a serving worker freezes its start-up objects and collects its youngest
generation less often; garbage in cycles made afterwards is still collected."""

import gc
import weakref

import pytest

from app.runtime.settle import FIRST_GENERATION, settle


@pytest.fixture
def pristine():
    """The collector as CPython starts it, and as it was again after the test."""
    before = gc.get_threshold()
    gc.unfreeze()
    gc.set_threshold(700, 10, 10)
    yield
    gc.unfreeze()
    gc.set_threshold(*before)


class Node:
    other: "Node"
    payload: bytes


def cycle(payload: int = 0) -> Node:
    a, b = Node(), Node()
    a.other, b.other = b, a
    a.payload = b" " * payload
    return a


class TestSettle:
    def test_it_freezes_what_is_alive_and_raises_the_first_threshold(self, pristine):
        kept = [object() for _ in range(10)]
        settle()
        assert gc.get_freeze_count() >= len(kept)
        assert gc.get_threshold() == (FIRST_GENERATION, 10, 10)
        settle(5000)
        assert gc.get_threshold()[0] == 5000

    def test_frozen_objects_stay_and_later_cycles_are_collected(self, pristine):
        kept = cycle()
        kept_ref = weakref.ref(kept)
        settle()                            # kept is alive: frozen
        late = cycle()
        late_ref = weakref.ref(late)
        del kept, late
        gc.collect()
        assert late_ref() is None           # made after start-up: collected as usual
        assert kept_ref() is not None       # frozen: out of the collector's reach

    def test_the_harm_it_could_do_a_stream_of_cycles_stays_bounded(self, pristine):
        """Requests that each leave a reference cycle of 10 kB behind, 20,000 of them
        (200 MB in all), with no explicit collection: the raised threshold still collects
        them as they come, so at most a few thresholds' worth are alive at any time."""
        settle()
        alive: list[weakref.ref[Node]] = []
        most = 0
        for k in range(20_000):
            garbage = cycle(10_000)
            alive.append(weakref.ref(garbage))
            del garbage
            if k % 500 == 0:
                alive = [r for r in alive if r() is not None]
                most = max(most, len(alive))
        # each cycle is 2 containers (and their dicts): a collection of the youngest
        # generation comes at least every FIRST_GENERATION / 4 cycles
        assert 0 < most <= FIRST_GENERATION, most
