"""The tools around the simulator: sweeps, plots, the paper's reproduction, the host and MPI
checks (experiments/README.md), and the benchmarks in experiments.bench. Run them as modules
from the repository root, e.g. `.venv/bin/python -m experiments.reproduce --quick`."""
