"""The study's measures that the free head needs (docs/results_reactive_rule.md), and the joint modes.

- **The course of a run** (:func:`course_of_run`): the swimming direction is the chord of joint 1's displacement
  over the metric window's whole beats, ``e = dp / |dp|``; the held speed along it ``|dp| / Tw``; the direction's
  angle from the set course +x; the heading drift, the change of the beat-mean heading between the window's first
  and last whole beat; and the mean muscle stiffness over the window (equal-stiffness pairs, joint modes). They
  are read from a run's CSV (``plant.x``, ``plant.y``, ``plant.psi``, ``controller.phase``, ``controller.k1``,
  ``controller.k2``), which the study keeps until these are extracted.
- **The joint modes** (:func:`joint_mode_frequencies`): the natural frequencies of the linearised plant at rest,
  the generalised eigenproblem ``K v = w^2 M v`` of the plant's mass matrix (rigid plus added, the head free:
  :func:`fmus.plant.reactive.mass_matrix`) and the joint stiffness ``K = diag(0, 0, 0, k1, k2)``; the three rigid
  modes of the free head (x, y, yaw) have zero frequency and are left out.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

#: The rule's course conditions: the swimming direction within 10 deg of +x, the heading drift below 5 deg.
MAX_DIRECTION_DEG = 10.0
MAX_HEADING_DRIFT_DEG = 5.0
#: The coordinates of the plant's mass matrix: (x, y, psi, theta10, theta21); the joints are the last two.
JOINTS = (3, 4)


def course_of_run(csv_path: Path, window: Sequence[float]) -> dict[str, float] | None:
    """The course measures of one recorded run over its metric window ``window`` = (start, stop) [s].

    Returns
    -------
    dict or None
        ``chord_speed`` [m/s] = |dp| / Tw; ``direction_deg`` [deg] = the angle of dp from +x; ``heading_drift_deg``
        [deg] = beat-mean psi of the last whole beat minus that of the first; ``mean_k1``, ``mean_k2`` [N.m/rad]
        the mean muscle stiffness over the window; ``beats`` the whole beats in the window. None if the window
        holds no whole beat or a column is missing.
    """
    from ..analysis.metrics import period_boundaries, reference_phase

    table = read_columns(csv_path, COURSE_COLUMNS)
    if table is None:
        return None
    t = np.asarray(table["time"], dtype=float)
    phase, _ = reference_phase(table)
    if phase is None:
        return None
    tb = period_boundaries(t, phase)
    ta, tz = float(window[0]), float(window[1])
    eps = 1e-9 * max(1.0, abs(tz))
    tb = tb[(tb >= ta - eps) & (tb <= tz + eps)]
    if tb.size < 3:  # a first and a last whole beat
        return None
    x, y, psi = (np.asarray(table[k], dtype=float) for k in ("plant.x", "plant.y", "plant.psi"))
    dx = float(np.interp(tb[-1], t, x) - np.interp(tb[0], t, x))
    dy = float(np.interp(tb[-1], t, y) - np.interp(tb[0], t, y))
    inside = (t >= tb[0]) & (t <= tb[-1])
    return {
        "chord_speed": math.hypot(dx, dy) / (tb[-1] - tb[0]),
        "direction_deg": math.degrees(math.atan2(dy, dx)),
        "heading_drift_deg": math.degrees(_beat_mean(t, psi, tb[-2], tb[-1]) - _beat_mean(t, psi, tb[0], tb[1])),
        "mean_k1": float(np.mean(np.asarray(table["controller.k1"], dtype=float)[inside])),
        "mean_k2": float(np.mean(np.asarray(table["controller.k2"], dtype=float)[inside])),
        "beats": int(tb.size - 1),
    }


#: The recorded columns the course measures read.
COURSE_COLUMNS = ("time", "plant.x", "plant.y", "plant.psi", "controller.phase", "controller.k1", "controller.k2")


def read_columns(csv_path: Path, names: Sequence[str]) -> dict[str, np.ndarray] | None:
    """Only the columns ``names`` of a result CSV (header cells ``name [unit]``), as float arrays; None if one is
    missing. A run's CSV holds some 80 columns; reading the few needed is ten times faster than the whole table."""
    with open(csv_path, encoding="utf-8") as f:
        header = [h.split(" [")[0].strip() for h in f.readline().rstrip("\n").split(",")]
        if any(n not in header for n in names):
            return None
        idx = [header.index(n) for n in names]
        rows = [line.split(",") for line in f if line.strip()]
    return {n: np.array([float(r[i]) for r in rows]) for n, i in zip(names, idx, strict=True)}


def _beat_mean(t: np.ndarray, y: np.ndarray, ta: float, tb: float) -> float:
    """The time mean of the piecewise-linear ``y(t)`` over [ta, tb] (trapezoid rule, end points interpolated)."""
    inner = (t > ta) & (t < tb)
    ts = np.concatenate(([ta], t[inner], [tb]))
    ys = np.concatenate(([np.interp(ta, t, y)], y[inner], [np.interp(tb, t, y)]))
    return float(np.sum(0.5 * (ys[1:] + ys[:-1]) * np.diff(ts)) / (tb - ta))


