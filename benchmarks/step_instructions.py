"""Instructions per macro step of the monolithic loop, the bare FMU loop and the master: a count that does not drift.

Wall times on a shared virtual machine drift by tens of percent from one minute to the next; the number of
machine instructions a step executes does not. This runs each loop under valgrind's callgrind (``apt install
valgrind``; about 30 s per run here) on ``steady.json`` PM for two stop times and divides the difference of
the two counts by the steps between them, which cancels the start-up (imports, loading the FMUs,
initialization). The hash seed is fixed, so dictionaries probe alike in both runs.

Instructions are not time: a step through the FMI calls executes its instructions more slowly than the tight
monolithic loop does (more calls across libraries, more cache misses), so the ratios here are lower than
``python -m cosim.bench``'s. They show what a change removed, independent of the machine's load.

Usage::

    python benchmarks/step_instructions.py [--modes mono bare master reactive] [--tree PATH]

``reactive`` is the monolithic loop on ``steady_reactive.json`` PM (the reactive plant with the head free, the
same 5 ms step), printed against ``mono``: the cost item of docs/performance.md in a count that does not drift.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHORT, LONG, STEP = 0.5, 2.5, 0.005  # [s] the two stop times, and steady.json's step

# one process: the loop named by argv[2] over steady.json PM up to argv[3] s, with the tree argv[1] first on the path
_RUN = """
import sys, tempfile
sys.path.insert(0, sys.argv[1])
mode, stop = sys.argv[2], float(sys.argv[3])
from cosim.tools.bench import SCENARIO, _system, monolithic
_, system = _system(SCENARIO, "PM", stop)
if mode == "mono":
    monolithic(stop=stop)
elif mode == "reactive":
    from cosim.tools.bench import REACTIVE_SCENARIO
    monolithic(REACTIVE_SCENARIO, stop=stop)
elif mode == "bare":
    from cosim.stepping.algorithm import bare_loop
    bare_loop(system)
else:
    from cosim.stepping.algorithm import simulate
    from cosim.stepping.recorder import CsvRecorder
    with tempfile.TemporaryDirectory() as d:
        rec = CsvRecorder(d + "/run.csv")
        simulate(system, [rec])
        rec.close()
"""


def instructions(tree: Path, mode: str, stop: float) -> int:
    """Instructions callgrind counts for one run of ``mode`` to ``stop`` [s]."""
    env = dict(os.environ, PYTHONHASHSEED="0")
    cmd = ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", sys.executable, "-c", _RUN]
    out = subprocess.run(cmd + [str(tree), mode, str(stop)], env=env, capture_output=True, text=True, check=True)
    match = re.search(r"I\s+refs:\s+([\d,]+)", out.stderr)
    if match is None:
        raise RuntimeError(f"{mode}: no instruction count in valgrind's output:\n{out.stderr[-2000:]}")
    return int(match.group(1).replace(",", ""))


def per_step(tree: Path, mode: str) -> float:
    """Instructions per macro step of ``mode``: the difference between the two stop times over their steps."""
    steps = round((LONG - SHORT) / STEP)
    return (instructions(tree, mode, LONG) - instructions(tree, mode, SHORT)) / steps


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--modes", nargs="+", default=["mono", "bare", "master"], choices=["mono", "bare", "master", "reactive"]
    )
    parser.add_argument("--tree", type=Path, default=REPO, help="the source tree to measure (default: this one)")
    args = parser.parse_args(argv)
    if shutil.which("valgrind") is None:
        print("error: valgrind not found (apt install valgrind)", file=sys.stderr)
        return 2
    counts = {}
    for mode in args.modes:
        counts[mode] = per_step(args.tree.resolve(), mode)
        ratio = f" ({counts[mode] / counts['mono']:.3f} x mono)" if "mono" in counts and mode != "mono" else ""
        print(f"{mode:>7}: {counts[mode] / 1e6:.3f} M instructions per macro step{ratio}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
