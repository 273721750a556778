"""Cost of running FMUs in worker processes (``--workers``, cosim.worker) against in-process, per macro step.

``python benchmarks/worker_cost.py [--stop 3] [--repeats 3] [--fmu-dir DIR]``

Two systems, each run alternately in-process and with every FMU in a worker process, ``--repeats`` times:

1. ``steady.json`` (PM variant): our three pythonfmu FMUs, recording every output;
2. the C test FMU ``tests/fakes/faulty_c`` alone, with a trivial step: the cost of the round trips themselves
   (one setReal, one doStep, one getReal per step; setReal gets no answer).

Prints the fastest and the median microseconds per macro step of each, and the differences. Also checks that the two
paths
wrote the same CSV, byte for byte. The machines are shared: compare within one run.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from cosim.simulation.master import run_scenario  # noqa: E402


def measure(
    path: Path, data: dict | None, variant: str | None, stop: float, repeats: int, fmu_dir: Path | None, tmp: Path
) -> dict[bool, list[float]]:
    us: dict[bool, list[float]] = {False: [], True: []}
    csv: dict[bool, bytes] = {}
    for r in range(repeats):
        for workers in (False, True):
            out = tmp / f"{path.stem}_{workers}_{r}"
            o = run_scenario(
                path,
                out=out,
                variants=[variant] if variant else None,
                stop=stop,
                plots=False,
                fmu_dir=fmu_dir,
                data=data,
                workers=workers,
            )
            ((name, result),) = o.results.items()
            assert result.status == "ok", result.error
            us[workers].append(result.us_per_step)
            text = (out / f"{name}.csv").read_bytes()
            assert csv.setdefault(workers, text) == text
    assert csv[False] == csv[True], "the worker path wrote different numbers"
    return us


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop", type=float, default=3.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--fmu-dir", type=Path, default=None)
    args = ap.parse_args()
    from tests.fakes.faulty_c.build import build

    with tempfile.TemporaryDirectory(prefix="robofish_worker_cost_") as tmp:
        tmp = Path(tmp)
        faulty = build(tmp / "fakes")
        trivial = {
            "components": {"f": {"fmu": str(faulty)}},
            "connections": [],
            "time": {"stop": args.stop, "step": 0.001},
            "recording": {"variables": ["f.y"]},
        }
        rows = [
            (
                "steady.json PM, 3 pythonfmu FMUs",
                measure(REPO / "steady.json", None, "PM", args.stop, args.repeats, args.fmu_dir, tmp),
            ),
            (
                "one trivial C FMU",
                measure(
                    tmp / "trivial.json",
                    json.loads(json.dumps(trivial)),
                    None,
                    args.stop,
                    args.repeats,
                    args.fmu_dir,
                    tmp,
                ),
            ),
        ]
    print(
        f"us per macro step over {args.repeats} runs each (fastest, median): the fastest is the least disturbed by load"
    )
    print(f"{'system':36s} {'in-process':>14s} {'workers':>14s} {'difference':>14s}")
    for label, us in rows:
        a = min(us[False]), statistics.median(us[False])
        b = min(us[True]), statistics.median(us[True])
        print(f"{label:36s} {a[0]:6.0f} {a[1]:7.0f} {b[0]:6.0f} {b[1]:7.0f} {b[0] - a[0]:+6.0f} {b[1] - a[1]:+7.0f}")


if __name__ == "__main__":
    main()
