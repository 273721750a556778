"""Step convergence of the reactive scenarios: still water at a step and its half, the street as an ensemble.

``python benchmarks/reactive_convergence.py --scenario steady_reactive.json --steps 1e-3 5e-4``
``python benchmarks/reactive_convergence.py --scenario karman_reactive.json --steps 1e-3 --reference 1e-4
--phases 0 0.15 0.3 0.45 [--laterals -0.15] [--stop 30] [--jobs 2] [--out results/reactive_convergence]``

The scenario's pure models run in this process (or its workers) through the master (``"model"`` components: the
numbers of the built FMUs, bit for bit, tests/system), Gauss-Seidel as shipped, and each variant's segments are read
with the metrics' own steady windows (docs/metrics.md). Every step is compared with the reference step
(``--reference``, else the smallest step: give a step and its half for the half-step change). Without ``--phases`` a
step is one run; with ``--phases`` (the street's ``x_vortex`` [m], its phase at t = 0) and ``--laterals`` (its
centreline ``y_centre`` [m]) each step is an ensemble of one run per street start, and the table gives, per metric,
the ensemble mean and its standard error at each step, the change of the mean against the reference step, and the
largest change of a single path (the same start at the two steps). A free fish among the vortices follows a path
that the step changes, so a single path is not expected to converge while the ensemble mean may. The tables go to
``<out>/<scenario stem>.md`` and the raw numbers to ``<out>/<scenario stem>.json``.
"""

from __future__ import annotations

import argparse
import copy
import itertools
import json
import math
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from cosim.inputs.scenario import scenario_document  # noqa: E402
from cosim.simulation.master import run_scenario  # noqa: E402
from fmus import model_reference  # noqa: E402

#: (summary key, label): the key numbers of the scenarios' first results.
METRICS = (
    ("mean_speed", "mean speed [m/s]"),
    ("speed_error", "speed error [1]"),
    ("positive_joint_power", "P+ [W]"),
    ("efficiency_positive", "eta+ [1]"),
    ("efficiency_printed", "efficiency as printed [1]"),
    ("eta_tow", "tow efficiency [1]"),
)


def one_run(scenario: str, variants: list[str], step: float, stop: float, start: dict) -> dict:
    """The scenario's pure models at ``step`` [s] to ``stop`` [s] with the flow field's ``start`` values; per
    variant its status and each segment's metrics."""
    data = scenario_document(REPO / scenario)
    for comp, spec in data["components"].items():
        spec.pop("fmu", None)
        spec["model"] = model_reference(comp)
    data["components"]["flowfield"].setdefault("start", {}).update(start)
    data["time"].update(step=step, stop=stop)
    data["events"] = [e for e in data.get("events", []) if e["time"] < stop]
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="reactive-convergence-") as tmp:
        outcome = run_scenario(REPO / scenario, out=Path(tmp), variants=variants, data=data, plots=False, quiet=True)
    runs = {}
    for name, entry in outcome.summary["variants"].items():
        segs = (entry.get("metrics") or {}).get("segments") or []
        runs[name] = {
            "status": entry.get("status"),
            # the key numbers, and what the first-results table also quotes (not compared)
            "segments": [
                {k: s.get(k) for k, _ in METRICS} | {k: s.get(k) for k in ("window", "power_budget")} for s in segs
            ],
        }
    return {"step": step, "start": start, "wall_s": time.perf_counter() - t0, "variants": runs}


def _mean_se(xs: list[float]) -> tuple[float, float]:
    n = len(xs)
    m = sum(xs) / n
    if n < 2:
        return m, math.nan
    sd = math.sqrt(sum((x - m) ** 2 for x in xs) / (n - 1))
    return m, sd / math.sqrt(n)


def _fmt(x: float) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.4g}"