def holds_course(course: dict[str, Any] | None) -> bool:
    """The rule's course condition: direction within :data:`MAX_DIRECTION_DEG` of +x and heading drift below
    :data:`MAX_HEADING_DRIFT_DEG` (False without the measures)."""
    if not course:
        return False
    return abs(course["direction_deg"]) < MAX_DIRECTION_DEG and abs(course["heading_drift_deg"]) < MAX_HEADING_DRIFT_DEG


def joint_mode_frequencies(
    k1: float, k2: float, params: Any = None, locked: Sequence[int] = (), q: Sequence[float] = (0.0,) * 5
) -> list[float]:
    """Natural frequencies [Hz] of the joint modes, linearised at the configuration ``q`` (rest by default).

    Parameters
    ----------
    k1, k2 : float
        Joint stiffness [N.m/rad] of joints 1 and 2.
    params : FishPlantParameters, optional
        The plant's parameters (default: the reactive plant's defaults with the added masses).
    locked : sequence of int
        Coordinates of (x, y, psi, theta10, theta21) held fixed (e.g. (0, 1, 2) for the head on a rail with its
        surge held, (0, 1, 2, 4) for joint 1 alone).

    Returns
    -------
    list of float
        The nonzero mode frequencies, ascending (the free coordinates' rigid modes left out).
    """
    from fmus.plant import reactive
    from fmus.plant.model import FishPlantParameters

    m = reactive.mass_matrix(params if params is not None else FishPlantParameters(), list(q))
    k = np.zeros((5, 5))
    k[JOINTS[0], JOINTS[0]], k[JOINTS[1], JOINTS[1]] = k1, k2
    free = [i for i in range(5) if i not in set(locked)]
    # K v = w^2 M v with M = L L^T symmetric positive definite: the eigenvalues of L^-1 K L^-T (numpy alone)
    chol = np.linalg.cholesky(m[np.ix_(free, free)])
    inv = np.linalg.inv(chol)
    w2 = np.linalg.eigvalsh(inv @ k[np.ix_(free, free)] @ inv.T)
    scale = max(k1, k2, 1e-300) / max(np.max(np.diag(m)), 1e-300)
    return [math.sqrt(x) / (2.0 * math.pi) for x in sorted(w2) if x > 1e-9 * scale]


def joint_modes_table(tables: dict[str, Any]) -> list[dict[str, Any]]:
    """The mechanism beside each compared run: its joint modes at its mean stiffness against its tail beat.

    For every run of the shipped and tuned comparisons (``tables["shipped"]``, ``tables["tuned"]`` of
    :func:`cosim.studies.study.analyse`): the mean muscle stiffness over the window [N.m/rad], the joint modes
    linearised at rest with the added masses and the head free [Hz], the tail-beat frequency [Hz] and the
    lower mode over the beat.
    """
    rows = []
    for kind in ("shipped", "tuned"):
        for case, cell in tables[kind].items():
            for variant in ("PM", "VMM"):
                run = cell.get(variant)
                if not run or not run.get("mean_k1") or not run.get("mean_k2"):
                    continue
                modes = joint_mode_frequencies(run["mean_k1"], run["mean_k2"])
                beat = run.get("mean_frequency")
                rows.append(
                    {
                        "kind": kind,
                        "case": case,
                        "variant": variant,
                        "gains": run["gains"],
                        "mean_k1": run["mean_k1"],
                        "mean_k2": run["mean_k2"],
                        "modes": modes,
                        "beat_frequency": beat,
                        "lower_mode_over_beat": modes[0] / beat if modes and beat else None,
                    }
                )
    return rows


