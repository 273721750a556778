"""The reactive verdict's still-water comparisons rerun at a step where VMM converges.

``python benchmarks/reactive_verdict_step.py [--steps 1e-3 5e-4 1.25e-4 6.25e-5] [--jobs 2] [--work DIR]
[--committed results/study_reactive] [--out results/study_reactive_step]``

The reactive study (``python -m cosim.study --model reactive``) runs still water at 1 ms
(sweeps/reactive/steady_reactive_stiff.json) and checks it at 0.5 ms, where VMM's numbers are not converged
(docs/step_convergence.md: from 0.125 ms every key number moves by under 0.7 % at half the step). This reruns the
runs of each still-water comparison of its verdict (``tables.json``: ``shipped`` and ``tuned``, 0.4 and 0.5 m/s,
PM and VMM: 8 runs) at each ``--steps`` value, each built from its committed point file (the sweep's base
scenario, axis values, variant, stop time, events and metrics, as :func:`cosim.studies.sweep.run_sweep` ran it)
with only the communication step changed, the step's scenario written as the study writes its half-step ones
(:func:`cosim.studies.study._half_step_scenarios`). The runs go through the study's own sweep, course extraction
and loading (:func:`cosim.studies.study.extract_course`, :func:`cosim.studies.study.load_all`), so the held speed is
the chord's and P+*, eta_tow follow from it as in the study.

The runs are chosen as the study's analysis chooses them (:func:`cosim.studies.study._shipped` on the stage-1
sweeps, :func:`cosim.studies.study._best` on the tuning grids, :func:`cosim.studies.study._rerun` on the half-step
sweeps) and checked against ``tables.json``. At the study's steps (1 ms, and 0.5 ms for its half-step reruns) the
reruns must reproduce the committed numbers to round-off: that checks that the run is the study's. At each step
the verdict is the study's :func:`cosim.studies.study._judge_steady` (:func:`cosim.studies.study.judge`) on that
step's runs, with the threshold of criterion (a) as the rule defines it, the largest change of P+* at half the
step over the 8 runs (:func:`cosim.studies.study._convergence`), from the pair (step, step / 2) where both were run,
else (2 step, step). The study's own verdict (Table 2's gains at 1 ms, the tuned at 0.5 ms, the 1 ms threshold)
is recomputed too and compared with ``tables.json``.

Writes ``<out>/verdict_step.csv`` (one row per comparison and step: both controllers' numbers, the criteria and
the verdict) and ``<out>/verdict_step.json`` (the runs, their committed points, the reproduction check, the
thresholds, the verdicts and the CPU time). The sweeps run in ``--work`` (default: a temporary folder, removed);
a kept ``--work`` folder resumes.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from cosim.inputs.rules import read_json  # noqa: E402
from cosim.studies import study  # noqa: E402
from cosim.studies.study import REACTIVE, SPEEDS  # noqa: E402

#: The verdict's still-water comparisons (tables.json's keys) and the flow they are in.
KINDS = ("shipped", "tuned")
FLOW = "steady"
VARIANTS = ("PM", "VMM")
#: The steps [s]: the study's 1 ms and its half-step 0.5 ms (reproduced), the converged 0.125 ms and its half.
STEPS = (1e-3, 5e-4, 1.25e-4, 6.25e-5)
#: (row key, CSV column stem): the numbers reported per run.
NUMBERS = (
    ("mean_speed", "mean_speed"),
    ("speed_error", "speed_error"),
    ("P_plus_star", "P_plus_star"),
    ("efficiency_positive", "eta_plus"),
    ("eta_tow", "eta_tow"),
)
#: The rule's flags per run (the speed along the chord within 2 %, the course within 10 deg and drift below 5 deg).
FLAGS = ("speed_held", "course_held")
#: The judgement's entries written per comparison.
CRITERIA = ("a", "b", "a_pm", "b_pm", "held", "course_held", "verdict")
CSV_NAME, JSON_NAME = "verdict_step.csv", "verdict_step.json"


class VerdictStepError(Exception):
    """The committed results do not hold what this check needs (a one-line message)."""


def _ms(step: float) -> str:
    return f"{step * 1e3:g} ms"


def committed_runs(committed: Path, rows: bool = False) -> list[dict]:
    """The 8 runs of the verdict's still-water comparisons, chosen as the study's analysis chooses them from the
    committed sweeps, each with its committed point file (sweep folder and id) and its committed numbers at 1 ms
    and at 0.5 ms (the half-step rerun), checked against ``tables.json``; with ``rows``, also the committed rows
    themselves (``"rows"``: step [s] -> row).

    Raises
    ------
    VerdictStepError
        A comparison or its half-step rerun is missing, or tables.json does not hold these runs' numbers.
    """
    tables = read_json(committed / "tables.json", "study tables")
    sweeps = study.load_all(committed, REACTIVE)
    named = [(name, r) for name, rows in sweeps.items() for r in rows if study._ok(r)]
    stage1 = [r for name, r in named if name in REACTIVE.stage1]
    grids = [r for name, r in named if name in REACTIVE.tuning]
    halves = [r for name, r in named if name in ("convergence_pm", "convergence_vmm")]
    runs = []
    for kind in KINDS:
        for v in SPEEDS:
            key = f"{FLOW} {v:g}"
            for variant in VARIANTS:
                where = f"{committed / 'tables.json'}: {kind}.{key}.{variant}"
                if kind == "shipped":
                    full = study._shipped(stage1, variant, FLOW, v, REACTIVE)
                else:
                    full = study._best(grids, variant, FLOW, v, REACTIVE)
                if full is None:  # no tuned run holds the speed and the course: no comparison to judge
                    continue
                half = study._rerun(halves, full, REACTIVE)
                if half is full or not math.isclose(half["step"], full["step"] / 2, rel_tol=1e-9):
                    raise VerdictStepError(f"{where}: no half-step rerun in convergence_{variant.lower()}")
                compared = full if kind == "shipped" else half  # the study judges the tuned on their reruns
                cell = (tables.get(kind) or {}).get(key, {}).get(variant) or {}
                for k, _ in NUMBERS:
                    if k != "speed_error" and cell.get(k) != compared.get(k):
                        raise VerdictStepError(
                            f"{where}.{k}: {cell.get(k)!r}, the committed points give {compared.get(k)!r} "
                            "(tables.json is not the analysis of these points)"
                        )
                if cell.get("gains") != study._gains(full, REACTIVE.table2):
                    raise VerdictStepError(f"{where}.gains: {cell.get('gains')!r}, expected the chosen run's")
                sweep = next(name for name, r in named if r is full)
                runs.append(
                    {
                        "kind": kind,
                        "v_star": v,
                        "variant": variant,
                        "gains": study._gains(full, REACTIVE.table2),
                        "sweep": sweep,
                        "point": full["point"],
                        "committed": {_ms(r["step"]): numbers(r) for r in (full, half)},
                        "compared_at": _ms(compared["step"]),
                    }
                    | ({"rows": {r["step"]: r for r in (full, half)}} if rows else {})
                )
    both = {c for c in comparisons(runs) if all(_run_of(runs, *c, variant) for variant in VARIANTS)}
    return [r for r in runs if (r["kind"], r["v_star"]) in both]


def comparisons(runs: list[dict]) -> list[tuple[str, float]]:
    """The (kind, set speed) of the comparisons among ``runs``, in the verdict's order."""
    return [(k, v) for k in KINDS for v in SPEEDS if any((r["kind"], r["v_star"]) == (k, v) for r in runs)]


