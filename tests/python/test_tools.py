"""The Python tools in experiments/: sweep.py (built on run_experiment) and plotting.py."""

from __future__ import annotations

import csv
import io
import json
import subprocess
import sys

import pytest
from support import BUILD, ROOT, write_experiment

import sortlast

PAPER = """  <paper source="test values">
    <value processors="4" occlusion="on" quantity="speedup" value="3.5"/>
    <value processors="64" occlusion="on" quantity="speedup" value="20"/>
  </paper>
</experiment>"""


@pytest.fixture
def results_dir(tmp_path):
    path = write_experiment(tmp_path, nodes="1 2 4")
    path.write_text(path.read_text().replace("</experiment>", PAPER))
    sortlast.run_experiment(path, out=tmp_path / "out", jobs=2)
    return tmp_path / "out"


def run_sweep(*args):
    return subprocess.run([sys.executable, "-m", "experiments.sweep", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT)


def test_sweep_writes_the_rows_of_run_experiment(tmp_path):
    path = write_experiment(tmp_path, nodes="1 2 3")
    done = run_sweep(path, "--out", tmp_path / "sweep", "--jobs", "2", "--set", "image@width=40")
    assert done.returncode == 0, done.stderr
    assert "6/6" in done.stderr  # the progress display reached the end
    assert f"{tmp_path / 'sweep'}/results.csv" in done.stdout
    written = json.loads((tmp_path / "sweep" / "results.json").read_text())
    direct = sortlast.run_experiment(path, {"image@width": 40})
    strip = lambda rows: [{k: v for k, v in r.items() if not k.startswith("host_")} for r in rows]
    assert strip(written["rows"]) == strip(direct)


def test_sweep_reports_errors_and_needs_out_to_resume(tmp_path):
    path = write_experiment(tmp_path, nodes="1")
    bad = run_sweep(path, "--out", tmp_path / "o", "--set", "cluster@nodes=0")
    assert bad.returncode == 2 and "cluster@nodes" in bad.stderr
    assert run_sweep(path, "--resume").returncode == 2


def test_series_and_paper_points(plotting, results_dir):
    results = plotting.load_results(results_dir)
    lines = plotting.series(results, "frame_time_s")
    assert list(lines) == [(("occlusion", "off"),), (("occlusion", "on"),)]
    xs, ys = lines[(("occlusion", "on"),)]
    assert xs == [2, 4, 8] and all(y > 0 for y in ys)
    points = plotting.paper_points(results, "speedup")
    assert (( ("occlusion", "on"),), 4, 3.5, "test values") in points
    assert any(px == 64.0 for _, px, _, _ in points)  # matches no row: placed by its conditions


def test_plots_are_png_files(plotting, results_dir, tmp_path):
    results = plotting.load_results(results_dir / "results.json")
    for plot in (plotting.plot_frame_time, plotting.plot_speedup):
        path = plot(results, tmp_path / "plots" / f"{plot.__name__}.png")
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 5000


def test_tables_carry_the_paper_values(plotting, results_dir):
    results = plotting.load_results(results_dir)
    header, rows = plotting.table_rows(results)
    assert header == ["nodes", "processors", "occlusion", "frame_time_s", "speedup",
                      "paper speedup", "rel. error speedup"]
    matched = [r for r in rows if r[5] is not None]
    assert len(matched) == 1 and matched[0][1] == 4 and matched[0][2] == "on"
    assert matched[0][6] == pytest.approx((matched[0][4] - 3.5) / 3.5)
    markdown = plotting.table_markdown(results)
    assert markdown.splitlines()[0].startswith("| nodes | processors | occlusion |")
    assert len(markdown.splitlines()) == 2 + len(results["rows"])
    parsed = list(csv.reader(io.StringIO(plotting.table_csv(results))))
    assert parsed[0] == header and float(parsed[1][3]) == results["rows"][0]["frame_time_s"]


def test_plotting_command_line(plotting, results_dir, tmp_path):
    assert plotting.main([str(results_dir), "--out", str(tmp_path / "report"),
                          "--quantity", "frame_time_s", "--quantity", "bytes_sent"]) == 0
    for name in ("frame_time.png", "bytes_sent.png", "table.md", "table.csv"):
        assert (tmp_path / "report" / name).stat().st_size > 0
    with pytest.raises(SystemExit):
        plotting.main([str(results_dir), "--quantity", "no_such_column"])


def fake_results(nodes=(1, 2, 4)):
    """A run of nodes x compression x occlusion whose frame times make every gain known:
    occlusion halves the frame time, LZO takes a quarter off; speedup = 1 / frame time."""
    rows = []
    for n in nodes:
        for compression in ("none", "lzo"):
            for occlusion in ("off", "on"):
                t = 1.0 / n * (0.5 if occlusion == "on" else 1) * (0.75 if compression == "lzo"
                                                                    else 1)
                rows.append({"nodes": n, "processors": 2 * n, "compression": compression,
                             "occlusion": occlusion, "frame_time_s": t, "speedup": 1 / t})
    columns = ["nodes", "processors", "compression", "occlusion", "frame_time_s", "speedup"]
    return {"experiment": "fake", "columns": columns, "rows": rows, "paper": []}


def test_summary_gives_each_gain_per_node_count(tmp_path, capsys):
    from experiments import summary
    lines = summary.summary_lines(fake_results())
    assert len(lines) == 3 + 3 and all(len(line) <= 100 for line in lines)
    assert "occl none" in lines[1] and "lzo occl on" in lines[1]
    # nodes 4: speedups plain 4, lzo 5.33, occl 8, lzo+occl 10.67; occlusion's gain 2 at each
    # compression; compression's gain 1.33 at each occlusion setting.
    assert lines[-1].split() == ["4", "8", "|", "4.00", "5.33", "8.00", "10.67", "|", "2.00",
                                 "2.00", "|", "1.33", "1.33"]
    # Without an occlusion dimension: no occlusion gain, and a missing variant is a dash.
    plain = fake_results()
    plain["rows"] = [r for r in plain["rows"] if r["occlusion"] == "off"][:-1]
    lines = summary.summary_lines(plain)
    assert "occl none" not in lines[1]
    assert lines[-1].split() == ["4", "8", "|", "4.00", "-", "|", "-"]

    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "results.json").write_text(json.dumps(fake_results()))
    assert summary.main([str(tmp_path / "run")]) == 0
    assert (tmp_path / "run" / "speedup.png").read_bytes()[:4] == b"\x89PNG"
    out, err = capsys.readouterr()
    assert f"plot: {tmp_path / 'run' / 'speedup.png'}" in out
    assert summary.main([str(tmp_path)]) == 2  # no results.json there
    assert "results.json" in capsys.readouterr().err


