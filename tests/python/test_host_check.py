"""experiments/host_check.py's choice of quiet runs by the memory latency probe."""

from __future__ import annotations

from experiments import host_check
from experiments.reportlib import LATENCY_CHANGE


def test_quiet_runs_are_within_the_latency_change_of_the_least_probe():
    least = 20.0
    probes = [least * LATENCY_CHANGE, least, least * LATENCY_CHANGE * 1.01, None, 140.0]
    assert host_check.quiet_runs(probes) == [True, True, False, False, False]
    # No probe known (no binary): every run counts, as before the probe.
    assert host_check.quiet_runs([None, None]) == [True, True]
    assert host_check.quiet_runs([]) == []
