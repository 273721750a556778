"""Step convergence of the shipped system: every reported number at several communication steps, both algorithms.

``python benchmarks/step_convergence.py [--scenario steady.json] [--variants PM VMM] [--steps 0.25e-3 1e-3 ...]
[--reference 1e-4] [--stop 30] [--out results/step_convergence]``

Runs the scenario through the built FMUs and the master at each step under Jacobi and Gauss-Seidel, and at the
reference step under Gauss-Seidel, then prints, per variant, segment and metric, the relative deviation from
the reference, and the same for the system cut at the joint torques (plant in torque mode) at the reference step. The
table goes to ``<out>/step_convergence.md`` and the raw
numbers to ``<out>/step_convergence.json``; docs/master.md quotes it.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from cosim.inputs.scenario import scenario_document  # noqa: E402
from cosim.simulation.master import run_scenario  # noqa: E402

#: (summary key, label, kind): every number is compared relatively to the reference.
METRICS = (
    ("mean_speed", "mean speed", "rel"),
    ("efficiency_printed", "efficiency as printed", "rel"),
    ("efficiency_positive", "efficiency, positive power", "rel"),
    ("efficiency_mean_product_positive", "mean thrust x mean speed / P+", "rel"),
    ("phase_lag_joint1_deg", "joint-1 lag", "rel"),
    ("M1_amplitude", "M1 amplitude", "rel"),
    ("M2_amplitude", "M2 amplitude", "rel"),
)


def torque_cut(data: dict) -> dict:
    """The same system cut at the joint torques: the controller's M1, M2 drive a plant in torque mode."""
    data = copy.deepcopy(data)
    data["connections"] = [
        c for c in data["connections"] if not (c[0].startswith("controller.") and c[1].startswith("plant."))
    ]
    data["connections"] += [["controller.M1", "plant.M1"], ["controller.M2", "plant.M2"]]
    data["components"]["plant"].setdefault("start", {})["actuation"] = "torque"
    return data


def run(
    scenario: Path,
    variant: str,
    step: float,
    algorithm: str,
    stop: float,
    out: Path,
    cut: str = "muscle",
    sets: dict | None = None,
) -> dict:
    data = scenario_document(scenario)  # karman.json extends steady.json: the merged document
    data = torque_cut(data) if cut == "torque" else copy.deepcopy(data)
    for key, value in (sets or {}).items():
        comp, _, var = key.partition(".")
        data["components"][comp].setdefault("start", {})[var] = value
    data["time"]["step"] = step
    t0 = time.perf_counter()
    outcome = run_scenario(
        scenario,
        out=out / f"{variant}_{algorithm}_{step:g}_{cut}",
        variants=[variant],
        stop=stop,
        algorithm=algorithm,
        plots=False,
        data=data,
    )
    wall = time.perf_counter() - t0
    v = outcome.summary["variants"][variant]
    if v["status"] != "ok":
        return {"status": v["status"], "error": v.get("error"), "wall_s": wall}
    segs = v["metrics"]["segments"]
    return {"status": "ok", "wall_s": wall, "segments": [{k: s.get(k) for k, _, _ in METRICS} for s in segs]}


def deviation(x, ref, kind: str) -> float | None:
    if x is None or ref is None:
        return None
    return (x - ref) / abs(ref)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", type=Path, default=REPO / "steady.json")
    ap.add_argument("--variants", nargs="+", default=["PM", "VMM"])
    ap.add_argument("--steps", nargs="+", type=float, default=[0.25e-3, 1e-3, 2e-3, 5e-3, 10e-3])
    ap.add_argument("--reference", type=float, default=1e-4)
    ap.add_argument("--stop", type=float, default=30.0)
    ap.add_argument("--out", type=Path, default=REPO / "results" / "step_convergence")
    ap.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="COMP.VAR=VALUE",
        help="start values for every run, e.g. controller.gait_update=step",
    )
    a = ap.parse_args(argv)
    sets = {}
    for item in a.set:
        key, _, value = item.partition("=")
        try:
            sets[key] = json.loads(value)
        except ValueError:
            sets[key] = value
    a.out.mkdir(parents=True, exist_ok=True)
    raw: dict = {"scenario": a.scenario.name, "stop": a.stop, "reference_step": a.reference, "runs": {}}
    lines = []
    for variant in a.variants:
        ref = run(a.scenario, variant, a.reference, "gauss-seidel", a.stop, a.out, sets=sets)
        raw["runs"][f"{variant}/gauss-seidel/{a.reference:g}"] = ref
        print(f"{variant}: reference {a.reference * 1e3:g} ms ({ref['wall_s']:.1f} s)", file=sys.stderr)
        rows = {}
        # the same reference step with the cut at the joint torques (Gauss-Seidel): the two cuts must agree
        rows[("torque cut", a.reference)] = run(
            a.scenario, variant, a.reference, "gauss-seidel", a.stop, a.out, cut="torque", sets=sets
        )
        raw["runs"][f"{variant}/torque-cut/{a.reference:g}"] = rows[("torque cut", a.reference)]
        for alg in ("gauss-seidel", "jacobi"):
            for h in a.steps:
                r = run(a.scenario, variant, h, alg, a.stop, a.out, sets=sets)
                raw["runs"][f"{variant}/{alg}/{h:g}"] = r
                rows[(alg, h)] = r
                print(f"  {alg} {h * 1e3:g} ms: {r['status']} ({r['wall_s']:.1f} s)", file=sys.stderr)
        cols = [("torque cut", a.reference)] + [(alg, h) for alg in ("gauss-seidel", "jacobi") for h in a.steps]
        label = {"torque cut": "torque cut", "gauss-seidel": "GS", "jacobi": "J"}
        head = "| segment, metric | reference | " + " | ".join(f"{label[alg]} {h * 1e3:g} ms" for alg, h in cols) + " |"
        lines += [f"### {variant}", "", head, "|" + "---|" * (len(cols) + 2)]
        for i, seg in enumerate(ref["segments"]):
            for key, label, kind in METRICS:
                cells = []
                for c in cols:
                    r = rows[c]
                    if r["status"] != "ok":
                        cells.append(r["status"])
                        continue
                    d = deviation(r["segments"][i][key], seg[key], kind)
                    cells.append("-" if d is None else f"{100 * d:+.2f} %")
                refv = seg[key]
                lines.append(
                    f"| {i + 1}: {label} | {'-' if refv is None else f'{refv:.4g}'} | " + " | ".join(cells) + " |"
                )
        worst = {}
        for c in cols:
            r = rows[c]
            if r["status"] != "ok":
                worst[c] = None
                continue
            ds = [
                abs(deviation(r["segments"][i][k], seg[k], kind) or 0.0)
                for i, seg in enumerate(ref["segments"])
                for k, _, kind in METRICS
            ]
            worst[c] = max(ds)
        lines.append(
            "| largest deviation | | "
            + " | ".join("failed" if worst[c] is None else f"{100 * worst[c]:.2f} %" for c in cols)
            + " |"
        )
        lines.append("")
    text = "\n".join(lines)
    (a.out / "step_convergence.md").write_text(text + "\n")
    (a.out / "step_convergence.json").write_text(json.dumps(raw, indent=1) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