def _run_of(runs: list[dict], kind: str, v: float, variant: str) -> dict | None:
    return next((r for r in runs if (r["kind"], r["v_star"], r["variant"]) == (kind, v, variant)), None)


def numbers(row: dict) -> dict:
    """The reported numbers and flags of one study row."""
    return {k: row.get(k) for k, _ in NUMBERS} | {k: bool(row.get(k)) for k in FLAGS}


def scenario_at_step(source: Path, folder: Path, step: float) -> Path:
    """``source`` at the communication step ``step`` [s], written into ``folder`` as ``<stem>.json`` the way the
    study writes its half-step scenarios (:func:`cosim.studies.study._half_step_scenarios`: the file's own content,
    its paths made relative to ``folder`` by :func:`cosim.studies.study.relocated_scenario`, the step replaced; at
    half the source's step the very same content)."""
    data, base = study.relocated_scenario(source, folder)
    data.setdefault("time", {})["step"] = step
    if math.isclose(step, base / 2, rel_tol=1e-12):
        data["description"] = f"{source.name} at half its communication step ({step * 1e3:g} ms)."
    else:
        data["description"] = f"{source.name} at a communication step of {step * 1e3:g} ms (its own: {_ms(base)})."
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{source.stem}.json"
    path.write_text(json.dumps(data, indent=1) + "\n")
    return path


