"""experiments/host_check.py: its runs' frames, and the choice of quiet runs by the memory latency
probe (experiments/reportlib.py, which mpi_check.py uses too)."""

from __future__ import annotations

from experiments import host_check
from experiments.reportlib import LATENCY_CHANGE, quiet_runs


def test_quiet_runs_are_within_the_latency_change_of_the_least_probe():
    least = 20.0
    probes = [least * LATENCY_CHANGE, least, least * LATENCY_CHANGE * 1.01, None, 140.0]
    assert quiet_runs(probes) == [True, True, False, False, False]
    # No probe known (no binary): every run counts, as before the probe.
    assert quiet_runs([None, None]) == [True, True]
    assert quiet_runs([]) == []


class RecordingRenderer:
    """A stand-in for sortlast.Renderer that records each frame's settings and takes
    1 ms per frame times the frame's position in the run."""

    def __init__(self):
        self.calls: list[tuple[int, float]] = []

    def render(self, *, threads, azimuth):
        self.calls.append((threads, azimuth))
        n = len(self.calls)
        return None, {"render_s": n * 1e-3, "segments": 100 * n}


def test_a_run_renders_each_frame_at_every_thread_count_turning_and_drops_the_warm_up():
    renderer = RecordingRenderer()
    timed, counters = host_check.measure_run(renderer, 30.0, (2, 1), frames=3)
    # Frame f at azimuth 30 + f, at 2 then 1 threads, as `sortlast render --threads 2,1
    # --frames 3 --azimuth-increment 1` renders them.
    assert renderer.calls == [(2, 30.0), (1, 30.0), (2, 31.0), (1, 31.0), (2, 32.0), (1, 32.0)]
    # The first frame of each thread count is the warm-up.
    assert timed == {2: [3e-3, 5e-3], 1: [4e-3, 6e-3]}
    # Each count's counters are those of its last frame.
    assert counters[2]["segments"] == 500 and counters[1]["segments"] == 600