def tables(raw: dict) -> str:
    """The markdown tables of one scenario's runs (see the module docstring)."""
    steps = raw["steps"]
    ref = raw["reference"] or steps[-1]
    by = {}  # (step, member index) -> run
    for r in raw["runs"]:
        by[(r["step"], raw["members"].index(r["start"]))] = r
    members = range(len(raw["members"]))
    lines = []
    for variant in raw["variants"]:
        cols = [h for h in steps if h != ref]
        ens = len(raw["members"]) > 1
        lines += [f"### {variant}", ""]
        if ens:
            head = f"| segment, metric | reference {ref * 1e3:g} ms (mean ± s.e.) | "
            head += " | ".join(f"{h * 1e3:g} ms (mean ± s.e.) | mean vs ref | largest single path" for h in cols)
        else:
            head = f"| segment, metric | {ref * 1e3:g} ms | " + " | ".join(f"{h * 1e3:g} ms | change" for h in cols)
        lines += [head + " |", "|" + "---|" * (2 + (3 if ens else 2) * len(cols))]
        nseg = len(by[(ref, 0)]["variants"][variant]["segments"])
        for i in range(nseg):
            for key, label in METRICS:

                def vals(h, key=key, i=i, variant=variant):
                    return [by[(h, k)]["variants"][variant]["segments"][i][key] for k in members]

                rv = vals(ref)
                rm, rse = _mean_se(rv)
                cells = [f"{_fmt(rm)} ± {_fmt(rse)}" if ens else _fmt(rm)]
                for h in cols:
                    hv = vals(h)
                    hm, hse = _mean_se(hv)
                    absolute = key == "speed_error"  # a difference of a small number: absolute, in points
                    d = hm - rm if absolute else (hm - rm) / abs(rm)
                    dcell = f"{100 * d:+.2f} pt" if absolute else f"{100 * d:+.2f} %"
                    if ens:
                        single = max(
                            abs(x - y) if absolute else abs(x - y) / abs(y) for x, y in zip(hv, rv, strict=True)
                        )
                        cells += [f"{_fmt(hm)} ± {_fmt(hse)}", dcell, f"{100 * single:.2f} {'pt' if absolute else '%'}"]
                    else:
                        cells += [_fmt(hm), dcell]
                lines.append(f"| {i + 1}: {label} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="steady_reactive.json")
    ap.add_argument("--variants", nargs="+", default=["PM", "VMM"])
    ap.add_argument("--steps", nargs="+", type=float, required=True, help="communication steps [s]")
    ap.add_argument("--reference", type=float, default=None, help="reference step [s] (default: the smallest)")
    ap.add_argument("--phases", nargs="*", type=float, default=[], help="the street's x_vortex values [m]")
    ap.add_argument("--laterals", nargs="*", type=float, default=[], help="the street's y_centre values [m]")
    ap.add_argument("--stop", type=float, default=30.0)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--out", type=Path, default=REPO / "results" / "reactive_convergence")
    a = ap.parse_args(argv)
    steps = sorted(set(a.steps) | ({a.reference} if a.reference else set()), reverse=True)
    members = [
        {k: v for k, v in (("x_vortex", x), ("y_centre", y)) if v is not None}
        for x, y in itertools.product(a.phases or [None], a.laterals or [None])
    ]
    jobs = [(a.scenario, a.variants, h, a.stop, m) for h in steps for m in members]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=a.jobs) as pool:
        runs = list(pool.map(one_run, *zip(*jobs, strict=True)))
    for r in runs:
        print(f"{r['step'] * 1e3:g} ms {r['start']}: {r['wall_s']:.0f} s", file=sys.stderr)
    raw = {
        "scenario": a.scenario,
        "variants": a.variants,
        "steps": steps,
        "reference": a.reference,
        "members": members,
        "stop": a.stop,
        "runs": runs,
        "wall_s": time.perf_counter() - t0,
    }
    a.out.mkdir(parents=True, exist_ok=True)
    stem = Path(a.scenario).stem
    text = tables(copy.deepcopy(raw))
    (a.out / f"{stem}.md").write_text(text + "\n")
    (a.out / f"{stem}.json").write_text(json.dumps(raw, indent=1) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
