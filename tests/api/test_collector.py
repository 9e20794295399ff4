"""app.collector: a serving worker freezes its start-up objects and collects its youngest
generation less often; stopping it undoes both."""

import gc
import weakref

import pytest
from fastapi.testclient import TestClient

from app import collector
from app.main import create_app
from app.settings import Settings


@pytest.fixture
def pristine():
    """The collector as CPython starts it, whatever an earlier test left."""
    before = gc.get_threshold()
    gc.unfreeze()
    gc.set_threshold(700, 10, 10)
    yield
    gc.unfreeze()
    gc.set_threshold(*before)


def test_settle_freezes_and_release_undoes(pristine):
    kept = [object() for _ in range(10)]
    settled = collector.settle()
    assert gc.get_freeze_count() >= len(kept)
    assert gc.get_threshold() == (collector.FIRST_GENERATION, 10, 10)
    collector.release(settled)
    assert gc.get_freeze_count() == 0
    assert gc.get_threshold() == (700, 10, 10)


def test_a_serving_app_is_settled_until_it_stops(pristine):
    app = create_app(Settings())
    assert gc.get_freeze_count() == 0            # building the app changes nothing
    with TestClient(app) as client:              # the lifespan: start-up ... shutdown
        assert client.get("/healthz").status_code == 200
        frozen = gc.get_freeze_count()
        assert frozen > 10_000                   # the app, its routes, models, numpy, ...
        assert gc.get_threshold()[0] == collector.FIRST_GENERATION
    assert gc.get_freeze_count() == 0
    assert gc.get_threshold() == (700, 10, 10)


def test_the_setting_turns_it_off(pristine):
    with TestClient(create_app(Settings(settle_gc=False))) as client:
        assert client.get("/healthz").status_code == 200
        assert gc.get_freeze_count() == 0
        assert gc.get_threshold() == (700, 10, 10)


def test_frozen_objects_stay_until_released(pristine):
    """What freezing means for the objects alive at start-up: a reference cycle among them
    that becomes garbage stays until release (they are meant to live as long as the
    worker), while one made after start-up is collected as usual."""
    class Node:
        other: "Node"

    def cycle() -> Node:
        a, b = Node(), Node()
        a.other, b.other = b, a
        return a

    kept = cycle()
    kept_ref = weakref.ref(kept)
    settled = collector.settle()        # kept is alive: frozen
    late = cycle()
    late_ref = weakref.ref(late)
    del kept, late
    gc.collect()
    assert late_ref() is None           # made after start-up: collected as usual
    assert kept_ref() is not None       # frozen: out of the collector's reach
    collector.release(settled)
    gc.collect()
    assert kept_ref() is None
