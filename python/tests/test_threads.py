"""Long calls release the GIL; Ctrl-C interrupts a run between steps."""

import os
import signal
import threading
import time

import pytest

import skinswarm


@pytest.fixture(scope="module")
def long_run(scenarios):
    # 2000 agents: a step takes milliseconds, so a run of 400 steps lasts long enough
    # for another thread to be scheduled many times (if the GIL is released).
    return skinswarm.Scenario.load(scenarios / "barrier.toml", **{"steps": 100000, "scale.agents": 2000})


def test_another_thread_runs_during_run(long_run):
    sim = skinswarm.Simulation(long_run, backend="cpu")
    stamps = []
    stop = threading.Event()

    def ticker():
        while not stop.is_set():
            stamps.append(time.monotonic())
            time.sleep(0.001)

    t = threading.Thread(target=ticker)
    t.start()
    try:
        t0 = time.monotonic()
        sim.run(steps=400)
        t1 = time.monotonic()
    finally:
        stop.set()
        t.join()
    inside = [s for s in stamps if t0 <= s <= t1]
    # Were the GIL held for the whole call, the ticker could not run inside it at all:
    # one gap as long as the call. Released, it ticks throughout; allow gaps of up to a
    # third of the call for a loaded machine (2 cores shared with the simulation's threads).
    assert len(inside) >= 3
    gaps = [b - a for a, b in zip([t0] + inside, inside + [t1])]
    assert max(gaps) < (t1 - t0) / 3, (max(gaps), t1 - t0, len(inside))


def test_ctrl_c_raises_keyboard_interrupt_between_steps(long_run):
    sim = skinswarm.Simulation(long_run, backend="cpu")
    sim.step()  # warm up, so the timer fires inside run
    timer = threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            sim.run()
    finally:
        timer.cancel()
    done = sim.step_index
    # Stopped between steps, long before the 100000 requested; the state is usable.
    assert 1 < done < long_run.steps
    assert len(sim.metrics()["step"]) == done
    sim.step()
    assert sim.step_index == done + 1
