"""Peak memory of a run against its length: ``steady.json`` PM, plots included, at two stop times.

``python benchmarks/memory.py [--short 30] [--long 600] [--tables]``

Each run is its own child process (``python -m cosim.master steady.json --variant PM --stop T`` into a
temporary folder), so one run's memory cannot hide in another's. The peak is the child's maximum resident set
size (``resource.getrusage(RUSAGE_CHILDREN).ru_maxrss`` after it ends, the kernel's high-water mark of the
process). ``--tables`` runs the children through ``run_scenario(..., tables=True)`` instead, which keeps every
value in memory, for comparison. Prints both peaks [MB], the long run's CSV size and their ratio; the target
is a ratio within 1.10. 600 s at 5 ms is 120,000 steps, about half a minute here.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

_WITH_TABLES = (
    "import sys; from cosim.master import run_scenario; "
    "o = run_scenario('steady.json', out=sys.argv[2], variants=['PM'], stop=float(sys.argv[1]), "
    "tables=True); sys.exit(0 if o.ok else 1)"
)


def peak_mb(stop: float, tables: bool) -> tuple[float, float, float]:
    """Peak resident memory [MB], wall time [s] and CSV size [MB] of one run in a fresh child process."""
    with tempfile.TemporaryDirectory(prefix="cosim-memory-") as out:
        if tables:
            cmd = [sys.executable, "-c", _WITH_TABLES, str(stop), out]
        else:
            cmd = [
                sys.executable,
                "-m",
                "cosim.master",
                "steady.json",
                "--variant",
                "PM",
                "--stop",
                str(stop),
                "--out",
                out,
                "--quiet",
            ]
        before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        t0 = time.perf_counter()
        subprocess.run(
            cmd, cwd=REPO, check=True, env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg"}
        )
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        size = (Path(out) / "PM.csv").stat().st_size / 2**20
    # ru_maxrss of the children is the largest of any child so far [KiB on Linux]: run the short one first
    if after <= before:
        raise SystemExit(f"the {stop:g} s run did not exceed an earlier child's peak; run the shorter one first")
    return after / 1024.0, wall, size


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--short", type=float, default=30.0, help="stop time of the short run [s]")
    p.add_argument("--long", type=float, default=600.0, help="stop time of the long run [s]")
    p.add_argument("--tables", action="store_true", help="keep every value in memory (run_scenario(tables=True))")
    args = p.parse_args(argv)
    if not args.long > args.short:
        p.error("--long must exceed --short")
    short, ws, ss = peak_mb(args.short, args.tables)
    long_, wl, sl = peak_mb(args.long, args.tables)
    print(f"steady.json PM, plots included{', tables kept' if args.tables else ''}:")
    print(f"  {args.short:6g} s: peak {short:7.1f} MB  ({ws:5.1f} s, CSV {ss:6.1f} MB)")
    print(f"  {args.long:6g} s: peak {long_:7.1f} MB  ({wl:5.1f} s, CSV {sl:6.1f} MB)")
    print(f"  ratio {long_ / short:.3f} (target <= 1.10)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
