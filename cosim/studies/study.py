"""The paper's Section 4 reproduced: ``python -m cosim.study [--reduced] [--out DIR | --update-committed]``.

Runs the study's sweep files (``sweeps/study_*.json``: the parameter studies of Figs. 16-18, the Karman street's
positions and phases, PM and VMM tuned over their gains) through :func:`cosim.studies.sweep.run_sweep`, then the runs
that depend on their results (the best-tuned PM and VMM at the street's other phases and positions, and in still
water at the step their stiff gains need, sweeps/steady_stiff.json; the key comparison points at half the step
they are compared at; all written as sweep files into the output folder), and the two shipped scenarios with
their figures. From the sweeps' ``results.csv`` it derives the measures of the
comparison rule in docs/results.md (P+, P+ at the set speed, eta_tow), applies the rule, and writes
``<out>/tables.json`` (every number docs/results.md quotes), ``<out>/tables.md`` (the same as markdown tables)
and the figures. ``--analyse`` redoes only the analysis from the results on disk.

``--reduced`` runs one value of every axis (a few points, a minute or so): the test of this command checks that
those points give the numbers the full results hold. Finished points are not run again (the sweeps resume).

The committed results (``results/study/``) are written only with ``--update-committed``; otherwise the study
goes to ``results/study_run/`` (``results/study_reduced/`` with ``--reduced``) or ``--out``, starting from the
committed points that this checkout's code computes (a point's id covers the code key, :mod:`cosim.studies.codekey`):
with unchanged code nothing runs again, after a change of a model or table every point does. Points computed by
other code are reported as stale, never used.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import sys
import textwrap
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from ..console.cli import Parser, Terminated, add_output_options, command, exit_status, output_path, stop_on_signals
from ..inputs.rules import parse_json, read_json

REPO = Path(__file__).resolve().parents[2]
SWEEPS_DIR = REPO / "sweeps"
#: The command's description in its --help.
STUDY_HELP = (
    "The paper's Section 4 reproduced: 442 sweep points and the two shipped scenarios, about 30 minutes of CPU "
    "on two workers (--reduced: a few points, about a minute). Finished points are not run again."
)
#: The committed results: written only with ``--update-committed``.
COMMITTED = REPO / "results" / "study"
#: Where a run goes by default (relative to the current folder; ignored by git), full and reduced.
DEFAULT_OUT = {False: Path("results") / "study_run", True: Path("results") / "study_reduced"}
#: Written into the output folder: what was run there (full or reduced), so that runs of the two never mix.
RUN_INFO = "study.json"
#: Before the first point of a run is measured: CPU time per macro step of one variant [s] (about what the study's
#: points took here, 2.5-5 ms steps in still water and 1 ms in the street).
PRIOR_STEP_COST = 250e-6
#: The sweep file each sweep's output folder holds (the sweep writes its own ``sweep.json`` there).
SPEC_NAME = "spec.json"

#: Stage-1 sweep files (stems in sweeps/), in the order they run: the comparison first.
STAGE1 = (
    "study_tune_pm",
    "study_tune_vmm",
    "study_street",
    # the sweeps above are all the stage-2 sweeps need; those below are the parameter studies
    "study_K1",
    "study_K2",
    "study_H1",
    "study_H2",
    "study_Kv1",
    "study_Kv2",
)
#: The sweeps whose runs the best-tuned controllers are chosen from.
TUNING = ("study_tune_pm", "study_tune_vmm")
#: Still water at the step the tuned (stiff) gains need: the best-tuned PM and VMM are chosen on the tuning grid at
#: steady.json's 5 ms, then the still-water comparison runs them on this scenario (2.5 ms) and checks them at half
#: its step. At K1 = 60, H1 = 12 the modulated joint-1 stiffness (about 12000 N.m/rad) moves the torque peaks by 3 %
#: between 5 and 2.5 ms; from 2.5 ms on, halving the step moves every reported number by less than 0.5 %.
STIFF_SCENARIO = SWEEPS_DIR / "steady_stiff.json"
#: The stage-2 sweeps of the best-tuned controllers in still water, on :data:`STIFF_SCENARIO`.
TUNED_STEADY = ("tuned_steady_pm", "tuned_steady_vmm")
#: The parameter studies of Figs. 16-18: axis key -> (sweep stem, the paper's figure, the paper's finding).
PARAMETER_STUDIES = {
    "K1": ("study_K1", "16a", "maximum at K1 = 5, minimum at 25"),
    "K2": ("study_K2", "16b", "fluctuates; large overshoot at large K2; K2 = 16 chosen"),
    "H1": ("study_H1", "17a", "rises with H1"),
    "H2": ("study_H2", "17b", "maximum at H2 = 9"),
    "Kv1": ("study_Kv1", "18a", "falls with Kv1; speed not held below 0.07"),
    "Kv2": ("study_Kv2", "18b", "maximum at Kv2 = 0.1"),
}
#: Table 2's controller gains (the shipped values).
TABLE2 = {"K1": 5.0, "K2": 16.0, "H1": 1.0, "H2": 9.0, "Kv1": 0.1, "Kv2": 0.1}
FLOWS = ("steady", "karman")
SPEEDS = (0.4, 0.5)
#: The street: karman.json's centreline position [m] and the positions within 1 cm of it (rule, criterion c).
SHIPPED_Y = -0.15
NEAR_Y = (-0.16, -0.15, -0.14)
SHIPPED_PHASE = 0.0
#: The rule's thresholds (docs/results.md): speed held within 2 %, VMM better by at least 0.5 efficiency points.
SPEED_TOLERANCE = 0.02
MIN_EFFICIENCY_GAIN = 0.005
#: Used for the still-water threshold of criterion (a) until the half-step runs exist.
CONVERGENCE_BAR = 0.01
#: The paper's numbers (Section 4): efficiency [1] per flow, speed and controller; "about" values from the text.
PAPER_EFFICIENCY = {
    ("steady", 0.4): {"PM": None, "VMM": None, "note": "VMM about 1 point above PM (Fig. 11)"},
    ("steady", 0.5): {"PM": 0.286, "VMM": 0.32, "note": "Fig. 11"},
    ("karman", 0.4): {"PM": 0.36, "VMM": 0.47, "note": "Fig. 15"},
    ("karman", 0.5): {"PM": 0.33, "VMM": 0.40, "note": "Fig. 15"},
}
#: The paper's statements per quantity (Section 4), by (flow, set speed), for the side-by-side table.
PAPER_SIDE_BY_SIDE = (
    (
        "efficiency_printed_pct",
        {
            ("steady", 0.4): "VMM about 1 point above PM",
            ("steady", 0.5): "28.6 / 32",
            ("karman", 0.4): "36 / 47",
            ("karman", 0.5): "33 / 40",
        },
    ),
    ("rise_time", {("steady", 0.4): "VMM and PM very close", ("karman", 0.4): "VMM 0.4 s shorter"}),
    ("overshoot_pct", {("karman", 0.4): "VMM 18 % greater"}),
    (
        "phase_lag_joint1_deg",
        {("steady", 0.4): "30 (both)", ("steady", 0.5): "30 (both)", ("karman", 0.4): "38", ("karman", 0.5): "38"},
    ),
    (
        "theta10_offset",
        {("steady", 0.4): "VMM offset, size not given", ("karman", 0.4): "1.5 rad", ("karman", 0.5): "1.5 rad"},
    ),
    ("M2_amplitude", {("steady", 0.4): "VMM 0.5 N.m smaller", ("steady", 0.5): "VMM 0.5 N.m smaller"}),
)
#: Every number the tables report per run, with its format (the test's rounding tolerance follows from it).
MEASURES = (
    ("mean_speed", "mean speed [m/s]", "{:.4f}"),
    ("speed_error_pct", "speed error [%]", "{:+.2f}"),
    ("P_plus", "P+ [W]", "{:.2f}"),
    ("P_plus_star", "P+ at v* [W]", "{:.2f}"),
    ("efficiency_printed_pct", "efficiency as printed [%]", "{:.3f}"),
    ("efficiency_positive_pct", "efficiency, positive power [%]", "{:.3f}"),
    ("efficiency_mean_product_pct", "mean thrust x mean speed / P+ [%]", "{:.3f}"),
    ("eta_tow_pct", "eta_tow [%]", "{:.3f}"),
    ("mean_frequency", "tail-beat frequency [Hz]", "{:.3f}"),
    ("settled_at", "speed settled at [s] (window start)", "{:.2f}"),
    ("rise_time", "rise time from rest [s]", "{:.2f}"),
    ("overshoot_pct", "overshoot [%]", "{:.1f}"),
    ("phase_lag_joint1_deg", "joint-1 lag [deg]", "{:.1f}"),
    ("theta10_offset", "joint-1 offset [rad]", "{:+.4f}"),
    ("M1_amplitude", "M1 amplitude [N.m]", "{:.2f}"),
    ("M2_amplitude", "M2 amplitude [N.m]", "{:.2f}"),
)
#: The numbers the half-step check compares (relative change).
CONVERGED = (
    "mean_speed",
    "P_plus",
    "P_plus_star",
    "efficiency_printed",
    "efficiency_positive",
    "efficiency_mean_product_positive",
    "eta_tow",
    "phase_lag_joint1_deg",
    "M1_amplitude",
    "M2_amplitude",
)


@dataclass(frozen=True)
class StudyModel:
    """One model's study: where its sweeps and committed results are, what it runs and how its rule reads.

    The paper's model (:data:`PAPER`) is the default; the reactive, free-swimming fish (:data:`REACTIVE`,
    docs/results_reactive_rule.md) runs the same machinery with its own sweeps and two rule changes the free
    head needs: the held speed along the window's chord and the course conditions (``course``), and the street's
    best gains chosen on the shipped position's phase mean (``select_on_phase_mean``).
    """

    name: str
    #: The command's description in its --help.
    help: str
    sweeps_dir: Path
    committed: Path
    #: Where a run goes by default, full and reduced (relative to the current folder).
    default_out: dict[bool, Path]
    stage1: tuple[str, ...]
    #: The sweeps whose runs the best-tuned controllers are chosen from.
    tuning: tuple[str, ...]
    #: The sweep of the street's positions and phases at Table 2's gains.
    street: str
    parameter_studies: dict[str, tuple[str, str, str]]
    #: The shipped gains (every gain a sweep of this model varies, at its shipped value).
    table2: dict[str, float]
    #: Per flow, the scenario its comparison runs use (their half-step reruns are made from it).
    scenarios: dict[str, Path]
    #: Still water at the step the tuned gains need, with its stage-2 sweeps (None: the grid runs there already).
    stiff_scenario: Path | None
    tuned_steady: tuple[str, ...]
    paper_efficiency: dict
    #: The free head's course conditions and the chord's held speed (docs/results_reactive_rule.md).
    course: bool = False
    #: Street tuning at the shipped position over its phases, the best chosen on the phase mean.
    select_on_phase_mean: bool = False
    #: The shipped scenarios run with their figures (stage 3).
    run_scenarios: bool = True
    #: The gains that act in PM (the rest are VMM's).
    pm_gains: tuple[str, ...] = ("K1", "K2")
    notes: dict[str, str] = field(default_factory=dict)

    def half_scenario(self, flow: str, tuned: bool) -> str:
        """The file name of the half-step scenario a comparison run of ``flow`` is checked on."""
        if tuned and flow == "steady" and self.stiff_scenario is not None:
            return f"{self.stiff_scenario.stem}_half.json"
        return f"{self.scenarios[flow].stem}_half.json"


PAPER = StudyModel(
    name="paper",
    help=STUDY_HELP,
    sweeps_dir=SWEEPS_DIR,
    committed=COMMITTED,
    default_out=DEFAULT_OUT,
    stage1=STAGE1,
    tuning=TUNING,
    street="study_street",
    parameter_studies=PARAMETER_STUDIES,
    table2=TABLE2,
    scenarios={flow: REPO / f"{flow}.json" for flow in FLOWS},
    stiff_scenario=STIFF_SCENARIO,
    tuned_steady=TUNED_STEADY,
    paper_efficiency=PAPER_EFFICIENCY,
)
#: The reactive plant's tuning grids in the street (the paper's model tunes in still water alone).
REACTIVE_STREET_TUNING = ("study_tune_pm_street", "study_tune_vmm_street")
#: The reactive plant's sweeps (sweeps/reactive/): still water at 1 ms, the street as shipped.
REACTIVE_SWEEPS = SWEEPS_DIR / "reactive"
REACTIVE = StudyModel(
    name="reactive",
    help=(
        "The VMM-vs-PM study on the reactive, free-swimming fish (docs/results_reactive_rule.md): 276 sweep points "
        "(332 runs) on the reactive plant with the head free, about 45 minutes of CPU on two workers (--reduced: a "
        "few points). Finished points are not run again."
    ),
    sweeps_dir=REACTIVE_SWEEPS,
    committed=REPO / "results" / "study_reactive",
    default_out={False: Path("results") / "study_reactive_run", True: Path("results") / "study_reactive_reduced"},
    # the paper's sweeps, and the street's own tuning grids after the still-water ones (the free fish is tuned
    # in the street on the shipped position's phase mean)
    stage1=TUNING + REACTIVE_STREET_TUNING + STAGE1[len(TUNING) :],
    tuning=TUNING + REACTIVE_STREET_TUNING,
    street="study_street",
    parameter_studies=dict(PARAMETER_STUDIES),  # the paper's findings, which each curve is read against
    table2={**TABLE2, "M_max1": 200.0, "M_max2": 60.0},
    scenarios={"steady": REACTIVE_SWEEPS / "steady_reactive_stiff.json", "karman": REPO / "karman_reactive.json"},
    stiff_scenario=None,
    tuned_steady=(),
    paper_efficiency=PAPER_EFFICIENCY,
    course=True,
    select_on_phase_mean=True,
    run_scenarios=False,
    pm_gains=("K1", "K2", "M_max1", "M_max2"),
)
MODELS = {m.name: m for m in (PAPER, REACTIVE)}


# -- reading results ------------------------------------------------------------------------------------
#: results.csv columns that hold text whatever they look like (a point id can read as a number, e.g. 1e45).
TEXT_COLUMNS = ("point", "scenario", "variant", "status", "error", "window_rule")
#: results.csv columns that hold JSON (a segment's dict-valued metrics).
JSON_COLUMNS = ("power_budget",)


def _cell(key: str, text: str) -> Any:
    if key in TEXT_COLUMNS:
        return text
    if key in JSON_COLUMNS:
        return parse_json(text, key) if text else None
    return _number(text)


def _number(text: str) -> Any:
    if text == "":
        return None
    try:
        return float(text)
    except ValueError:
        return text


def read_results(path: Path) -> list[dict[str, Any]]:
    """The rows of a sweep's ``results.csv`` with numbers as floats, empty cells as None, and the derived
    measures of :func:`derive` added to each row that ran."""
    with open(path, newline="", encoding="utf-8") as f:
        rows = [{k: _cell(k, v) for k, v in row.items()} for row in csv.DictReader(f)]
    for row in rows:
        derive(row)
    return rows


def _head_drag_constant() -> float:
    """1/2 rho C0 A0 of the plant's defaults [kg/m]: the head's drag per unit squared speed."""
    from fmus.plant.model import FishPlantParameters

    d = {f.name: f.default for f in fields(FishPlantParameters)}
    return 0.5 * d["rho"] * d["C0"] * d["A0"]


def flow_of(scenario: str) -> str:
    """The flow of a scenario file: steady.json, steady_half.json, steady_stiff.json, steady_reactive_stiff.json,
    ... -> ``"steady"``."""
    return Path(scenario).stem.removesuffix("_half").removesuffix("_stiff").removesuffix("_reactive")


def derive(row: dict[str, Any]) -> dict[str, Any]:
    """Add the rule's measures to one result row (in place), from the window's works and mean speed.

    ``window_s`` [s] = periods_used / mean_frequency (the window's duration, by the metric's definition of
    the mean frequency); ``P_plus`` [W] = positive joint work / window_s; ``P_plus_star`` [W] = P_plus (v* /
    vbar)^3, P+ at the set speed; ``eta_tow`` [1] = (1/2 rho C0 A0 vbar^3) / P_plus; ``flow`` = the base
    scenario's name; ``held`` = |speed error| < 2 %; percentages for the tables.
    """
    scenario = row.get("scenario")
    if isinstance(scenario, str):
        row["flow"] = flow_of(scenario)
    for key in ("controller.v_ref", "v_ref"):
        if isinstance(row.get(key), float):
            row["v_star"] = row[key]
            break
    n, f, w = row.get("periods_used"), row.get("mean_frequency"), row.get("positive_joint_work")
    v = row.get("mean_speed")
    if not all(isinstance(x, float) for x in (n, f, w, v)) or f <= 0 or n <= 0 or v <= 0:
        row["held"] = False
        return row
    row["window_s"] = n / f
    # P+ and eta_tow as the metrics give them; the same from the window's work and duration where they are absent
    row["P_plus"] = row["positive_joint_power"] if isinstance(row.get("positive_joint_power"), float) else w / (n / f)
    row["P_plus_star"] = row["P_plus"] * (row["v_star"] / v) ** 3
    if not isinstance(row.get("eta_tow"), float):
        row["eta_tow"] = _head_drag_constant() * v**3 / row["P_plus"]
    if isinstance(row.get("overshoot"), float):
        row["overshoot_pct"] = 100.0 * row["overshoot"]
    err = row.get("speed_error")
    row["held"] = isinstance(err, float) and abs(err) < SPEED_TOLERANCE
    if isinstance(err, float):
        row["speed_error_pct"] = 100.0 * err
    for key, pct in (
        ("efficiency_printed", "efficiency_printed_pct"),
        ("efficiency_positive", "efficiency_positive_pct"),
        ("efficiency_mean_product_positive", "efficiency_mean_product_pct"),
        ("eta_tow", "eta_tow_pct"),
    ):
        if isinstance(row.get(key), float):
            row[pct] = 100.0 * row[key]
    return row


def _ok(row: dict) -> bool:
    return row.get("status") == "ok" and isinstance(row.get("P_plus"), float)


def _get(rows: list[dict], **match: Any) -> list[dict]:
    """Rows whose values equal ``match`` (floats compared to 1e-9); keys with dots are given with __."""
    out = []
    for row in rows:
        for k, want in match.items():
            have = row.get(k.replace("__", "."))
            if isinstance(want, float):
                if not isinstance(have, float) or abs(have - want) > 1e-9:
                    break
            elif have != want:
                break
        else:
            out.append(row)
    return out


def _gains(row: dict, table2: dict[str, float] = TABLE2) -> dict[str, float]:
    """The controller gains of a row (axis values, else the shipped ``table2``)."""
    return {
        k: row.get(f"controller.{k}") if isinstance(row.get(f"controller.{k}"), float) else v for k, v in table2.items()
    }


def _pick(row: dict | None, model: StudyModel = PAPER) -> dict | None:
    """The reported measures of one row (raw and table units)."""
    if row is None:
        return None
    keys = [m for m, _, _ in MEASURES] + list(CONVERGED)
    keys += [
        "step",
        "held",
        "window_s",
        "periods_used",
        "status",
        "window_rule",
        "power_budget",
        "positive_joint_work",
        "net_joint_work",
    ]
    if model.course:
        keys += list(COURSE_KEYS)
    out = {k: row.get(k) for k in keys}
    out["gains"] = _gains(row, model.table2)
    return out


#: The course measures a reactive row carries (cosim.studies.study_reactive.course_of_run, the rule's course condition).
COURSE_KEYS = (
    "mean_speed_x",
    "direction_deg",
    "heading_drift_deg",
    "course_held",
    "speed_held",
    "mean_k1",
    "mean_k2",
)


# -- the analysis ---------------------------------------------------------------------------------------
def _spread(values: list[float]) -> float:
    """Half the range [same unit]: the error bar over street phases."""
    return 0.5 * (max(values) - min(values)) if values else float("nan")


def _mean(values: list[float]) -> float:
    return sum(values) / len(values) if values else float("nan")


def street_cell(
    rows: list[dict], v: float, y: float, gains_pm: dict | None = None, gains_vmm: dict | None = None
) -> dict | None:
    """PM against VMM at one set speed and street position, over the street phases found in ``rows``.

    Returns the phase means and spreads of P+* and eta+ per controller, the paired difference of P+*
    (PM - VMM, mean over phases), whether the speed is held on the phase mean (and, for the free head, the
    course in every phase), and the phases used.
    """
    per = {}
    for variant in ("PM", "VMM"):
        sel = [r for r in _get(rows, variant=variant, v_star=v, flowfield__y_centre=y) if _ok(r)]
        per[variant] = {r["flowfield.x_vortex"]: r for r in sel}
    phases = sorted(set(per["PM"]) & set(per["VMM"]))
    if not phases:
        return None
    out: dict[str, Any] = {"v_star": v, "y_centre": y, "phases": phases}
    for variant in ("PM", "VMM"):
        out[variant] = _phase_mean([per[variant][p] for p in phases])
    out["dP_plus_star"] = _mean([per["PM"][p]["P_plus_star"] - per["VMM"][p]["P_plus_star"] for p in phases])
    out["d_efficiency_positive"] = out["VMM"]["efficiency_positive"] - out["PM"]["efficiency_positive"]
    out["spread"] = max(out["PM"]["P_plus_star_spread"], out["VMM"]["P_plus_star_spread"])
    return out


def _phase_mean(rs: list[dict]) -> dict[str, Any]:
    """One controller's runs at the street's phases: the means and spreads the rule uses."""
    err = _mean([r["speed_error"] for r in rs])
    out = {
        "P_plus_star": _mean([r["P_plus_star"] for r in rs]),
        "P_plus_star_spread": _spread([r["P_plus_star"] for r in rs]),
        "efficiency_positive": _mean([r["efficiency_positive"] for r in rs]),
        "efficiency_positive_spread": _spread([r["efficiency_positive"] for r in rs]),
        "efficiency_printed": _mean([r["efficiency_printed"] for r in rs]),
        "eta_tow": _mean([r["eta_tow"] for r in rs]),
        "speed_error": err,
        "held": abs(err) < SPEED_TOLERANCE,
        "gains": _gains(rs[0], _table2_of(rs[0])),
    }
    if any("course_held" in r for r in rs):  # the free head: the course held in every phase
        out["course_held"] = all(r.get("course_held") for r in rs)
        out["speed_held"] = out["held"]
        out["held"] = out["held"] and out["course_held"]
    return out


def _table2_of(row: dict) -> dict[str, float]:
    """The shipped gains of the model a row belongs to (rows with course measures are the reactive model's)."""
    return REACTIVE.table2 if "course_held" in row else TABLE2


def judge(
    d_power: float,
    threshold: float,
    d_eta: float,
    held: bool,
    near: list[tuple[float, float]] | None,
    course_held: bool = True,
) -> dict:
    """The rule of docs/results.md (and docs/results_reactive_rule.md) for one comparison.

    ``d_power`` = P+*(PM) - P+*(VMM) [W]; ``threshold`` [W] the spread (street) or the half-step change (still
    water); ``d_eta`` = eta+(VMM) - eta+(PM) [1]; ``held``: both hold the speed; ``near``: (d_power, spread) at
    each street position within 1 cm (None in still water), for criterion (c); ``course_held``: both hold the
    course (the free head). Returns the criteria for VMM better (a, b, c) and for PM better (a_pm, b_pm, c_pm),
    and the verdict.
    """
    a_vmm, a_pm = d_power > threshold, -d_power > threshold
    b_vmm, b_pm = d_eta >= MIN_EFFICIENCY_GAIN, -d_eta >= MIN_EFFICIENCY_GAIN
    c_vmm = True if near is None else all(d > s for d, s in near)
    c_pm = True if near is None else all(-d > s for d, s in near)
    if not held:
        verdict = "speed not held"
    elif not course_held:
        verdict = "course not held"
    elif a_vmm and b_vmm and c_vmm:
        verdict = "VMM better"
    elif a_pm and b_pm and c_pm:
        verdict = "PM better"
    else:
        verdict = "no difference"
    return {
        "dP_plus_star": d_power,
        "threshold": threshold,
        "d_efficiency_positive": d_eta,
        "a": a_vmm,
        "b": b_vmm,
        "c": c_vmm,
        "a_pm": a_pm,
        "b_pm": b_pm,
        "c_pm": c_pm,
        "held": held,
        "verdict": verdict,
    }


def _judge_street(c0: dict, near: list[tuple[float, float]]) -> dict:
    """The rule applied at the shipped street position ``c0`` (a :func:`street_cell`): the threshold of (a) is
    the larger phase spread, and ``near`` gives (difference, spread) at the positions within 1 cm for (c)."""
    pm, vmm = c0["PM"], c0["VMM"]
    if "course_held" not in pm:
        return judge(c0["dP_plus_star"], c0["spread"], c0["d_efficiency_positive"], pm["held"] and vmm["held"], near)
    out = judge(
        c0["dP_plus_star"],
        c0["spread"],
        c0["d_efficiency_positive"],
        pm["speed_held"] and vmm["speed_held"],
        near,
        pm["course_held"] and vmm["course_held"],
    )
    return out | {"course_held": pm["course_held"] and vmm["course_held"]}


def _judge_steady(pm: dict, vmm: dict, threshold_rel: float) -> dict:
    """The rule applied to one still-water pair: the threshold of (a) is ``threshold_rel`` of PM's P+* (the
    half-step change), and there is no street position to check (c)."""
    args = (
        pm["P_plus_star"] - vmm["P_plus_star"],
        threshold_rel * pm["P_plus_star"],
        vmm["efficiency_positive"] - pm["efficiency_positive"],
    )
    if "course_held" not in pm:
        return judge(*args, pm["held"] and vmm["held"], None)
    course = bool(pm["course_held"] and vmm["course_held"])
    return judge(*args, pm["speed_held"] and vmm["speed_held"], None, course) | {"course_held": course}


def _best(rows: list[dict], variant: str, flow: str, v: float, model: StudyModel = PAPER) -> dict | None:
    """The run of least P+* among those that hold the speed (street: at the shipped position and phase; for a
    model that selects on the phase mean, the shipped position's phases, and the run at the shipped phase is
    returned for the gains chosen)."""
    cand = [r for r in _get(rows, variant=variant, flow=flow, v_star=v) if _ok(r)]
    if flow == "karman" and model.select_on_phase_mean:
        return _best_on_phase_mean(cand, model)
    cand = [r for r in cand if r["held"]]
    if flow == "karman":
        cand = [r for r in cand if _at_shipped_street(r)]
    return min(cand, key=lambda r: r["P_plus_star"]) if cand else None


def _best_on_phase_mean(rows: list[dict], model: StudyModel) -> dict | None:
    """Among the gains run at the shipped position at every phase of the grid, those of least phase-mean P+* whose
    phase mean holds the speed (and every phase the course); their run at the shipped phase."""
    by_gains: dict[str, list[dict]] = {}
    for r in rows:
        y = r.get("flowfield.y_centre")
        if y is None or abs(y - SHIPPED_Y) < 1e-9:
            by_gains.setdefault(json.dumps(_gains(r, model.table2), sort_keys=True), []).append(r)
    best, least = None, math.inf
    for group in by_gains.values():
        mean = _phase_mean(group)
        at = [r for r in group if _at_shipped_street(r)]
        if mean["held"] and at and mean["P_plus_star"] < least:
            best, least = at[0], mean["P_plus_star"]
    return best


def _tuned_group(
    rows: list[dict], variant: str, flow: str, speeds: list[float], model: StudyModel = PAPER
) -> dict[str, list[float]] | None:
    """A sweep's ``zip`` axis of the best-tuned gains (:func:`_best`) of ``variant`` in ``flow`` at each set speed
    that has them, with the set speed itself; None if none has."""
    best = [(v, _best(rows, variant, flow, v, model)) for v in speeds]
    best = [(v, r) for v, r in best if r is not None]
    if not best:
        return None
    keys = model.pm_gains if variant == "PM" else tuple(model.table2)
    keys = tuple(k for k in keys if not k.startswith("Kv")) if variant == "VMM" and model is PAPER else keys
    group = {"controller.v_ref": [v for v, _ in best]}
    group.update({f"controller.{k}": [_gains(r, model.table2)[k] for _, r in best] for k in keys})
    return group


def _at_shipped_street(row: dict) -> bool:
    y, x = row.get("flowfield.y_centre"), row.get("flowfield.x_vortex")
    return (y is None or abs(y - SHIPPED_Y) < 1e-9) and (x is None or abs(x - SHIPPED_PHASE) < 1e-9)


def _shipped(rows: list[dict], variant: str, flow: str, v: float, model: StudyModel = PAPER) -> dict | None:
    """The run at Table 2's gains (and, in the street, the shipped position and phase)."""
    for r in _get(rows, variant=variant, flow=flow, v_star=v):
        if _ok(r) and _gains(r, model.table2) == model.table2 and _at_shipped_street(r):
            return r
    return None


#: Written into each sweep's folder of a model with the course conditions: the course measures of its points'
#: runs (cosim.studies.study_reactive.course_of_run), by point id and variant, extracted before the runs are removed.
COURSE_FILE = "course.json"


def load_all(out: Path, model: StudyModel = PAPER) -> dict[str, list[dict]]:
    """Every sweep's rows found under ``out`` (stage 1 and 2), by sweep name; missing sweeps are absent. Each row
    also gets the communication step of its scenario, ``step`` [s], and, for a model with the course conditions,
    its course measures (:func:`apply_course`)."""
    found = {}
    for d in sorted(p for p in out.iterdir() if p.is_dir()) if out.is_dir() else []:
        csv_path = d / "results.csv"
        if csv_path.is_file():
            rows = read_results(csv_path)
            fixed, steps = _scenarios_of(d)
            courses = (_read_json(d / COURSE_FILE) or {}) if model.course else None
            for r in rows:  # sweeps with a fixed base scenario have no scenario column
                if "flow" not in r and fixed:
                    r["flow"] = flow_of(fixed)
                name = r["scenario"] if isinstance(r.get("scenario"), str) else fixed
                r["step"] = steps.get(name)
                if courses is not None:
                    apply_course(r, (courses.get(r["point"]) or {}).get(r.get("variant")))
            found[d.name] = rows
    return found


def apply_course(row: dict[str, Any], course: dict[str, Any] | None) -> dict[str, Any]:
    """The free head's rule on one row (in place): the held speed is the chord's, ``|dp| / Tw``
    (docs/results_reactive_rule.md), so ``mean_speed``, ``speed_error``, P+* and eta_tow are redone from it (the
    metric's speed along +x kept as ``mean_speed_x``); ``held`` needs the course as well. Without the course
    measures the row does not count."""
    row["mean_speed_x"] = row.get("mean_speed")
    if not course or not _ok(row):
        row["held"] = row["course_held"] = row["speed_held"] = False
        return row
    from .study_reactive import holds_course

    row["mean_speed"] = course["chord_speed"]
    row["speed_error"] = course["chord_speed"] / row["v_star"] - 1.0
    row["eta_tow"] = None  # from the chord's speed
    derive(row)
    row.update({k: course[k] for k in ("direction_deg", "heading_drift_deg", "mean_k1", "mean_k2")})
    row["speed_held"] = row["held"]
    row["course_held"] = holds_course(course)
    row["held"] = row["speed_held"] and row["course_held"]
    return row


def _scenarios_of(folder: Path) -> tuple[str | None, dict[str, float]]:
    """The fixed base scenario's file name of the sweep in ``folder`` (None if ``scenario`` is an axis), and the
    communication step [s] of each scenario it names, by file name."""
    spec = folder / SPEC_NAME
    if not spec.is_file():
        return None, {}
    data = read_json(spec, "sweep file")
    axes = data.get("axes") or {}
    groups = [data, axes] + (axes["zip"] if isinstance(axes.get("zip"), list) else [axes.get("zip") or {}])
    refs = []
    for g in groups:
        value = g.get("scenario")
        refs += [value] if isinstance(value, str) else value if isinstance(value, list) else []
    steps = {}
    for ref in refs:
        path = (folder / ref).resolve()
        if path.is_file():
            steps[Path(ref).name] = _base_step(path)
    fixed = data.get("scenario")
    return (Path(fixed).name if isinstance(fixed, str) else None), steps


def analyse(out: Path, model: StudyModel = PAPER) -> dict:
    """All tables the model's report quotes (docs/results.md for the paper's model), from the results under
    ``out``."""
    sweeps = load_all(out, model)
    tables: dict[str, Any] = {"sweeps": {k: len(v) for k, v in sweeps.items()}}
    stage1 = [r for name, rows in sweeps.items() if name in model.stage1 for r in rows if _ok(r)]
    street = [r for r in sweeps.get(model.street, []) if _ok(r)]
    tuned_steady = [r for name in model.tuned_steady for r in sweeps.get(name, []) if _ok(r)]
    halves = [r for name in ("convergence_pm", "convergence_vmm") for r in sweeps.get(name, []) if _ok(r)]
    conv = _convergence(halves, stage1 + tuned_steady, model)
    tables["convergence"] = conv
    steady_changes = [
        abs(c["change"]["P_plus_star"]) for c in conv if c["flow"] == "steady" and "P_plus_star" in c["change"]
    ]
    steady_threshold_rel = max(steady_changes) if steady_changes else CONVERGENCE_BAR
    tables["steady_threshold_rel"] = steady_threshold_rel
    tables["shipped"] = _shipped_cells(stage1, street, steady_threshold_rel, model)
    # the street: every position, both speeds (shipped gains)
    positions = sorted({r["flowfield.y_centre"] for r in street})
    tables["street"] = {f"{v:g}": [c for y in positions if (c := street_cell(street, v, y))] for v in SPEEDS}
    grids = [r for name in model.tuning for r in sweeps.get(name, []) if _ok(r)]
    # still water: a paper-model grid run is compared on its rerun at the stiff step; a reactive one on its
    # half-step rerun (selection and evaluation on different runs)
    evaluation = tuned_steady if model.stiff_scenario is not None else halves
    ev_street = [r for name in ("street_tuned_pm", "street_tuned_vmm") for r in sweeps.get(name, []) if _ok(r)]
    if model.select_on_phase_mean:  # the shipped position's phases are the grid's own runs (at the scenario's)
        ev_street += [{"flowfield.y_centre": SHIPPED_Y} | r for r in grids if r["flow"] == "karman"]
    tables["tuned"] = _tuned_cells(grids, evaluation, ev_street, steady_threshold_rel, model)
    tuning_rows = [
        r for name, rows in sweeps.items() if name in model.stage1 and name != model.street for r in rows if _ok(r)
    ]
    tables["equal_stiffness"] = _equal_stiffness_pairs(tuning_rows, model)
    tables["equal_stiffness_summary"] = _equal_stiffness_summary(tables["equal_stiffness"])
    tables["parameter_studies"] = _parameter_studies(sweeps, model)
    tables["tuning_grid"] = [
        {
            "variant": r["variant"],
            "flow": r["flow"],
            "v_star": r["v_star"],
            "gains": _gains(r, model.table2),
            "P_plus_star": r["P_plus_star"],
            "efficiency_positive": r["efficiency_positive"],
            "held": r["held"],
        }
        | ({k: r.get(k) for k in COURSE_KEYS} | {"x_vortex": r.get("flowfield.x_vortex")} if model.course else {})
        for name in model.tuning
        for r in sweeps.get(name, [])
        if _ok(r)
    ]
    tables["budget"] = _budget(tables)
    if model.course:
        from .study_reactive import joint_modes_table

        tables["joint_modes"] = joint_modes_table(tables)
    else:
        tables["mean_stiffness"] = _read_json(out / "mean_stiffness.json")
    tables["energy_residual"] = energy_residuals(sweeps)
    ext = [r for name in EXTREMES for r in sweeps.get(name, []) if _ok(r)]
    if ext:  # the parameter studies' extremes at half the step, apart from the verdict's own convergence
        tables["convergence_extremes"] = _convergence(ext, stage1, model)
    return tables


def _convergence(halves: list[dict], full_rows: list[dict], model: StudyModel) -> list[dict]:
    """The half-step runs against the same points at twice their step: the relative change of each number."""
    conv = []
    for r in halves:
        full = _matching_full(full_rows, r, model)
        if full is None:
            continue
        change = {
            k: (r[k] - full[k]) / abs(full[k])
            for k in CONVERGED
            if isinstance(r.get(k), float) and isinstance(full.get(k), float) and full[k] != 0
        }
        conv.append(
            {
                "variant": r["variant"],
                "flow": r["flow"],
                "v_star": r["v_star"],
                "gains": _gains(r, model.table2),
                "step": full.get("step"),
                "half_step": r.get("step"),
                "change": change,
                "largest": max(abs(x) for x in change.values()) if change else None,
            }
        )
    return conv


def _shipped_cells(stage1: list[dict], street: list[dict], steady_threshold_rel: float, model: StudyModel) -> dict:
    """1. Table 2's gains, per flow and speed: the runs and the rule's judgement."""
    shipped = {}
    for flow in FLOWS:
        for v in SPEEDS:
            key = f"{flow} {v:g}"
            # at the shipped step: the stage-1 runs, not their half-step reruns
            pm, vmm = _shipped(stage1, "PM", flow, v, model), _shipped(stage1, "VMM", flow, v, model)
            cell = {"PM": _pick(pm, model), "VMM": _pick(vmm, model), "paper": model.paper_efficiency[(flow, v)]}
            if pm and vmm:
                if flow == "steady":
                    cell["judge"] = _judge_steady(pm, vmm, steady_threshold_rel)
                else:
                    cells = {y: street_cell(street, v, y) for y in NEAR_Y}
                    c0 = cells.get(SHIPPED_Y)
                    if c0 is not None:
                        near = [
                            (cells[y]["dP_plus_star"], cells[y]["spread"]) if cells[y] else (0.0, math.inf)
                            for y in NEAR_Y
                        ]
                        cell["street"] = c0
                        cell["judge"] = _judge_street(c0, near)
            shipped[key] = cell
    return shipped


def _tuned_cells(
    grids: list[dict], evaluation: list[dict], ev_street: list[dict], steady_threshold_rel: float, model: StudyModel
) -> dict:
    """2. Each controller tuned over its own gains: chosen on the grid, judged on other runs."""
    tuned = {}
    for flow in FLOWS:
        for v in SPEEDS:
            key = f"{flow} {v:g}"
            pm, vmm = _best(grids, "PM", flow, v, model), _best(grids, "VMM", flow, v, model)
            if flow == "steady":  # chosen on the grid, compared on the evaluation runs
                pm, vmm = _rerun(evaluation, pm, model), _rerun(evaluation, vmm, model)
            cell: dict[str, Any] = {"PM": _pick(pm, model), "VMM": _pick(vmm, model)}
            if model.course:  # the controllers none of whose grid runs counts (speed and course held)
                cell["none_counts"] = [name for name, r in (("PM", pm), ("VMM", vmm)) if r is None]
            if pm and vmm:
                if flow == "steady":
                    cell["judge"] = _judge_steady(pm, vmm, steady_threshold_rel)
                else:
                    chosen = [json.dumps(_gains(x, model.table2), sort_keys=True) for x in (pm, vmm)]
                    ev = [
                        r
                        for r in ev_street
                        if abs(r["v_star"] - v) < 1e-9
                        and json.dumps(_gains(r, model.table2), sort_keys=True) == chosen[r["variant"] == "VMM"]
                    ]
                    cells = {y: street_cell(ev, v, y) for y in NEAR_Y}
                    c0 = cells.get(SHIPPED_Y)
                    if c0 is not None and all(cells.values()):
                        near = [(cells[y]["dP_plus_star"], cells[y]["spread"]) for y in NEAR_Y]
                        cell["street"] = cells
                        cell["judge"] = _judge_street(c0, near)
            tuned[key] = cell
    return tuned


def _equal_stiffness_pairs(tuning_rows: list[dict], model: StudyModel) -> list[dict]:
    """3. Equal mean stiffness: each VMM run against the PM run of the same K (and torque scale), same flow, speed
    and street point; every pair, held or not (P+* is at the set speed); VMM runs whose bracket can clamp left
    out."""
    pairs = []
    for r in tuning_rows:
        if r["variant"] != "VMM":
            continue
        g = _gains(r, model.table2)
        same = [
            p
            for p in _get(tuning_rows, variant="PM", flow=r["flow"], v_star=r["v_star"])
            if all(_gains(p, model.table2)[k] == g[k] for k in model.pm_gains)
            and _at_shipped_street(p)
            and _at_shipped_street(r)
        ]
        if same and all(g[f"H{i}"] < g[f"K{i}"] for i in (1, 2)):  # |e| <= 1: the bracket never clamps
            p = same[0]
            pair = {
                "flow": r["flow"],
                "v_star": r["v_star"],
                "gains": g,
                "dP_plus_star_rel": (p["P_plus_star"] - r["P_plus_star"]) / p["P_plus_star"],
                "d_efficiency_positive": r["efficiency_positive"] - p["efficiency_positive"],
                "held": r["held"] and p["held"],
                "speed_error_pm": p["speed_error"],
                "speed_error_vmm": r["speed_error"],
            }
            if model.course:  # how equal the mean stiffness is: VMM's over PM's, from the runs
                pair["k1_ratio"] = r["mean_k1"] / p["mean_k1"] if r.get("mean_k1") and p.get("mean_k1") else None
                pair["k2_ratio"] = r["mean_k2"] / p["mean_k2"] if r.get("mean_k2") and p.get("mean_k2") else None
            pairs.append(pair)
    return pairs


def _equal_stiffness_summary(pairs: list[dict]) -> dict:
    """Per flow and set speed: the pairs' count, mean and extreme P+* savings of VMM, its largest eta+ gain."""
    summary = {}
    for flow in FLOWS:
        for v in SPEEDS:
            sel = [p for p in pairs if p["flow"] == flow and abs(p["v_star"] - v) < 1e-9]
            if sel:
                hi = max(sel, key=lambda p: p["dP_plus_star_rel"])
                lo = min(sel, key=lambda p: p["dP_plus_star_rel"])
                summary[f"{flow} {v:g}"] = {
                    "pairs": len(sel),
                    "held": sum(1 for p in sel if p["held"]),
                    "mean_gain_rel": _mean([p["dP_plus_star_rel"] for p in sel]),
                    "largest_gain_rel": hi["dP_plus_star_rel"],
                    "largest_gain_gains": hi["gains"],
                    "largest_gain_d_eta": hi["d_efficiency_positive"],
                    "largest_loss_rel": lo["dP_plus_star_rel"],
                    "largest_loss_gains": lo["gains"],
                    "max_d_eta": max(p["d_efficiency_positive"] for p in sel),
                }
    return summary


def _parameter_studies(sweeps: dict[str, list[dict]], model: StudyModel) -> dict:
    """Figs. 16-18: eta+ and P+* per value of the gain varied, the peak among runs that hold the speed."""
    studies = {}
    for name, (stem, fig, finding) in model.parameter_studies.items():
        rows = [r for r in sweeps.get(stem, []) if _ok(r)]
        cell = {"figure": fig, "paper": finding, "curves": {}}
        for flow in FLOWS:
            for v in SPEEDS:
                for variant in ("VMM", "PM"):
                    sel = sorted(
                        _get(rows, variant=variant, flow=flow, v_star=v), key=lambda r: r[f"controller.{name}"]
                    )
                    if not sel:
                        continue
                    held = [r for r in sel if r["held"]]
                    peak = max(held, key=lambda r: r["efficiency_positive"]) if held else None
                    cell["curves"][f"{flow} {v:g} {variant}"] = {
                        "values": [r[f"controller.{name}"] for r in sel],
                        "efficiency_positive": [r["efficiency_positive"] for r in sel],
                        "efficiency_printed": [r["efficiency_printed"] for r in sel],
                        "P_plus_star": [r["P_plus_star"] for r in sel],
                        "overshoot_pct": [r.get("overshoot_pct") for r in sel],
                        "held": [r["held"] for r in sel],
                        "peak_at": peak[f"controller.{name}"] if peak else None,
                        "peak_efficiency_positive": peak["efficiency_positive"] if peak else None,
                    }
        studies[name] = cell
    return studies


def _budget(tables: dict) -> list[dict]:
    """The power budget of every compared run (shares of the net joint work; the reactive plant's wake and
    lateral-drag losses and water kinetic energy beside the drag's, where recorded)."""
    budget = []
    for kind in ("shipped", "tuned"):
        for key, cell in tables[kind].items():
            for variant in ("PM", "VMM"):
                r = cell.get(variant)
                if r and isinstance(r.get("power_budget"), dict):
                    budget.append(
                        {
                            "kind": kind,
                            "case": key,
                            "variant": variant,
                            "gains": r["gains"],
                            "positive_over_net": r["positive_joint_work"] / r["net_joint_work"],
                            **r["power_budget"],
                        }
                    )
    return budget


def energy_residuals(sweeps: dict[str, list[dict]]) -> dict:
    """The power budget's residual (the integrator's energy error, docs/metrics.md) over every segment of the
    study, per flow and by whether the run's stiffness bracket (Eq. 24) can clamp (VMM with H >= K): the
    number of segments, the largest |residual|, and how many exceed 1e-5."""
    out: dict[str, dict] = {}
    for r in (r for rows in sweeps.values() for r in rows if _ok(r) and isinstance(r.get("power_budget"), dict)):
        g = _gains(r)
        clamps = r["variant"] == "VMM" and any(g[f"H{i}"] >= g[f"K{i}"] for i in (1, 2))
        cell = out.setdefault(f"{r['flow']} {'clamping' if clamps else 'unclamped'}", {"segments": 0, "largest": 0.0})
        res = abs(r["power_budget"]["residual"])
        cell["segments"] += 1
        cell["largest"] = max(cell["largest"], res)
        cell["above_1e-5"] = cell.get("above_1e-5", 0) + (res > 1e-5)
    return dict(sorted(out.items()))


def _read_json(path: Path) -> Any:
    return read_json(path, "table") if path.is_file() else None


def _matching_full(rows: list[dict], half: dict, model: StudyModel = PAPER) -> dict | None:
    """The run of the same variant, flow, set speed, gains and street position and phase at twice the step of
    the half-step run ``half`` (any step where the steps are not known)."""
    for r in _get(rows, variant=half["variant"], flow=half["flow"], v_star=half["v_star"]):
        steps = (r.get("step"), half.get("step"))
        doubled = None in steps or math.isclose(steps[0], 2 * steps[1], rel_tol=1e-9)
        if _gains(r, model.table2) == _gains(half, model.table2) and _at_shipped_street(r) and doubled:
            return r
    return None


def _rerun(rows: list[dict], chosen: dict | None, model: StudyModel = PAPER) -> dict | None:
    """The run in ``rows`` of the same variant, flow, set speed and gains as ``chosen`` (a tuning-grid run), else
    ``chosen`` itself (before the reruns exist)."""
    if chosen is None:
        return None
    for r in _get(rows, variant=chosen["variant"], flow=chosen["flow"], v_star=chosen["v_star"]):
        if _gains(r, model.table2) == _gains(chosen, model.table2) and _at_shipped_street(r):
            return r
    return chosen


# -- stage 2: the sweeps that depend on stage 1 ---------------------------------------------------------
def _relpath(target: Path, start: Path) -> str:
    return os.path.relpath(target, start).replace(os.sep, "/")


def _metrics(model: StudyModel = PAPER) -> list[str]:
    return read_json(model.sweeps_dir / f"{model.street}.json", "sweep file")["metrics"]


def stage2_sweeps(out: Path, reduced: bool, model: StudyModel = PAPER) -> dict[str, dict]:
    """The sweep files that depend on stage 1: the best-tuned PM and VMM at the street positions within 1 cm
    and all 4 phases, and the key comparison points at half the communication step."""
    sweeps = load_all(out, model)
    tuning_rows = [r for name in model.tuning for r in sweeps.get(name, []) if _ok(r)]
    every = [r for name, rows in sweeps.items() if name in model.stage1 for r in rows if _ok(r)]
    phases, near, speeds, flows = [0.0, 0.15, 0.3, 0.45], list(NEAR_Y), list(SPEEDS), list(FLOWS)
    if reduced:
        phases, near, speeds, flows = [0.0], [SHIPPED_Y], [0.4], ["steady"]
    if model.select_on_phase_mean:  # the grid ran the shipped position's phases
        near = [y for y in near if abs(y - SHIPPED_Y) > 1e-9]
    specs: dict[str, dict] = {}
    for variant in ("PM", "VMM"):
        group = _tuned_group(tuning_rows, variant, "karman", speeds, model)
        if group and near:
            specs[f"street_tuned_{variant.lower()}"] = {
                "description": f"The best-tuned {variant} of each set speed (least P+ at the set speed at "
                "the street's shipped position and phase, or over its phases) at the street positions within 1 cm "
                "of it and 4 phases.",
                "scenario": _relpath(model.scenarios["karman"], REPO),
                "axes": {"zip": group, "flowfield.y_centre": near, "flowfield.x_vortex": phases},
                "variants": [variant],
                "time": {"stop": 20.0},
                "events": [],
                "metrics": _metrics(model),
            }
    for variant in ("PM", "VMM"):
        group = _tuned_group(tuning_rows, variant, "steady", speeds, model)
        if group and model.stiff_scenario is not None:
            specs[f"tuned_steady_{variant.lower()}"] = {
                "description": f"The best-tuned {variant} of each set speed in still water (least P+ at the set "
                "speed on the tuning grid) at the step stiff gains need (sweeps/steady_stiff.json).",
                "scenario": _relpath(model.stiff_scenario, REPO),
                "axes": {"zip": group},
                "variants": [variant],
                "time": {"stop": 20.0},
                "events": [],
                "metrics": _metrics(model),
            }
    for variant in ("PM", "VMM"):
        spec = _convergence_spec(every, tuning_rows, variant, flows, speeds, model, shipped_only=reduced)
        if spec:
            specs[f"convergence_{variant.lower()}"] = spec
    return specs


def _convergence_spec(
    every: list[dict],
    tuning_rows: list[dict],
    variant: str,
    flows: list[str],
    speeds: list[float],
    model: StudyModel,
    shipped_only: bool = False,
) -> dict | None:
    """The sweep of ``variant``'s key comparison points (Table 2's gains and the best-tuned) at half the step they
    are compared at; ``shipped_only`` (a reduced run, whose one-value grid has no best to choose) Table 2's."""
    points = []
    for flow in flows:
        for v in speeds:
            candidates = [(_shipped(every, variant, flow, v, model), False)]
            if not shipped_only:
                candidates.append((_best(tuning_rows, variant, flow, v, model), True))
            for r, tuned in candidates:
                if r is not None and (flow, v, _gains(r, model.table2)) not in [(p[0], p[1], p[2]) for p in points]:
                    points.append((flow, v, _gains(r, model.table2), model.half_scenario(flow, tuned)))
    if not points:
        return None
    group = {"scenario": [half for _, _, _, half in points], "controller.v_ref": [v for _, v, _, _ in points]}
    group.update({f"controller.{k}": [g[k] for _, _, g, _ in points] for k in model.table2})
    return {
        "description": f"{variant}'s key comparison points (Table 2's gains and the best-tuned) at half the "
        "communication step they are compared at, against the same points at that step.",
        "axes": {"zip": group},
        "variants": [variant],
        "time": {"stop": 20.0},
        "events": [],
        "metrics": _metrics(model),
    }


#: The sweeps of the parameter studies' extremes at half the step (stage 4), per variant.
EXTREMES = ("extremes_half_pm", "extremes_half_vmm")


def extremes_sweeps(out: Path, model: StudyModel = PAPER) -> dict[str, dict]:
    """The parameter studies' extremes that the report's sentences describe, at half the communication step:
    per curve (gain, flow, set speed, variant) the run of the largest eta+ where the speed is held, and the runs of
    the largest and the smallest eta+ over every value (a collapse where a bracket clamps among them)."""
    sweeps = load_all(out, model)
    specs = {}
    for variant, name in zip(("PM", "VMM"), EXTREMES, strict=True):
        points: list[tuple] = []
        for stem, _, _ in model.parameter_studies.values():
            rows = [r for r in sweeps.get(stem, []) if _ok(r)]
            for flow in FLOWS:
                for v in SPEEDS:
                    sel = _get(rows, variant=variant, flow=flow, v_star=v)
                    held = [r for r in sel if r["held"]]
                    picks = ([max(held, key=_eta)] if held else []) + (
                        [max(sel, key=_eta), min(sel, key=_eta)] if sel else []
                    )
                    for r in picks:
                        key = (flow, v, _gains(r, model.table2))
                        if key not in [p[:3] for p in points]:
                            points.append(key + (model.half_scenario(flow, False),))
        if points:
            group = {"scenario": [p[3] for p in points], "controller.v_ref": [p[1] for p in points]}
            group.update({f"controller.{k}": [p[2][k] for p in points] for k in model.table2})
            specs[name] = {
                "description": f"{variant}'s extremes of the parameter studies (the peak where the speed is held, "
                "the largest and the smallest eta+ of every curve) at half the communication step.",
                "axes": {"zip": group},
                "variants": [variant],
                "time": {"stop": 20.0},
                "events": [],
                "metrics": _metrics(model),
            }
    return specs


def _eta(r: dict) -> float:
    return r["efficiency_positive"]


def _base_step(path: Path) -> float:
    """The communication step [s] of a scenario, following its ``extends`` chain."""
    data = read_json(path)
    step = data.get("time", {}).get("step")
    return step if step is not None else _base_step((path.parent / data["extends"]).resolve())


def relocated_scenario(source: Path, folder: Path) -> tuple[dict, float]:
    """The scenario file ``source``'s own content with its paths made relative to ``folder`` (where a variant of it
    is written), and its communication step [s] (its own, else its base's)."""
    data = read_json(source)
    for key in ("extends", "$schema"):  # paths relative to the scenario's folder
        if isinstance(data.get(key), str):
            data[key] = _relpath((source.parent / data[key]).resolve(), folder)
    return data, data.get("time", {}).get("step") or _base_step(source)


def _half_step_scenarios(folder: Path, model: StudyModel = PAPER) -> None:
    """The model's comparison scenarios at half their communication step, ``<stem>_half.json`` (the paper's:
    steady_half.json, karman_half.json and steady_stiff_half.json, :data:`STIFF_SCENARIO` at half its step)."""
    sources = list(model.scenarios.values()) + ([model.stiff_scenario] if model.stiff_scenario else [])
    for source in sources:
        data, step = relocated_scenario(source, folder)
        data.setdefault("time", {})["step"] = step / 2
        data["description"] = f"{source.name} at half its communication step ({step / 2 * 1e3:g} ms)."
        (folder / f"{source.stem}_half.json").write_text(json.dumps(data, indent=1) + "\n")


# -- running --------------------------------------------------------------------------------------------
#: The value of each axis a reduced run keeps (else its first value).
REDUCED_PICK = {
    "scenario": "steady",
    "controller.v_ref": 0.4,
    "flowfield.y_centre": SHIPPED_Y,
    "flowfield.x_vortex": SHIPPED_PHASE,
}


def reduce_axes(axes: dict) -> dict:
    """One value of every axis (and one tuple of every zip group): a few points of the full sweep."""

    def pick(key: str, values: list) -> int:
        want = REDUCED_PICK.get(key)
        for j, v in enumerate(values):
            if want is not None and (v == want or (isinstance(v, str) and Path(v).stem == want)):
                return j
        return 0

    out = {}
    for key, spec in axes.items():
        if key == "zip":
            groups = spec if isinstance(spec, list) else [spec]
            new = []
            for g in groups:
                first = next(iter(g))
                j = pick(first, g[first])
                new.append({k: [vals[j]] for k, vals in g.items()})
            out[key] = new if isinstance(spec, list) else new[0]
        else:
            out[key] = [spec[pick(key, spec)]]
    return out


def prepare(name: str, spec: dict, source_dir: Path, out: Path, reduced: bool) -> Path:
    """Write ``<out>/<name>/spec.json``: ``spec`` with its scenario paths made relative to that folder (the
    sweep's own ``sweep.json`` beside it lists the points)."""
    folder = out / name
    folder.mkdir(parents=True, exist_ok=True)
    spec = json.loads(json.dumps(spec))
    if isinstance(spec.get("scenario"), str):
        spec["scenario"] = _relpath((source_dir / spec["scenario"]).resolve(), folder)
    axes = spec["axes"]
    for group in [axes] + (axes["zip"] if isinstance(axes.get("zip"), list) else [axes.get("zip") or {}]):
        if "scenario" in group:
            group["scenario"] = [_relpath((source_dir / s).resolve(), folder) for s in group["scenario"]]
    if reduced:
        spec["axes"] = reduce_axes(axes)
    path = folder / SPEC_NAME
    path.write_text(json.dumps(spec, indent=1) + "\n")
    return path


def plan(path: Path) -> dict[str, Any]:
    """What the sweep of ``path`` (a spec.json in its output folder) holds and still has to run: its points, those
    finished by an earlier run of this code, the macro steps still to run (over its variants) and the point files
    of other code or values (stale: not used)."""
    from .sweep import _read_record, _unique, check, expand, load_sweep

    spec = load_sweep(path)
    bases, variants = check(spec)
    points = _unique(expand(spec, bases))
    folder = path.parent / "points"
    done, steps = 0, 0
    for p in points:
        if _read_record(folder / f"{p.id}.json") is not None:
            done += 1
            continue
        t = p.data.get("time") or {}
        n = round((t.get("stop", 0.0) - t.get("start", 0.0)) / t["step"]) if t.get("step") else 0
        steps += n * len(spec.variants or variants[p.scenario])
    ids = {p.id for p in points}
    stale = sorted(f.stem for f in folder.glob("*.json") if f.stem not in ids) if folder.is_dir() else []
    return {"points": len(points), "done": done, "steps": steps, "stale": stale, "ids": ids}


def _seed(path: Path, committed_dir: Path = COMMITTED) -> int:
    """Copy into the sweep's folder the committed point files that this code computes (same id), with their course
    measures where the model has them; returns how many."""
    committed = committed_dir / path.parent.name / "points"
    if path.parent.resolve() == committed.parent.resolve() or not committed.is_dir():
        return 0
    ids = plan(path)["ids"]
    (path.parent / "points").mkdir(parents=True, exist_ok=True)
    n = 0
    for f in committed.glob("*.json"):
        target = path.parent / "points" / f.name
        if f.stem in ids and not target.exists():
            shutil.copy2(f, target)
            n += 1
    courses = _read_json(committed.parent / COURSE_FILE)
    if courses:
        target = path.parent / COURSE_FILE
        have = _read_json(target) or {}
        have.update({k: v for k, v in courses.items() if k in ids and k not in have})
        target.write_text(json.dumps(have, indent=1, sort_keys=True) + "\n")
    return n


def extract_course(folder: Path) -> int:
    """The course measures of every kept run of the sweep in ``folder`` (cosim.studies.study_reactive.course_of_run over
    its metric window), added to ``<folder>/course.json``; then the runs (large CSVs) are removed. Returns how
    many runs were read."""
    from .study_reactive import course_of_run

    runs = folder / "runs"
    path = folder / COURSE_FILE
    found = _read_json(path) or {}
    n = 0
    for summary_path in sorted(runs.glob("*/summary.json")) if runs.is_dir() else []:
        summary = read_json(summary_path, "summary")
        entry_of_point = found.setdefault(summary_path.parent.name, {})
        for variant, entry in summary["variants"].items():
            seg = ((entry.get("metrics") or {}).get("segments") or [None])[0]
            csv_path = summary_path.parent / f"{variant}.csv"
            if seg and seg.get("window") and csv_path.is_file():
                entry_of_point[variant] = course_of_run(csv_path, seg["window"])
                n += 1
    path.write_text(json.dumps(_clean(found), indent=1, sort_keys=True) + "\n")
    if runs.is_dir():
        shutil.rmtree(runs)
    return n


class StudyClock:
    """The study's progress: points done over the points known so far, and the time left, estimated from the macro
    steps still to run at the CPU time per step measured so far (:data:`PRIOR_STEP_COST` until then) over the
    workers."""

    def __init__(self, workers: int, stream=None):
        import time

        self.workers, self.stream = max(1, workers), stream or sys.stderr
        self.t0, self.time = time.perf_counter(), time.perf_counter
        self.steps_run, self.busy = 0, 0.0

    def eta(self, steps: int) -> float:
        per_step = self.busy / self.steps_run if self.steps_run else PRIOR_STEP_COST / self.workers
        return steps * per_step

    def say(self, text: str) -> None:
        print(f"study: {text}", file=self.stream, flush=True)


def _shown(path: Path) -> str:
    """A path relative to the repository where it is inside it (for messages)."""
    try:
        return _relpath(path, REPO)
    except ValueError:
        return str(path)


def _minutes(seconds: float) -> str:
    return f"{seconds / 60:.0f} min" if seconds >= 90 else f"{seconds:.0f} s"


def run_sweeps(
    paths: list[Path],
    workers: int,
    serial: bool,
    keep_runs: bool = False,
    clock: StudyClock | None = None,
    reuse: bool = False,
    model: StudyModel = PAPER,
) -> None:
    """Run the sweeps of ``paths`` (spec.json files in their output folders) one after the other; with the course
    conditions, every run is kept until its course measures are extracted (:func:`extract_course`)."""
    from .sweep import run_sweep

    clock = clock or StudyClock(workers)
    plans = {}
    for path in paths:
        seeded = _seed(path, model.committed) if reuse else 0
        plans[path] = plan(path)
        if seeded:
            clock.say(f"{path.parent.name}: {seeded} points from the committed results (the same code computed them)")
    left = sum(p["steps"] for p in plans.values())
    for k, path in enumerate(paths):
        pl = plans[path]
        todo = pl["points"] - pl["done"]
        clock.say(
            f"[{k + 1}/{len(paths)}] {path.parent.name}: {pl['points']} points, {todo} to run"
            + (f", {pl['done']} from an earlier run" if pl["done"] else "")
            + (f"; about {_minutes(clock.eta(left))} left for these {len(paths)} sweeps" if left else "")
        )
        if pl["stale"]:
            clock.say(
                f"{path.parent.name}: {len(pl['stale'])} point files of other code or values are not used (stale)"
            )
        t0 = clock.time()
        keep = keep_runs or model.course
        run_sweep(path, out=path.parent, workers=workers, serial=serial, progress=todo > 0, keep_runs=keep)
        if model.course:
            extract_course(path.parent)
        if pl["steps"]:
            clock.steps_run += pl["steps"]
            clock.busy += clock.time() - t0
        left -= pl["steps"]


def stale_sweeps(out: Path) -> dict[str, tuple[int, int]]:
    """Sweeps under ``out`` whose table holds points this code does not compute: name -> (stale rows' points,
    points of the table)."""
    found = {}
    for spec in sorted(out.glob(f"*/{SPEC_NAME}")):
        table = spec.parent / "results.csv"
        if not table.is_file():
            continue
        try:
            ids = plan(spec)["ids"]
        except Exception:  # noqa: BLE001 - a sweep that no longer validates is stale too
            ids = set()
        held = {r["point"] for r in read_results(table)}
        if held - ids:
            found[spec.parent.name] = (len(held - ids), len(held))
    return found


def warn_stale(out: Path, stream=None, model: StudyModel = PAPER) -> int:
    """Say which sweeps' results under ``out`` were computed by other code; returns their number."""
    stream = stream or sys.stderr
    stale = stale_sweeps(out)
    flows = FLOWS if model.run_scenarios else ()
    scen = [f for f in flows if (out / "scenarios" / f / "summary.json").is_file() and not _scenario_current(out, f)]
    if stale or scen:
        n = sum(a for a, _ in stale.values())
        print(
            f"study: warning: {out} holds results of other code than this checkout's (stale): {n} points of "
            f"{len(stale)} sweeps" + (f" and the {', '.join(scen)} scenario runs" if scen else "") + "; the tables "
            "below are theirs. Rerun the study to update them (python -m cosim.study"
            + ("" if model is PAPER else f" --model {model.name}")
            + (" --update-committed" if out.resolve() == model.committed.resolve() else f" --out {out}")
            + (", about 30 min of CPU)" if model is PAPER else ")"),
            file=stream,
        )
    return len(stale) + len(scen)


def extract_runs(out: Path) -> None:
    """The mean muscle stiffness over the window of each kept half-step VMM run (against PM's M_max K), into
    ``mean_stiffness.json``; then the runs (large CSVs) are removed."""
    import numpy as np

    from fmus.controller.model import FishControllerParameters

    from ..analysis.metrics import read_csv

    defaults = {f.name: f.default for f in fields(FishControllerParameters)}
    m_max = (defaults["M_max1"], defaults["M_max2"])
    found = []
    for name in ("convergence_pm", "convergence_vmm"):
        runs, table_path = out / name / "runs", out / name / "results.csv"
        rows = {r["point"]: r for r in read_results(table_path)} if table_path.is_file() else {}
        for summary_path in sorted(runs.glob("*/summary.json")) if runs.is_dir() else []:
            summary = read_json(summary_path, "summary")
            row = rows.get(summary_path.parent.name)
            for variant, entry in summary["variants"].items():
                seg = ((entry.get("metrics") or {}).get("segments") or [None])[0]
                csv_path = summary_path.parent / f"{variant}.csv"
                if not row or not seg or not seg.get("window") or not csv_path.is_file():
                    continue
                table = read_csv(csv_path)
                t = table["time"]
                inside = (t >= seg["window"][0]) & (t <= seg["window"][1])
                g = _gains(row)
                k1 = float(np.mean(table["controller.k1"][inside]))
                k2 = float(np.mean(table["controller.k2"][inside]))
                found.append(
                    {
                        "variant": variant,
                        "flow": row["flow"],
                        "v_star": row["v_star"],
                        "gains": g,
                        "k1": k1,
                        "k2": k2,
                        "k1_over_pm": k1 / (m_max[0] * g["K1"]),
                        "k2_over_pm": k2 / (m_max[1] * g["K2"]),
                    }
                )
        if runs.is_dir():
            shutil.rmtree(runs)
    if found:  # added to what earlier runs found (their runs are gone)
        path = out / "mean_stiffness.json"
        merged = {_stiffness_key(m): m for m in (_read_json(path) or []) + found}
        path.write_text(json.dumps(sorted(merged.values(), key=_stiffness_key), indent=1) + "\n")


def _seed_stiffness(out: Path, paths: list[Path]) -> None:
    """The committed mean_stiffness.json, into a fresh folder whose half-step points are all the committed ones
    (their runs, which it is extracted from, are not kept)."""
    source, target = COMMITTED / "mean_stiffness.json", out / "mean_stiffness.json"
    if target.exists() or not source.is_file() or out.resolve() == COMMITTED.resolve():
        return
    for path in paths:
        committed = COMMITTED / path.parent.name / "points"
        if any(not (committed / f"{i}.json").is_file() for i in plan(path)["ids"]):
            return
    shutil.copy2(source, target)


def _stiffness_key(m: dict) -> str:
    return json.dumps([m["variant"], m["flow"], m["v_star"], m["gains"]], sort_keys=True)


def run_scenarios(out: Path, reduced: bool) -> None:
    """The two shipped scenarios (set-point step at 15 s) with their figures, into ``<out>/scenarios/``."""
    from ..simulation.master import run_scenario

    for flow in FLOWS if not reduced else ():
        if not _scenario_current(out, flow):  # else done by an earlier run of this code
            folder = out / "scenarios" / flow
            run_scenario(REPO / f"{flow}.json", out=folder, plots=True, quiet=True)
            (folder / "code.json").write_text(json.dumps(_scenario_code(flow), indent=1) + "\n")


def _scenario_code(flow: str) -> dict:
    from ..inputs.scenario import scenario_document
    from .codekey import code_key

    path = REPO / f"{flow}.json"
    return code_key(scenario_document(path), path.parent)


def _scenario_current(out: Path, flow: str) -> bool:
    """Whether ``<out>/scenarios/<flow>`` holds a run of this code (its ``code.json`` has this code's key)."""
    folder = out / "scenarios" / flow
    try:
        key = read_json(folder / "code.json", "code record")["key"]
    except (OSError, ValueError, KeyError, TypeError):  # ScenarioError is a ValueError
        return False
    return (folder / "summary.json").is_file() and key == _scenario_code(flow)["key"]


def run_all(
    out: Path,
    reduced: bool = False,
    workers: int = 2,
    serial: bool = False,
    reuse: bool = True,
    model: StudyModel = PAPER,
) -> dict:
    """Run the whole study of ``model`` into ``out`` (resuming what is there), analyse it and write the tables and
    figures.

    With ``reuse``, a point that the committed results hold for this code (the same id) is copied from there
    instead of being run.

    Raises
    ------
    ValueError
        ``out`` holds a run of the other kind (reduced or full) or of another model: they never share a folder.
    """
    _claim_folder(out, reduced, model)
    clock = StudyClock(1 if serial else workers)
    sweeps_dir = model.sweeps_dir
    paths = [
        prepare(n, read_json(sweeps_dir / f"{n}.json", "sweep file"), sweeps_dir, out, reduced) for n in model.stage1
    ]
    first = [p for p in paths if p.parent.name in model.tuning + (model.street,)]
    clock.say("stage 1 of 3: the tuning grids and the street's positions and phases")
    run_sweeps(first, workers, serial, clock=clock, reuse=reuse, model=model)
    specs = stage2_sweeps(out, reduced, model)
    second = []
    for name, spec in specs.items():
        if name.startswith("convergence"):
            (out / name).mkdir(parents=True, exist_ok=True)
            _half_step_scenarios(out / name, model)
            src = out / name
        else:
            src = REPO
        second.append(prepare(name, spec, src, out, reduced=False))
    clock.say("stage 2 of 3: the best-tuned controllers at the other street points and the half-step checks")
    others = [p for p in second if not p.parent.name.startswith("convergence")]
    run_sweeps(others, workers, serial, clock=clock, reuse=reuse, model=model)
    halves = [p for p in second if p.parent.name.startswith("convergence")]
    run_sweeps(halves, workers, serial, keep_runs=not model.course, clock=clock, reuse=reuse, model=model)
    if not model.course:  # the reactive runs' mean stiffness is among their course measures
        extract_runs(out)
        if reuse:
            _seed_stiffness(out, halves)
    clock.say(
        "stage 3 of 3: the parameter studies (Figs. 16-18)"
        + (" and the two shipped scenarios" if model.run_scenarios else "")
    )
    run_sweeps([p for p in paths if p not in first], workers, serial, clock=clock, reuse=reuse, model=model)
    if model.run_scenarios:
        run_scenarios(out, reduced)
    if not reduced:
        clock.say("and the parameter studies' extremes at half the step")
        extremes = []
        for name, spec in extremes_sweeps(out, model).items():
            (out / name).mkdir(parents=True, exist_ok=True)
            _half_step_scenarios(out / name, model)
            extremes.append(prepare(name, spec, out / name, out, reduced=False))
        run_sweeps(extremes, workers, serial, clock=clock, reuse=reuse, model=model)
    clock.say(f"ran in {_minutes(clock.time() - clock.t0)}")
    return write_outputs(out, model)


def _claim_folder(out: Path, reduced: bool, model: StudyModel) -> None:
    """Create ``out`` and record in it the kind of run (and, for a model other than the paper's, the model);
    refuse a folder that holds another kind or model."""
    out.mkdir(parents=True, exist_ok=True)
    info = out / RUN_INFO
    record = {"reduced": reduced} | ({} if model is PAPER else {"model": model.name})
    if info.is_file():
        earlier = read_json(info, "study record")
        if earlier.get("reduced") != reduced:
            kind = {True: "a reduced", False: "a full"}
            raise ValueError(
                f"{out} holds {kind[earlier.get('reduced')]} run of the study; "
                f"give {kind[reduced][2:]} run another --out"
            )
        if earlier.get("model", PAPER.name) != model.name:
            raise ValueError(
                f"{out} holds a run of the {earlier.get('model', PAPER.name)} model's study; "
                "give this one another --out"
            )
    else:
        info.write_text(json.dumps(record) + "\n")


def write_outputs(out: Path, model: StudyModel = PAPER) -> dict:
    tables = analyse(out, model)
    (out / "tables.json").write_text(json.dumps(_clean(tables), indent=1, allow_nan=False) + "\n")
    markdown = (
        render_markdown(tables, other_models(), texts=True)
        if not model.course
        else render_markdown(tables, texts=False)
    )
    if model.course:  # the free head's own tables: joint modes, course, the grid by torque scale
        from .study_reactive import render_markdown as reactive_markdown

        markdown += "\n" + reactive_markdown(tables)
    (out / "tables.md").write_text(markdown)
    from .study_plots import plot_all

    plot_all(tables, out)
    return tables


def other_models() -> dict[str, dict]:
    """The committed tables of the models other than the paper's (cosim.studies.study_prose.MODELS) that exist."""
    from .study_prose import load_models

    return {k: v for k, v in load_models().items() if k != "paper"}


def _clean(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


# -- markdown -------------------------------------------------------------------------------------------
def fmt(value: Any, spec: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return spec.format(value)


def _gains_text(g: dict | None, variant: str = "VMM") -> str:
    """The gains that act: PM uses K1, K2 only."""
    if not g:
        return "-"
    return ", ".join(f"{k} {g[k]:g}" for k in (TABLE2 if variant == "VMM" else ("K1", "K2")))


#: A generated table: its marker's name, its header and its rows of cells.
Table = tuple[str, list[str], list[list[str]]]

#: The tables' headers (the report's text, as data).
HEADS = {
    "paper vs model": ["quantity", "flow, v* [m/s]", "paper", "model PM", "model VMM", "model VMM - PM"],
    "study peaks": [
        "gain",
        "flow, v* [m/s]",
        "paper",
        "model: eta+ peak at",
        "peak eta+ [%]",
        "range of eta+ over the values [points]",
        "values where the speed is not held",
    ],
    "street": [
        "y_centre [m]",
        "PM P+* [W]",
        "± phases",
        "VMM P+* [W]",
        "± phases",
        "PM - VMM [W]",
        "PM eta+ [%]",
        "VMM eta+ [%]",
        "PM speed error [%]",
        "VMM speed error [%]",
    ],
    "verdict": [
        "comparison",
        "flow, v* [m/s]",
        "P+*(PM) - P+*(VMM) [W]",
        "threshold [W]",
        "eta+(VMM) - eta+(PM) [points]",
        "(a)",
        "(b)",
        "(c)",
        "verdict",
    ],
    "equal stiffness": [
        "flow, v* [m/s]",
        "pairs (speed held in both)",
        "mean P+* saving of VMM [%]",
        "largest P+* saving of VMM [%]",
        "at",
        "smallest [%]",
        "at",
        "largest eta+ gain [points]",
    ],
    "mean stiffness": [
        "",
        "flow, v* [m/s]",
        "gains",
        "mean k1 [N.m/rad]",
        "over M_max1 K1",
        "mean k2 [N.m/rad]",
        "over M_max2 K2",
    ],
    "budget": [
        "case",
        "",
        "gains",
        "positive / net joint work",
        "tail plate [%]",
        "body plate [%]",
        "head drag [%]",
        "kinetic energy change [%]",
        "flow work [%]",
        "useful work, Eq. 11 [%]",
    ],
}
#: The half-step table's column names of the measures of :data:`CONVERGED`.
CONVERGED_LABELS = {
    "mean_speed": "mean speed",
    "P_plus": "P+",
    "P_plus_star": "P+ at v*",
    "efficiency_printed": "eta printed",
    "efficiency_positive": "eta+",
    "efficiency_mean_product_positive": "mean thrust x mean speed / P+",
    "eta_tow": "eta_tow",
    "phase_lag_joint1_deg": "joint-1 lag",
    "M1_amplitude": "M1 amplitude",
    "M2_amplitude": "M2 amplitude",
}
#: The power budget's shares, in the table's column order.
BUDGET_SHARES = (
    "tail_plate_loss",
    "body_plate_loss",
    "head_drag_loss",
    "kinetic_energy_change",
    "flow_work",
    "useful_work",
)
VERDICT_LABELS = (("shipped", "Table 2's gains"), ("tuned", "each tuned"))


def _markdown_table(name: str, head: list[str], rows: list[list[str]]) -> list[str]:
    lines = [f"<!-- table: {name} -->", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    return lines + ["| " + " | ".join(r) + " |" for r in rows] + [""]


def _run_tables(tables: dict) -> list[Table]:
    """PM beside VMM, every measure, for the shipped and the tuned comparisons."""
    out = []
    for kind in ("shipped", "tuned"):
        for key, cell in tables[kind].items():
            pm, vmm = cell.get("PM"), cell.get("VMM")
            if not pm or not vmm:
                continue
            rows = []
            if kind == "shipped":
                paper = cell["paper"]
                rows.append(
                    ["paper's efficiency [%]", fmt(_pct(paper["PM"]), "{:.1f}"), fmt(_pct(paper["VMM"]), "{:.1f}")]
                )
            rows.append(["gains", _gains_text(pm["gains"], "PM"), _gains_text(vmm["gains"])])
            rows.append(["communication step [ms]", _ms(pm.get("step")), _ms(vmm.get("step"))])
            rows += [[label, fmt(pm.get(m), spec), fmt(vmm.get(m), spec)] for m, label, spec in MEASURES]
            out.append((f"{kind} {key}", ["", "PM", "VMM"], rows))
    return out


def _paper_table(tables: dict) -> list[Table]:
    """The paper's statements against the model (shipped gains; the street at the shipped position and phase)."""
    rows = []
    for key, paper in PAPER_SIDE_BY_SIDE:
        m, label, spec = next(x for x in MEASURES if x[0] == key)
        for flow in FLOWS:
            for v in SPEEDS:
                cell = tables["shipped"].get(f"{flow} {v:g}") or {}
                pm, vmm, said = cell.get("PM"), cell.get("VMM"), paper.get((flow, v))
                if said is None or not pm or not vmm:
                    continue
                a, b = pm.get(m), vmm.get(m)
                diff = b - a if isinstance(a, float) and isinstance(b, float) else None
                rows.append([label, f"{flow} {v:g}", said, fmt(a, spec), fmt(b, spec), fmt(diff, "{:+.3f}")])
    return [("paper vs model", HEADS["paper vs model"], rows)]


def _peaks_table(tables: dict) -> list[Table]:
    """Each parameter study's peak (VMM) against the paper's finding."""
    rows = []
    for name, cell in tables["parameter_studies"].items():
        for ckey, c in cell["curves"].items():
            if not ckey.endswith("VMM"):
                continue
            eff = [e for e, h in zip(c["efficiency_positive"], c["held"], strict=True) if h]
            rows.append(
                [
                    f"{name} (Fig. {cell['figure']})",
                    ckey.removesuffix(" VMM"),
                    cell["paper"],
                    fmt(c["peak_at"], "{:g}"),
                    fmt(_pct(c["peak_efficiency_positive"]), "{:.3f}"),
                    fmt(100 * (max(eff) - min(eff)) if eff else None, "{:.3f}"),
                    str(sum(1 for h in c["held"] if not h)),
                ]
            )
    return [("study peaks", HEADS["study peaks"], rows)]


def _street_row(c: dict) -> list[str]:
    pm, vmm = c["PM"], c["VMM"]
    return [
        f"{c['y_centre']:+.2f}",
        fmt(pm["P_plus_star"], "{:.2f}"),
        fmt(pm["P_plus_star_spread"], "{:.2f}"),
        fmt(vmm["P_plus_star"], "{:.2f}"),
        fmt(vmm["P_plus_star_spread"], "{:.2f}"),
        fmt(c["dP_plus_star"], "{:+.2f}"),
        fmt(_pct(pm["efficiency_positive"]), "{:.3f}"),
        fmt(_pct(vmm["efficiency_positive"]), "{:.3f}"),
        fmt(_pct(pm["speed_error"]), "{:+.2f}"),
        fmt(_pct(vmm["speed_error"]), "{:+.2f}"),
    ]


def _street_tables(tables: dict) -> list[Table]:
    """The street over phases, per position and set speed."""
    return [(f"street {v}", HEADS["street"], [_street_row(c) for c in cells]) for v, cells in tables["street"].items()]


def _verdict_table(tables: dict) -> list[Table]:
    """The rule's criteria and verdict per comparison."""
    rows = []
    for kind, label in VERDICT_LABELS:
        for key, cell in tables[kind].items():
            j = cell.get("judge")
            if not j:
                continue
            rows.append(
                [
                    label,
                    key,
                    fmt(j["dP_plus_star"], "{:+.2f}"),
                    fmt(j["threshold"], "{:.2f}"),
                    fmt(100 * j["d_efficiency_positive"], "{:+.3f}"),
                    fmt(j["a"], ""),
                    fmt(j["b"], ""),
                    fmt(j["c"], "") if key.startswith("karman") else "n/a",
                    j["verdict"],
                ]
            )
    return [("verdict", HEADS["verdict"], rows)]


def _equal_stiffness_table(tables: dict) -> list[Table]:
    """VMM against PM of the same mean stiffness, per flow and set speed."""
    rows = [
        [
            key,
            f"{s['pairs']} ({s['held']})",
            fmt(100 * s["mean_gain_rel"], "{:+.2f}"),
            fmt(100 * s["largest_gain_rel"], "{:+.2f}"),
            _gains_text(s["largest_gain_gains"]),
            fmt(100 * s["largest_loss_rel"], "{:+.2f}"),
            _gains_text(s["largest_loss_gains"]),
            fmt(100 * s["max_d_eta"], "{:+.3f}"),
        ]
        for key, s in tables["equal_stiffness_summary"].items()
    ]
    return [("equal stiffness", HEADS["equal stiffness"], rows)]


def _study_tables(tables: dict) -> list[Table]:
    """eta+ per value of each parameter study, ``*`` where the speed is not held."""
    out = []
    for name, cell in tables["parameter_studies"].items():
        curves = cell["curves"]
        if not curves:
            continue
        values = next(iter(curves.values()))["values"]
        head = [f"{name} (Fig. {cell['figure']})"] + [f"{v:g}" for v in values] + ["peak at"]
        rows = []
        for ckey, c in curves.items():
            marks = zip(c["efficiency_positive"], c["held"], strict=True)
            cells = [fmt(_pct(e), "{:.3f}") + ("" if h else "*") for e, h in marks]
            rows.append([f"{ckey} eta+ [%]"] + cells + [fmt(c["peak_at"], "{:g}")])
        out.append((f"study {name}", head, rows))
    return out


def _convergence_table(tables: dict) -> list[Table]:
    """The relative change of each number at half the communication step."""
    rows = [
        [c["variant"], f"{c['flow']} {c['v_star']:g}", _gains_text(c["gains"], c["variant"])]
        + [f"{_ms(c.get('step'))} / {_ms(c.get('half_step'))}"]
        + [fmt(_pct(c["change"].get(k)), "{:+.2f}") for k in CONVERGED]
        + [fmt(_pct(c["largest"]), "{:.2f}")]
        for c in tables["convergence"]
    ]
    head = ["", "flow, v* [m/s]", "gains", "step / half [ms]"]
    head += [f"{CONVERGED_LABELS[k]} [%]" for k in CONVERGED] + ["largest [%]"]
    return [("convergence", head, rows)] if rows else []


def _stiffness_table(tables: dict) -> list[Table]:
    """The VMM runs' mean stiffness against PM's of the same K (from the kept half-step runs)."""
    rows = [
        [
            m["variant"],
            f"{m['flow']} {m['v_star']:g}",
            _gains_text(m["gains"], m["variant"]),
            fmt(m["k1"], "{:.1f}"),
            fmt(m["k1_over_pm"], "{:.4f}"),
            fmt(m["k2"], "{:.1f}"),
            fmt(m["k2_over_pm"], "{:.4f}"),
        ]
        for m in tables.get("mean_stiffness") or []
        if m["variant"] == "VMM"
    ]
    return [("mean stiffness", HEADS["mean stiffness"], rows)] if rows else []


def _budget_table(tables: dict) -> list[Table]:
    """Shares of the net joint work per compared run."""
    rows = [
        [f"{b['kind']} {b['case']}", b["variant"], _gains_text(b["gains"], b["variant"])]
        + [fmt(b["positive_over_net"], "{:.3f}")]
        + [fmt(_pct(b.get(k)), "{:.2f}") for k in BUDGET_SHARES]
        for b in tables.get("budget") or []
    ]
    return [("budget", HEADS["budget"], rows)] if rows else []


#: The generated tables in the order tables.md holds them.
TABLE_MAKERS = (
    _run_tables,
    _paper_table,
    _peaks_table,
    _street_tables,
    _verdict_table,
    _equal_stiffness_table,
    _study_tables,
    _convergence_table,
    _stiffness_table,
    _budget_table,
)


def render_markdown(tables: dict, others: dict[str, dict] | None = None, texts: bool = True) -> str:
    """The tables docs/results.md quotes, each under a ``<!-- table: NAME -->`` marker, and its sentences about
    the data, each block under a ``<!-- text: NAME -->`` marker (:mod:`cosim.studies.study_prose`). ``others``: the
    tables of further models by name (e.g. the reactive plant's), for the side-by-side table and verdicts.
    ``texts`` False: the tables alone (another model's own tables; its sentences are written from the paper
    model's run, which reads every model's committed tables)."""
    from .study_prose import prose

    tables = _clean(tables)  # the places of the claims are those of tables.json (string keys)
    lines: list[str] = []
    for make in TABLE_MAKERS:
        for name, head, rows in make(tables):
            lines += _markdown_table(name, head, rows)
    for name, phrase in (prose(tables, others or {}) if texts else {}).items():
        lines += [f"<!-- text: {name} -->", "", _wrap(phrase.text), "", TEXT_END, ""]
    return "\n".join(lines)


def _wrap(text: str, width: int = 115) -> str:
    """Generated prose wrapped as the docs are (a bullet's lines indented under it); table rows stay whole."""
    out = []
    for line in text.splitlines():
        if line.startswith("|") or len(line) <= width:
            out.append(line)
            continue
        indent = "  " if line.startswith("- ") else ""
        out.append(textwrap.fill(line, width, subsequent_indent=indent, break_on_hyphens=False, break_long_words=False))
    return "\n".join(out)


def _pct(x: Any) -> Any:
    return 100.0 * x if isinstance(x, float) else None


def _ms(step: Any) -> str:
    """A communication step [s] in ms, as the tables give it."""
    return f"{1e3 * step:g}" if isinstance(step, float) else "-"


#: Closes a generated text block (a ``<!-- text: NAME -->`` marker opens it).
TEXT_END = "<!-- end text -->"
TABLE_MARK, TEXT_MARK = "<!-- table: ", "<!-- text: "


def _marker(line: str) -> tuple[str, str] | None:
    """("table" | "text", name) of a marker line, else None."""
    for kind, mark in (("table", TABLE_MARK), ("text", TEXT_MARK)):
        if line.startswith(mark):
            return kind, line.removeprefix(mark).removesuffix(" -->")
    return None


def _skip_table(lines: list[str], i: int) -> int:
    """The index after the table (and the blank lines around it) that starts at ``i``."""
    for is_part in (lambda x: not x.strip(), lambda x: x.startswith("|"), lambda x: not x.strip()):
        while i < len(lines) and is_part(lines[i]):
            i += 1
    return i


def _skip_text(lines: list[str], i: int, doc: Path, name: str) -> int:
    """The index after the text block's end marker (and the blank lines after it) that starts at ``i``."""
    while i < len(lines) and lines[i] != TEXT_END:
        i += 1
    if i == len(lines):
        raise ValueError(f"{doc}: text {name!r} has no {TEXT_END!r}")
    return _skip_table(lines, i + 1) if i + 1 < len(lines) and not lines[i + 1].strip() else i + 1


def update_doc(doc: Path, generated: str) -> list[str]:
    """Replace every table that follows a ``<!-- table: NAME -->`` marker, and every text between a
    ``<!-- text: NAME -->`` marker and ``<!-- end text -->``, in ``doc`` by the generated one of the same name;
    returns the names replaced. A marker with nothing generated is an error (the doc would quote numbers the
    results do not give)."""
    made = _blocks(generated)
    lines = doc.read_text(encoding="utf-8").splitlines()
    out, names, i = [], [], 0
    while i < len(lines):
        line = lines[i]
        out.append(line)
        i += 1
        mark = _marker(line)
        if mark is None:
            continue
        kind, name = mark
        if name not in made[kind]:
            raise ValueError(f"{doc}: {kind} {name!r} is not among the generated {kind}s")
        if kind == "table":
            i = _skip_table(lines, i)
            out.extend(["", *made[kind][name], ""])
        else:
            i = _skip_text(lines, i, doc, name)
            out.extend(["", *made[kind][name], "", TEXT_END, ""])
        names.append(name)
    doc.write_text("\n".join(out).rstrip("\n") + "\n", encoding="utf-8")
    return names


def _blocks(markdown: str) -> dict[str, dict[str, list[str]]]:
    """The lines after each marker of a generated markdown text, by kind ("table", "text") and name: a table's
    rows; a text's lines up to its end marker, without the blank lines around them."""
    blocks: dict[str, dict[str, list[str]]] = {"table": {}, "text": {}}
    kind = name = None
    for line in markdown.splitlines():
        mark = _marker(line)
        if mark is not None:
            kind, name = mark
            blocks[kind][name] = []
        elif kind == "table" and line.startswith("|"):
            blocks[kind][name].append(line)
        elif kind == "table" and blocks[kind][name]:
            kind = None
        elif kind == "text" and line == TEXT_END:
            kind = None
        elif kind == "text" and (line.strip() or blocks[kind][name]):
            blocks[kind][name].append(line)
    for text in blocks["text"].values():
        while text and not text[-1].strip():
            text.pop()
    return blocks


# -- command line ---------------------------------------------------------------------------------------
@command
def main(argv: list[str] | None = None) -> int:
    """Command line entry point; returns the exit status (0 done, 2 bad input, 130 interrupted, 143 terminated)."""
    ap = Parser(prog="python -m cosim.study", description=STUDY_HELP + " --model reactive: " + REACTIVE.help)
    ap.add_argument(
        "--model",
        choices=sorted(MODELS),
        default=PAPER.name,
        help="whose study: the paper's model (default, results/study) or the reactive, free-swimming fish "
        "(results/study_reactive, sweeps/reactive)",
    )
    add_output_options(
        ap,
        "output folder (default results/study_run, with --reduced results/study_reduced; with --model reactive "
        "results/study_reactive_run, results/study_reactive_reduced)",
        "write into the committed results/study/ (--model reactive: results/study_reactive/) (its points, "
        "results.csv files, figures, tables.json, "
        "tables.md), overwriting them",
    )
    ap.add_argument("--reduced", action="store_true", help="one value of every axis: a few points, about a minute")
    ap.add_argument("--workers", type=int, default=2, help="worker processes of the sweeps (default 2)")
    ap.add_argument("--serial", action="store_true", help="run the points one after the other in this process")
    ap.add_argument(
        "--no-reuse",
        action="store_true",
        help="run every point, also those the committed results hold for this code (by default copied from there)",
    )
    ap.add_argument("--analyse", action="store_true", help="only analyse the results already in --out")
    ap.add_argument(
        "--write-doc",
        type=Path,
        metavar="MD",
        action="append",
        help="also replace the marked tables and texts of this markdown file (docs/results.md, docs/metrics.md) by "
        "the generated ones; may be given more than once",
    )
    a = ap.parse_args(argv)
    model = MODELS[a.model]
    if a.workers < 1:
        print(f"error: --workers: expected a whole number >= 1, got {a.workers}", file=sys.stderr)
        return 2
    default = model.committed if a.analyse else model.default_out[a.reduced]
    a.out = output_path(
        a, model.committed, default, {"--reduced": a.reduced}, f"the full study into {_shown(model.committed)}"
    )
    with stop_on_signals(hang_up=False, watchdog=False):
        try:
            if a.analyse:
                if not a.out.is_dir():
                    print(f"error: --out {a.out}: no such folder (run without --analyse first)", file=sys.stderr)
                    return 2
                warn_stale(a.out, model=model)
                if a.out.resolve() == model.committed.resolve() and not a.update_committed:
                    print(
                        "error: --analyse of the committed results rewrites them: add --update-committed",
                        file=sys.stderr,
                    )
                    return 2
                write_outputs(a.out, model)
            else:
                try:
                    run_all(
                        a.out, reduced=a.reduced, workers=a.workers, serial=a.serial, reuse=not a.no_reuse, model=model
                    )
                except ValueError as exc:
                    print(f"error: --out: {exc}", file=sys.stderr)
                    return 2
                warn_stale(a.out, model=model)
        except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM (cosim.console.cli.stop_on_signals)
            what = "terminated" if isinstance(exc, Terminated) else "interrupted"
            print(f"study: {what}; the finished points are in {a.out}: the same command resumes", file=sys.stderr)
            return exit_status(exc)
    for doc in a.write_doc or []:
        try:
            names = update_doc(doc, (a.out / "tables.md").read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            print(f"error: --write-doc: {exc}", file=sys.stderr)
            return 2
        print(f"study: {len(names)} tables and texts written into {doc}", file=sys.stderr)
    print(f"study: tables in {a.out / 'tables.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