def render_markdown(tables: dict[str, Any]) -> str:
    """The reactive study's own tables, each under a ``<!-- table: NAME -->`` marker (the shared ones come from
    :func:`cosim.studies.study.render_markdown`): the joint modes beside the tail beat, the course of each compared run,
    and the tuning grid by torque scale."""
    from .study import fmt

    lines: list[str] = []

    def table(name: str, head: list[str], rows: list[list[str]]) -> None:
        lines.extend([f"<!-- table: {name} -->", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)])
        lines.extend("| " + " | ".join(r) + " |" for r in rows)
        lines.append("")

    rows = [
        [
            f"{m['kind']} {m['case']}",
            m["variant"],
            fmt(m["gains"]["M_max1"] / 200.0, "{:g}"),
            fmt(m["mean_k1"], "{:.1f}"),
            fmt(m["mean_k2"], "{:.1f}"),
            " / ".join(f"{f:.2f}" for f in m["modes"]),
            fmt(m["beat_frequency"], "{:.3f}"),
            fmt(m["lower_mode_over_beat"], "{:.2f}"),
        ]
        for m in tables.get("joint_modes") or []
    ]
    head = ["case", "", "torque scale s", "mean k1 [N.m/rad]", "mean k2 [N.m/rad]", "joint modes [Hz]"]
    table("joint modes", head + ["tail beat [Hz]", "lower mode / beat"], rows)
    rows = []
    for kind in ("shipped", "tuned"):
        for case, cell in tables[kind].items():
            for variant in ("PM", "VMM"):
                r = cell.get(variant)
                if r:
                    rows.append(_course_row(f"{kind} {case}", variant, r))
    head = ["case", "", "speed along the chord [m/s]", "speed along +x [m/s]", "direction [deg]"]
    table("course", head + ["heading drift [deg]", "speed held", "course held"], rows)
    table("tuning grid", *_grid_rows(tables.get("tuning_grid") or []))
    keys = ("wake_loss", "head_lateral_loss", "head_drag_loss", "body_plate_loss", "tail_plate_loss")
    keys += ("water_kinetic_energy_change", "flow_work", "residual")
    rows = [
        [f"{b['kind']} {b['case']}", b["variant"], fmt(b["gains"].get("M_max1", 200.0) / 200.0, "{:g}")]
        + [fmt(100 * b[k] if isinstance(b.get(k), float) else None, "{:.2f}") for k in keys]
        for b in tables.get("budget") or []
    ]
    head = ["case", "", "torque scale s", "wake [%]", "head lateral drag [%]", "head axial drag [%]"]
    head += ["body plate [%]", "tail plate [%]", "water kinetic energy change [%]", "flow work [%]", "residual [%]"]
    table("budget with the wake", head, rows)
    rows = [
        [
            c["variant"],
            f"{c['flow']} {c['v_star']:g}",
            fmt(c["gains"].get("M_max1", 200.0) / 200.0, "{:g}"),
            f"{1e3 * c['step']:g} / {1e3 * c['half_step']:g}" if c.get("step") and c.get("half_step") else "-",
        ]
        + [fmt(100 * c["change"][k] if k in c["change"] else None, "{:+.2f}") for k in VERDICT_NUMBERS]
        + [fmt(100 * verdict_change(c) if verdict_change(c) is not None else None, "{:.2f}")]
        for c in tables.get("convergence") or []
    ]
    head = ["", "flow, v* [m/s]", "torque scale s", "step / half [ms]", "speed along the chord [%]", "P+* [%]"]
    table("convergence of the verdict's numbers", head + ["eta+ [%]", "largest [%]"], rows)
    return "\n".join(lines)


#: The numbers the verdict rests on (the rule's criteria): the held speed, P+* and eta+.
VERDICT_NUMBERS = ("mean_speed", "P_plus_star", "efficiency_positive")


def verdict_change(conv: dict[str, Any]) -> float | None:
    """The largest relative change, at half the step, of the numbers the verdict rests on (one entry of
    ``tables["convergence"]``); None if none was measured."""
    changes = [abs(conv["change"][k]) for k in VERDICT_NUMBERS if k in conv["change"]]
    return max(changes) if changes else None


def _course_row(case: str, variant: str, r: dict[str, Any]) -> list[str]:
    from .study import fmt

    return [
        case,
        variant,
        fmt(r.get("mean_speed"), "{:.4f}"),
        fmt(r.get("mean_speed_x"), "{:.4f}"),
        fmt(r.get("direction_deg"), "{:+.2f}"),
        fmt(r.get("heading_drift_deg"), "{:+.2f}"),
        fmt(r.get("speed_held"), ""),
        fmt(r.get("course_held"), ""),
    ]


def _grid_rows(grid: list[dict[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """The tuning grid at the street's shipped phase and in still water: P+* per run, * where it does not count."""
    from .study import fmt

    head = ["flow, v* [m/s]", "", "gains", "torque scale s", "P+* [W]", "eta+ [%]", "direction [deg]"]
    head += ["heading drift [deg]", "counts"]
    rows = []
    for g in sorted(grid, key=lambda g: (g["flow"], g["v_star"], g["variant"], -g["gains"]["M_max1"])):
        if g.get("x_vortex") not in (None, 0.0):
            continue
        gains = g["gains"]
        rows.append(
            [
                f"{g['flow']} {g['v_star']:g}",
                g["variant"],
                f"K2 {gains['K2']:g}" if g["variant"] == "PM" else f"H1 {gains['H1']:g}, H2 {gains['H2']:g}",
                fmt(gains["M_max1"] / 200.0, "{:g}"),
                fmt(g["P_plus_star"], "{:.2f}"),
                fmt(100 * g["efficiency_positive"], "{:.3f}"),
                fmt(g.get("direction_deg"), "{:+.1f}"),
                fmt(g.get("heading_drift_deg"), "{:+.1f}"),
                fmt(g["held"], ""),
            ]
        )
    return head, rows