def build(run: dict, committed: Path, step: float, work: Path, stop: float | None = None) -> Path:
    """The sweep file of ``run`` (a :func:`committed_runs` entry) at ``step`` [s]: its committed point's base
    scenario (at ``step``; the file itself at its own step) and axis values, the committed sweep's variant, stop
    time (``stop`` [s] instead: a check of the pipeline, not the study's numbers), events and metrics; written as
    ``spec.json`` into its own folder under ``work``; returns its path."""
    sweep_dir = committed / run["sweep"]
    spec = read_json(sweep_dir / study.SPEC_NAME, "sweep file")
    record = read_json(sweep_dir / "points" / f"{run['point']}.json", "point file")
    source = (sweep_dir / record["scenario"]).resolve()
    folder = work / f"{run['kind']}_{run['v_star']:g}_{run['variant'].lower()}_{step * 1e3:g}ms"
    folder.mkdir(parents=True, exist_ok=True)
    own = math.isclose(step, study._base_step(source), rel_tol=1e-12)
    scenario = source if own else scenario_at_step(source, folder, step)
    built = {
        "description": f"{run['variant']} of the reactive verdict's {run['kind']} still-water comparison at "
        f"{run['v_star']:g} m/s (point {run['point']} of {run['sweep']}) at {_ms(step)}.",
        "scenario": study._relpath(scenario, folder),
        "axes": {k: [v] for k, v in record["values"].items() if k != "scenario"},
        "variants": [run["variant"]],
        "time": (spec.get("time") or {}) | ({"stop": stop} if stop is not None else {}),
        "metrics": spec["metrics"],
    }
    if "events" in spec:
        built["events"] = spec["events"]
    path = folder / study.SPEC_NAME
    path.write_text(json.dumps(built, indent=1) + "\n")
    return path


