"""Benchmarks of the kernel, the simulator and the dataset readers, and the peer comparison with
VTK (experiments/bench/README.md). Run them as modules from the repository root, e.g.
`python3 -m experiments.bench.kernel_bench --quick`."""
