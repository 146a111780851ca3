"""mpc.loop.heap: the heap is frozen out of the collector inside a control loop and handed back."""

import gc

from mpc import PD, run_closed_loop
from mpc.loop.heap import frozen_heap


def test_frozen_inside_handed_back_after_also_on_error():
    before = gc.get_freeze_count()
    with frozen_heap():
        assert gc.get_freeze_count() > before
    assert gc.get_freeze_count() == before
    try:
        with frozen_heap():
            raise RuntimeError("boom")
    except RuntimeError:
        pass
    assert gc.get_freeze_count() == before


def test_the_closed_loop_runs_with_the_heap_frozen_and_unfreezes_it():
    seen = []

    class Plant:
        def step(self, u, Ts):
            seen.append(gc.get_freeze_count())
            return 100.0

    before = gc.get_freeze_count()
    run_closed_loop(PD(kp=0.1, kd=0.0, u0=5.0, Ts=0.01), Plant(), 120.0, Ts=0.01, duration=0.05)
    assert seen and min(seen[1:]) > before                 # every step inside the loop
    assert gc.get_freeze_count() == before