def _run(spec_path: str) -> dict:
    """One built sweep (one point), in this process, its course measures extracted (as the study does)."""
    from cosim.studies.sweep import run_sweep

    path = Path(spec_path)
    t0, c0 = time.perf_counter(), time.process_time()
    run_sweep(path, out=path.parent, workers=1, serial=True, plots=False, keep_runs=True)
    study.extract_course(path.parent)
    return {"folder": path.parent.name, "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}


def _row_of(rows: list[dict], run: dict, step: float) -> dict | None:
    for r in rows:
        same = r.get("variant") == run["variant"] and math.isclose(r.get("step") or 0.0, step, rel_tol=1e-9)
        if same and study._ok(r) and math.isclose(r["v_star"], run["v_star"]):
            if study._gains(r, REACTIVE.table2) == run["gains"]:
                return r
    return None


def _change(new: float | None, old: float | None, absolute: bool) -> float | None:
    if not isinstance(new, float) or not isinstance(old, float) or (not absolute and old == 0.0):
        return None
    return new - old if absolute else (new - old) / abs(old)


def thresholds(rows_at: dict[float, list[dict]]) -> dict[float, dict]:
    """Per step: the rule's threshold of criterion (a), the largest relative change of P+* at half the step over
    the runs (the study's :func:`cosim.studies.study._convergence`), from (step, step / 2) if both were run, else
    (2 step, step)."""
    out = {}
    for h in rows_at:
        pair = next(
            ((a, b) for a, b in ((h, h / 2), (2 * h, h)) if _has(rows_at, a) and _has(rows_at, b)),
            None,
        )
        if pair is None:
            continue
        conv = study._convergence(rows_at[_key(rows_at, pair[1])], rows_at[_key(rows_at, pair[0])], REACTIVE)
        changes = [abs(c["change"]["P_plus_star"]) for c in conv if "P_plus_star" in c["change"]]
        if changes:
            out[h] = {"threshold_rel": max(changes), "from": f"{_ms(pair[0])} vs {_ms(pair[1])}", "pairs": len(changes)}
    return out


def _key(rows_at: dict, h: float) -> float:
    return next(k for k in rows_at if math.isclose(k, h, rel_tol=1e-9))


def _has(rows_at: dict, h: float) -> bool:
    return any(math.isclose(k, h, rel_tol=1e-9) for k in rows_at)


def verdicts(runs: list[dict], rows_at: dict[float, list[dict]], limits: dict[float, dict]) -> list[dict]:
    """One entry per comparison and step: both controllers' numbers and the study's judgement
    (:func:`cosim.studies.study._judge_steady`) at that step's threshold."""
    out = []
    for kind, v in comparisons(runs):
        for h, rows in rows_at.items():
            pair = {variant: _row_of(rows, _run_of(runs, kind, v, variant), h) for variant in VARIANTS}
            entry = {"kind": kind, "v_star": v, "step": h}
            entry |= {variant: numbers(r) if r else None for variant, r in pair.items()}
            if all(pair.values()) and h in limits:
                judged = study._judge_steady(pair["PM"], pair["VMM"], limits[h]["threshold_rel"])
                entry["threshold_rel"] = limits[h]["threshold_rel"]
                entry["threshold_from"] = limits[h]["from"]
                entry["judge"] = judged
            out.append(entry)
    return out


def _reproduction(runs: list[dict], rows_at: dict[float, list[dict]]) -> list[dict]:
    """Each run's reruns at the committed steps against the committed numbers: the largest change."""
    out = []
    for run in runs:
        for label, old in run["committed"].items():
            h = next((k for k in rows_at if _ms(k) == label), None)
            new = _row_of(rows_at[h], run, h) if h is not None else None
            if new is None:
                continue
            diffs = {k: _change(new.get(k), old.get(k), absolute=k == "speed_error") for k, _ in NUMBERS if k in old}
            flags = all(bool(new.get(k)) == old[k] for k in FLAGS)
            largest = max((abs(d) for d in diffs.values() if d is not None), default=None)
            out.append(
                {
                    "kind": run["kind"],
                    "v_star": run["v_star"],
                    "variant": run["variant"],
                    "step": label,
                    "point": new.get("point"),
                    "same_point": new.get("point") == run["point"] if label == _ms(STEPS[0]) else None,
                    "changes": diffs,
                    "largest": largest,
                    "flags_equal": flags,
                }
            )
    return out


def study_verdicts(runs: list[dict], rows_at: dict[float, list[dict]], limits: dict, tables: dict) -> list[dict]:
    """The verdict as the study made it (Table 2's gains on the 1 ms runs, the tuned on their 0.5 ms reruns, the
    threshold of 1 ms against 0.5 ms), recomputed from the reruns, beside tables.json's."""
    out = []
    for kind, v in comparisons(runs):
        pair = {}
        for variant in VARIANTS:
            run = _run_of(runs, kind, v, variant)
            h = next((k for k in rows_at if _ms(k) == run["compared_at"]), None)
            pair[variant] = _row_of(rows_at[h], run, h) if h is not None else None
        h1 = next((k for k in limits if _ms(k) == _ms(STEPS[0])), None)
        if not all(pair.values()) or h1 is None:
            continue
        judged = study._judge_steady(pair["PM"], pair["VMM"], limits[h1]["threshold_rel"])
        committed = tables[kind][f"{FLOW} {v:g}"]["judge"]
        out.append(
            {
                "kind": kind,
                "v_star": v,
                "verdict": judged["verdict"],
                "committed_verdict": committed["verdict"],
                "criteria_equal": all(judged[k] == committed[k] for k in ("a", "b", "a_pm", "b_pm", "held")),
                "threshold_rel": limits[h1]["threshold_rel"],
                "committed_threshold_rel": tables["steady_threshold_rel"],
            }
        )
    return out


def csv_rows(entries: list[dict]) -> tuple[list[str], list[dict]]:
    """The CSV's columns and rows: one per comparison and step."""
    cols = ["comparison", "v_star", "step_ms"]
    cols += [f"{variant}_{stem}" for variant in VARIANTS for _, stem in NUMBERS]
    cols += [f"{variant}_{flag}" for variant in VARIANTS for flag in FLAGS]
    cols += ["threshold_from", "threshold_rel", "threshold_W", "dP_plus_star_W", "d_eta_plus"] + list(CRITERIA)
    rows = []
    for e in entries:
        row = {"comparison": e["kind"], "v_star": e["v_star"], "step_ms": e["step"] * 1e3}
        for variant in VARIANTS:
            nums = e.get(variant) or {}
            row |= {f"{variant}_{stem}": nums.get(k) for k, stem in NUMBERS}
            row |= {f"{variant}_{flag}": nums.get(flag) for flag in FLAGS}
        j = e.get("judge")
        if j:
            row |= {
                "threshold_from": e["threshold_from"],
                "threshold_rel": e["threshold_rel"],
                "threshold_W": j["threshold"],
                "dP_plus_star_W": j["dP_plus_star"],
                "d_eta_plus": j["d_efficiency_positive"],
            }
            row |= {k: j.get(k) for k in CRITERIA}
        rows.append(row)
    return cols, rows


def write_csv(path: Path, cols: list[str], rows: list[dict]) -> None:
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for row in rows:
            w.writerow(
                ["" if row.get(c) is None else repr(row[c]) if isinstance(row[c], float) else row[c] for c in cols]
            )


def markdown(rows: list[dict]) -> str:
    """The CSV as the doc's table (P+* [W], eta+ [%], speed error [%], the verdict)."""
    lines = [
        "| comparison | v* [m/s] | step [ms] | P+\\* PM / VMM [W] | η+ PM / VMM [%] | η_tow PM / VMM [%] "
        "| speed error PM / VMM [%] | threshold of (a) [W] (from) | verdict |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:

        def two(stem: str, scale: float, spec: str, r: dict = r) -> str:
            vals = [r.get(f"{v}_{stem}") for v in VARIANTS]
            return " / ".join("-" if x is None else format(scale * x, spec) for x in vals)

        thr = f"{r['threshold_W']:.2f} ({r['threshold_from']})" if r.get("threshold_W") is not None else "-"
        lines.append(
            f"| {r['comparison']} | {r['v_star']:g} | {r['step_ms']:g} | {two('P_plus_star', 1, '.3f')} | "
            f"{two('eta_plus', 100, '.3f')} | {two('eta_tow', 100, '.3f')} | {two('speed_error', 100, '+.2f')} | "
            f"{thr} | {r.get('verdict') or '-'} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", nargs="+", type=float, default=list(STEPS), help="communication steps [s]")
    ap.add_argument("--committed", type=Path, default=REACTIVE.committed, help="the study's committed results")
    ap.add_argument("--out", type=Path, default=REPO / "results" / "study_reactive_step")
    ap.add_argument("--work", type=Path, default=None, help="where the sweeps run (kept; default a temporary folder)")
    ap.add_argument("--jobs", type=int, default=2, help="runs in parallel")
    ap.add_argument("--stop", type=float, default=None, help="shorter runs [s]: to check the pipeline only")
    a = ap.parse_args(argv)
    if a.jobs < 1 or any(h <= 0 for h in a.steps):
        print("reactive_verdict_step: --jobs must be >= 1 and every --steps value > 0", file=sys.stderr)
        return 2
    try:
        runs = committed_runs(a.committed)
    except (VerdictStepError, OSError, ValueError) as exc:
        print(f"reactive_verdict_step: {exc}", file=sys.stderr)
        return 1
    tmp = None
    if a.work is None:
        tmp = tempfile.TemporaryDirectory(prefix="reactive-verdict-step-")
        a.work = Path(tmp.name)
    steps = sorted(set(a.steps), reverse=True)
    specs = {(h, i): build(run, a.committed, h, a.work, a.stop) for h in steps for i, run in enumerate(runs)}
    # the study's steps first (the check), then the costliest first
    order = sorted(specs, key=lambda k: (k[0] not in STEPS[:1], k[0]))
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=a.jobs) as pool:
        timings = list(pool.map(_run, [str(specs[k]) for k in order]))
    wall = time.perf_counter() - t0
    for t in timings:
        print(f"{t['folder']}: {t['wall_s']:.0f} s wall, {t['cpu_s']:.0f} s CPU", file=sys.stderr)
    every = study.load_all(a.work, REACTIVE)
    rows_at: dict[float, list[dict]] = {h: [] for h in steps}
    for (h, _), path in specs.items():
        rows_at[h] += every.get(path.parent.name, [])
    limits = thresholds(rows_at)
    entries = verdicts(runs, rows_at, limits)
    tables = read_json(a.committed / "tables.json", "study tables")
    raw = {
        "committed": study._relpath(a.committed.resolve(), REPO),
        "steps": steps,
        "runs": runs,
        "reproduction": _reproduction(runs, rows_at),
        "thresholds": {_ms(h): v for h, v in limits.items()},
        "study_verdict": study_verdicts(runs, rows_at, limits, tables),
        "verdicts": entries,
        "timings": timings,
        "wall_s": wall,
        "cpu_s": sum(t["cpu_s"] for t in timings),
    }
    a.out.mkdir(parents=True, exist_ok=True)
    cols, rows = csv_rows(entries)
    write_csv(a.out / CSV_NAME, cols, rows)
    (a.out / JSON_NAME).write_text(json.dumps(study._clean(raw), indent=1) + "\n")
    print(markdown(rows))
    worst = max((r["largest"] for r in raw["reproduction"] if r["largest"] is not None), default=None)
    ids = [r["same_point"] for r in raw["reproduction"] if r["same_point"] is not None]
    print(
        f"\nreproduction of the committed numbers: largest change {worst!r}; the built 1 ms points are the "
        f"committed ones (same id) in {sum(ids)} of {len(ids)} runs",
        file=sys.stderr,
    )
    if worst is None or worst > 1e-9 or not all(ids) or len(ids) != len(runs):
        print(
            "reactive_verdict_step: warning: the reruns at the study's steps do not reproduce the committed points "
            "(committed by other code, or not the same runs): the numbers below are not a check of them",
            file=sys.stderr,
        )
    for s in raw["study_verdict"]:
        print(f"study verdict {s['kind']} {s['v_star']:g}: {s['verdict']} (tables.json: {s['committed_verdict']})")
    print(f"{len(timings)} runs: {wall / 60:.1f} min wall, {raw['cpu_s'] / 60:.1f} min CPU", file=sys.stderr)
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
