"""The paired-frame kernel benchmark (experiments/bench/kernel_pairs.py): its ratios and their
split by order on made-up times, its argument errors, and a --quick run end to end on the head
CT. Structure, not timings."""

from __future__ import annotations

import json

import pytest
from support import sortlast  # noqa: F401  (the build tree's package, for kernel_pairs)

from experiments.bench import benchlib as bl
from experiments.bench import kernel_pairs as kp


def test_pairs_give_baseline_over_variant_by_order():
    p = kp.Pairs("nearest")
    # Baseline first: the variant second, helped by the cache: 100/80; variant first: 100/90.
    for i in range(6):
        first = i % 2 == 0
        p.add(0.100, 0.080 if first else 0.090, first)
    assert p.ratios(True) == pytest.approx([1.25] * 3)
    assert p.ratios(False) == pytest.approx([100 / 90] * 3)
    s = p.summary()
    assert s["pairs"] == 6
    assert s["speed_baseline_first"] == pytest.approx(1.25)
    assert s["speed_variant_first"] == pytest.approx(100 / 90)
    assert s["speed"] == pytest.approx((1.25 + 100 / 90) / 2)  # median of an even count
    assert (s["speed_min"], s["speed_max"]) == pytest.approx((100 / 90, 1.25))
    assert s["baseline_ms"] == pytest.approx(100.0) and s["variant_ms"] == pytest.approx(85.0)


def test_a_frame_time_that_is_not_positive_and_no_pairs_are_errors():
    p = kp.Pairs("int16")
    with pytest.raises(bl.BenchError, match="int16.*not positive"):
        p.add(0.1, 0.0, True)
    with pytest.raises(bl.BenchError, match="no pairs"):
        p.summary()


def test_blocks_rotate_the_build_order_and_share_the_rounds():
    orders = kp.build_orders(["baseline", "control", "nearest"], 4)
    assert orders == [["baseline", "control", "nearest"], ["control", "nearest", "baseline"],
                      ["nearest", "baseline", "control"], ["baseline", "control", "nearest"]]
    # Over as many blocks as renderers, each renderer is built once in every position.
    for name in ("baseline", "control", "nearest"):
        assert sorted(o.index(name) for o in orders[:3]) == [0, 1, 2]
    assert kp.block_rounds(30, 4) == [8, 8, 7, 7]
    assert kp.block_rounds(2, 2) == [1, 1]
    # One per renderer with bricks of its own: nearest renders on the baseline's.
    assert kp.parse_arguments(["--variants", "nearest,post"]).blocks == 3
    assert kp.parse_arguments(["--variants", "nearest,post", "--bricks", "own"]).blocks == 4
    assert kp.parse_arguments(["--quick"]).blocks == 2  # no more than the rounds


@pytest.mark.parametrize("argv, message", [
    (["--variants", "nearest,bogus"], "unknown bogus"),
    (["--variants", "trilinear"], "is the baseline"),
    (["--pairs", "0"], "--pairs must be >= 1"),
    (["--size", "64by48"], "--size"),
    (["--step", "-1"], "--step must be > 0"),
    (["--out", "x.csv"], "unknown suffix"),
    (["--pairs", "3", "--blocks", "4"], "--blocks must lie in [1, --pairs = 3]"),
    (["--blocks", "0"], "--blocks must lie in"),
])
def test_bad_arguments_exit_2_naming_the_option(argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        kp.parse_arguments(argv)
    assert e.value.code == 2
    assert message in capsys.readouterr().err


def test_a_quick_run_pairs_every_variant_with_the_baseline(tmp_path):
    out = tmp_path / "pairs.json"
    assert kp.main(["--quick", "--dataset", "head-ct", "--variants", "nearest,post",
                    "--out", str(out), "--out", str(tmp_path / "pairs.md")]) == 0
    data = json.loads(out.read_text())
    names = [s["variant"] for s in data["summaries"]]
    assert names == ["control", "nearest", "post"]
    for s in data["summaries"]:
        assert s["pairs"] == 2 and s["speed"] > 0
        assert s["speed_baseline_first"] is not None and s["speed_variant_first"] is not None
    for p in data["pairs"]:
        assert p["baseline_first"] == [True, False]  # the order alternates
    # Two blocks, one round each, the second building the renderers with bricks of their own
    # in the rotated order; nearest renders on the baseline's bricks, post on its own.
    assert data["build_orders"] == [["baseline", "control", "post"],
                                    ["control", "post", "baseline"]]
    assert [s["bricks"] for s in data["summaries"]] == ["own", "the baseline's", "own"]
    c = data["counters"]
    # The control renders the baseline's frame; each variant its own kind of segment.
    assert c["control"] == {**c["trilinear"], "render_s": c["control"]["render_s"]}
    assert c["nearest"]["nearest_segments"] == c["nearest"]["segments"] > 0
    assert c["post"]["post_segments"] == c["post"]["segments"] > 0
    assert "| nearest | the baseline's | 2 |" in (tmp_path / "pairs.md").read_text()
