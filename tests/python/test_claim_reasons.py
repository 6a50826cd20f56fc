"""Why a claim of the reproduction does not hold, from two timelines (experiments/reproduce.py,
occlusion_why) or from the work the rows count (occludable_why): made-up inputs whose answer is
known."""

from __future__ import annotations

import pytest

from experiments import reproduce


def interval(node, actor, phase, start_ms, end_ms):
    return {"config": 0, "frame": 0, "node": node, "actor": actor, "phase": phase,
            "start_s": start_ms / 1e3, "end_s": end_ms / 1e3}


def frame(ends_ms, comm_work=()):
    """Two render actors per node ending at ends_ms[node] (the second 0.5 ms earlier), and the
    master; comm_work: (node, phase, start_ms, end_ms) intervals of communication threads."""
    rows = []
    for node, end in enumerate(ends_ms):
        rows += [interval(node, "render-0", "render", 0, end),
                 interval(node, "render-1", "render", 0, end - 0.5)]
    rows += [interval(node, "comm", phase, a, b) for node, phase, a, b in comm_work]
    rows.append(interval("master", "master", "wait_tiles", 0, max(ends_ms) + 5))
    return rows


def test_the_slowest_node_its_occlusion_work_and_the_others_saving():
    off = frame([100.0, 90.0, 80.0])
    # Node 0 wakes three times (2 ms of work in all) and gets no spans; node 1 applies one.
    on = frame([103.0, 60.0, 79.0],
               [(0, "scan", 1, 1.5), (0, "scan", 2, 3), (0, "scan", 4, 4.5),
                (1, "apply_spans", 10, 10.1), (1, "scan", 10.1, 10.2)])
    why = reproduce.occlusion_why(on, off, 6)
    assert why.startswith("6 processors: node 0 renders longest, 100.0 → 103.0 ms (+3.0 ms)")
    assert "occlusion work took 2.0 ms of its cores (3 wake-ups" in why
    assert "666.7 µs each" in why and "no spans reached it" in why
    assert "the other 2 node(s) changed by -30.0 to -1.0 ms" in why
    assert why.endswith("node 0 finished last without occlusion too.")


def test_a_node_slowest_only_with_occlusion_and_spans_it_applied():
    off = frame([100.0, 99.0])
    on = frame([98.0, 101.0], [(1, "apply_spans", 5, 5.2), (1, "apply_spans", 7, 7.1),
                               (1, "scan", 5.2, 5.3)])
    why = reproduce.occlusion_why(on, off, 4)
    assert "node 1 renders longest, 99.0 → 101.0 ms (+2.0 ms)" in why
    assert "2 span messages applied" in why and "(1 wake-ups" in why
    # 0.4 ms of occlusion work in all; a wake-up is its scan alone, 0.1 ms.
    assert "took 0.4 ms of its cores" in why and "100.0 µs each" in why
    assert why.endswith("node 1 finished last only with occlusion.")


def test_the_work_occlusion_could_save_is_what_one_node_does_not_march():
    one = {"processors": 2, "segments": 60_000_000}
    off = {"processors": 8, "segments": 80_000_000}
    on = {"processors": 8, "segments": 76_000_000}
    why = reproduce.occludable_why(one, off, on)
    # 1 - 60/80 = 25 % at most; 1 - 76/80 = 5 % skipped.
    assert why == ("8 processors: a complete and instant exchange could skip at most 25.0 % of "
                   "the 80.0 M segments marched without occlusion (one node marches 60.0 M); "
                   "the exchange skipped 5.0 %.")


def test_claim_reasons_lists_only_the_claims_that_fail_with_a_reason():
    failing = reproduce.Claim("Figures 8-10", "occlusion speeds up every processor count (head)",
                              "criterion", "not faster at processors 4 (+1.0%)", False,
                              ["4 processors: node 1 renders longest."])
    holding = reproduce.Claim("Figure 11", "holds", "criterion", "yes", True, ["ignored"])
    unexplained = reproduce.Claim("Section 4", "fails, no timeline", "criterion", "no", False)
    md = reproduce.claim_reasons([failing, holding, unexplained])
    assert md == ["**Why not: occlusion speeds up every processor count (head).**", "",
                  "- 4 processors: node 1 renders longest.", ""]


