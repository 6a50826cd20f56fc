#!/usr/bin/env python3
"""Dataset load/generate throughput and peak memory, with every brick needed and with the bricks
a sparse transfer function keeps (brick size 32).

    python3 -m experiments.bench.dataset_bench [--only head-ct,beetle,supernova] [--out F.md ...]

Each configuration is one `sortlast render` of a 64x48 image, so the run's time and memory are
the dataset's: loading (or generating) the voxels and building the bricks (scalar, gradient,
empty-space distance). "all" uses a transfer function that is nowhere transparent, so no brick
is culled; "sparse" uses the dataset's usual transfer function.
"""
from __future__ import annotations

import argparse
import re
import sys
import tempfile
from pathlib import Path

from experiments.bench import benchlib

DATASETS = {
    # name: (dataset element, voxels, bytes per source voxel, sparse transfer function element)
    "head-ct": ('<dataset name="head-ct"/>', 256 * 256 * 108, 2,
                '<transfer_function preset="head-tents"/>'),
    "beetle": ('<dataset generator="beetle" size="512" seed="1"/>', 512 ** 3, 2,
               '<transfer_function preset="isosurfaces" centres="1200 2400" half_width="300" '
               'opacity="0.3"/>'),
    "supernova": ('<dataset generator="supernova" size="864" seed="1"/>', 864 ** 3, 4,
                  '<transfer_function preset="isosurfaces" centres="0.5 0.8 1.1 1.4" '
                  'half_width="0.06" opacity="0.15"/>'),
}
ALL_TF = ('<transfer_function><point value="-1e30" color="1 1 1" opacity="0.01"/>'
          '</transfer_function>')

_BRICKS = re.compile(r"(\d+) of (\d+) kept \((\d+) culled\), ([\d.]+) MiB, ([\d.]+) B per owned "
                     r"voxel, build ([\d.]+) s")
_LOAD = re.compile(r"load ([\d.]+) s")


def scene_text(dataset: str, tf: str) -> str:
    return (f'<scene>\n  {dataset}\n  {tf}\n  <image width="64" height="48"/>\n'
            f'  <render step="0.5" brick_size="32" threads="2"/>\n</scene>\n')


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sortlast", default=str(benchlib.REPO / "build" / "sortlast"))
    ap.add_argument("--only", default=",".join(DATASETS), help="comma-separated dataset names")
    ap.add_argument("--out", action="append", default=[], help="write .md, .csv or .json")
    args = ap.parse_args()
    benchlib.check_out_option(ap, args)
    names = [n for n in args.only.split(",") if n]
    for n in names:
        if n not in DATASETS:
            print(f"dataset_bench: unknown dataset '{n}' (known: {', '.join(DATASETS)})",
                  file=sys.stderr)
            return 2
    sortlast = Path(args.sortlast)
    benchlib.check_sortlast(sortlast)
    header = ["dataset", "bricks needed", "kept / total", "brick MiB", "B per voxel",
              "load + build s", "MB/s (source)", "peak MiB"]
    rows, data = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            dataset, voxels, size, sparse_tf = DATASETS[name]
            for label, tf in (("all", ALL_TF), ("sparse", sparse_tf)):
                path = Path(tmp) / f"{name}-{label}.xml"
                path.write_text(scene_text(dataset, tf))
                benchlib.log(f"{name}, {label} bricks")
                run = benchlib.run_sortlast(sortlast, path, [], log=benchlib.log)
                m = _BRICKS.search(run.lines.get("bricks", ""))
                load = _LOAD.search(run.lines.get("dataset", ""))
                if not m or not load:
                    raise benchlib.BenchError("unexpected output: " + str(run.lines))
                seconds = float(load[1]) + float(m[6])
                mbps = voxels * size / seconds / 1e6
                rows.append([name, label, f"{m[1]} / {m[2]}", m[4], m[5], f"{seconds:.2f}",
                             f"{mbps:.1f}", benchlib.fmt_num(run.peak_mib)])
                data.append({"dataset": name, "bricks": label, "kept": int(m[1]),
                             "total": int(m[2]), "brick_mib": float(m[4]),
                             "seconds": seconds, "mb_per_s": mbps, "peak_mib": run.peak_mib})
    md = "# Dataset load and brick build\n\n" + benchlib.markdown_table(header, rows) + "\n"
    print(md)
    benchlib.write_outputs(args.out, md, benchlib.csv_text(header, rows), {"rows": data})
    return 0


if __name__ == "__main__":
    sys.exit(main())