def test_busy_machine_share_from_proc_stat():
    """The timing tools' "other processes used X %" (experiments/reportlib.py): /proc/stat's
    cpu line read as sortlast calibrate reads it, and the report's warning past 10 %."""
    from experiments.reportlib import BUSY_SHARE, BusyMachine, parse_proc_stat

    busy, total = parse_proc_stat("cpu  1000 50 300 8000 100 20 30 0 400 0\ncpu0 1 2 3 4 5 6 7 8\n",
                                  100.0)
    assert busy == pytest.approx(14.0) and total == pytest.approx(95.0)  # guest not counted twice
    assert parse_proc_stat("cpu0 10 0 10 80 0 0 0\n", 100.0) is None
    assert parse_proc_stat("cpu 10 0 10\n", 100.0) is None
    assert "not figures of record" in BusyMachine.sentence(BUSY_SHARE + 0.01)
    assert "not figures of record" not in BusyMachine.sentence(BUSY_SHARE)
    assert "unknown" in BusyMachine.sentence(None)
    share = BusyMachine().start()
    sum(i * i for i in range(200000))  # some time of our own passes
    value = share.share()
    assert value is None or 0.0 <= value <= 1.0


def test_the_memory_latency_probe_in_the_timing_reports():
    """`sortlast probe` as the timing tools record it (experiments/reportlib.py): a latency from
    the binary, none without it, and the report's warning when the start and end differ by more
    than half."""
    from experiments.reportlib import BusyMachine, memory_latency_ns

    ns = memory_latency_ns(BUILD / "sortlast")
    assert ns is not None and ns > 0
    assert memory_latency_ns(None) is None
    assert memory_latency_ns(BUILD / "no-such-binary") is None
    assert BusyMachine.latency_sentence(None, 30.0) == ""
    steady = BusyMachine.latency_sentence(20.0, 29.0)
    assert "20 ns at the start, 29 ns at the end." in steady and "spells" not in steady
    assert "different spells" in BusyMachine.latency_sentence(20.0, 31.0)
    assert "different spells" in BusyMachine.latency_sentence(150.0, 60.0)
    sentence = BusyMachine.sentence(0.01, (20.0, 21.0))
    assert sentence.startswith("Other processes used 1 %") and "21 ns at the end" in sentence
    probes = BusyMachine(BUILD / "sortlast").start().latencies()
    assert all(x is not None and x > 0 for x in probes)
    # The probe command itself: one line per repeat, a summary past one, bad sizes refused.
    out = subprocess.run([str(BUILD / "sortlast"), "probe", "--bytes", "65536", "--loads",
                          "1000", "--repeats", "2"], capture_output=True, text=True, check=True)
    lines = out.stdout.splitlines()
    assert len(lines) == 3 and lines[0].startswith("memory latency ")
    assert lines[2].startswith("least ") and "over 2 repeats" in lines[2]
    bad = subprocess.run([str(BUILD / "sortlast"), "probe", "--bytes", "8"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "--bytes" in bad.stderr
    # The benchmarks' headers (experiments/bench/benchlib.py).
    from experiments.bench import benchlib

    header: dict = {}
    benchlib.probe_into(header, "start", BUILD / "sortlast")
    assert benchlib.latency_words(header) == ""  # no end yet
    benchlib.probe_into(header, "end", BUILD / "no-such-binary")
    assert header["memory_latency_ns_end"] is None and benchlib.latency_words(header) == ""
    header.update(memory_latency_ns_start=20.4, memory_latency_ns_end=141.0)
    assert benchlib.latency_words(header) == ("; memory latency (`sortlast probe`) 20 ns at "
                                              "start, 141 ns at end")