def test_compression_why_names_the_bound_the_network_share_and_the_most_it_could_give():
    none = {"processors": 64, "critical_phase": "render", "frame_time_s": 0.100,
            "critical_network_s": 0.020, "bytes_sent": 24e6, "gather_s": 0.006}
    lzo = {"processors": 64, "critical_phase": "tile_transfer", "frame_time_s": 0.095,
           "critical_network_s": 0.015, "bytes_sent": 12e6, "gather_s": 0.005}
    why = reproduce.compression_why(none, lzo)
    assert why.startswith("64 processors: render-bound without compression, the network "
                          "20.0 ms of the 100.0 ms critical path (20.0%)")
    assert "LZO sends 24.0 → 12.0 MB and leaves 15.0 ms of network on a 95.0 ms critical path "\
           "(tile transfer-bound)" in why
    assert "gather 6.0 → 5.0 ms" in why
    # 100 ms with 20 ms of network: 80 ms at best, 1.25x.
    assert why.endswith("would make the frame +25.0% faster at most.")


def test_what_a_balanced_render_or_a_free_network_would_give():
    # A 100 ms frame whose critical path renders 80 ms on a node twice as slow as the mean
    # (40 ms), then 20 ms of network.
    row = {"frame_time_s": 0.1, "critical_render_s": 0.08, "render_imbalance": 2.0,
           "critical_network_s": 0.02, "speedup": 10.0}
    balanced, free = reproduce.limits(row)
    assert balanced == pytest.approx(10.0 * 0.1 / 0.06)  # 100 - 80 + 40 ms
    assert free == pytest.approx(10.0 * 0.1 / 0.08)      # 100 - 20 ms
    # Balanced already, and no network: the speedup stays.
    even = dict(row, render_imbalance=1.0, critical_network_s=0.0)
    assert reproduce.limits(even) == (pytest.approx(10.0), pytest.approx(10.0))


def test_the_limits_table_has_a_row_per_table2_speedup():
    row = {"compression": "lzo", "occlusion": "off", "processors": 64, "frame_time_s": 0.1,
           "critical_render_s": 0.08, "render_imbalance": 2.0, "critical_network_s": 0.02,
           "speedup": 10.0, "critical_phase": "tile_transfer"}
    runs = {"table2-beetle": {"rows": [row], "paper": [
        {"quantity": "speedup", "value": 25.5,
         "match": {"compression": "lzo", "occlusion": "off", "processors": "64"}},
        {"quantity": "speedup", "value": 30,
         "match": {"compression": "lzo", "occlusion": "on", "processors": "64"}}]}}
    rows = reproduce.table2_limits(runs)
    assert rows == [["beetle", "compression lzo, occlusion off, processors 64", "25.5", "10.0",
                     "tile transfer", "2.00", "20.0 % of 100.0 ms", "16.7", "12.5"]]


def test_a_claim_finds_its_test_over_the_band_under_either_name():
    from experiments import bands
    def band(name, holds):
        return bands.ClaimBand("head", name, "c", "p", [(f"v{i}", 0.0, h)
                                                        for i, h in enumerate(holds)])
    at_64 = band("occlusion speeds up the head at 64 processors without compression",
                 [False, True, False])
    every = band("occlusion speeds up every processor count (head)", [False, False, False])
    cores = band("the node renderer scales to 8 cores (7.95x)", [True, True])
    claim = reproduce.Claim("Figures 8-10", "occlusion speeds up every processor count (head)",
                            "c", "e", False)
    # The test over every count first; the 64-processor one, named so, without it.
    assert reproduce.over_the_band(claim, [at_64, every]) == "0 of 3 variations"
    assert reproduce.over_the_band(claim, [at_64]) == "at 64 processors: 1 of 3 variations"
    scaling = reproduce.Claim("Section 4", "the node renderer scales to 8 cores (7.95x)", "c",
                              "e", True)
    assert reproduce.over_the_band(scaling, [cores]) == "2 of 2 variations"
    untested = reproduce.Claim("Figure 11", "15 % opacity is about 30 % faster", "c", "e", True)
    assert reproduce.over_the_band(untested, [at_64, every, cores]) == "—"
