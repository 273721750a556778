"""Peak memory of a run against its length: ``steady.json`` PM, plots included, at two stop times.

``python benchmarks/memory.py [--short 30] [--long 600] [--tables]``

Each run is its own child process (:func:`cosim.tools.bench.peak_rss`: ``python -m cosim.master steady.json
--variant PM --stop T`` into a temporary folder), so one run's memory cannot hide in another's; the peak is that
child's maximum resident set size as ``os.wait4`` reports it. ``--tables`` runs the children through
``run_scenario(..., tables=True)`` instead, which keeps every value in memory, for comparison. Prints both
peaks [MB] and their ratio; the target is a ratio within 1.10 (``python -m cosim.bench`` measures it too).
600 s at 5 ms is 120,000 steps, about half a minute here.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from cosim.tools.bench import peak_rss  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--short", type=float, default=30.0, help="stop time of the short run [s]")
    p.add_argument("--long", type=float, default=600.0, help="stop time of the long run [s]")
    p.add_argument("--tables", action="store_true", help="keep every value in memory (run_scenario(tables=True))")
    args = p.parse_args(argv)
    if not args.long > args.short:
        p.error("--long must exceed --short")
    (short, ws), (long_, wl) = peak_rss(args.short, args.tables), peak_rss(args.long, args.tables)
    print(f"steady.json PM, plots included{', tables kept' if args.tables else ''}:")
    print(f"  {args.short:6g} s: peak {short:7.1f} MB  ({ws:5.1f} s)")
    print(f"  {args.long:6g} s: peak {long_:7.1f} MB  ({wl:5.1f} s)")
    print(f"  ratio {long_ / short:.3f} (target <= 1.10)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
