"""Animation of a recorded run: the fish swimming through the flow field, as a GIF.

``python -m cosim.animate results/karman/VMM.csv [-o out.gif | --update-committed] [--fps 15] [--speedup 1]
[--start T] [--stop T] [--scenario karman.json] [--background] [--window 1.4]``

The GIF goes beside the CSV as ``<name>_animation.gif`` (or ``-o``); ``--update-committed`` replaces the
committed ``results/karman/VMM.gif`` instead.

The fish is drawn from the recorded points of the plant (``plant.p0x`` ... ``plant.p2y``, world frame): the
head ahead of joint 1 (P0) along the swimming axis (the head rides on its rail), the body link from joint 1
through the body pressure point P1 to joint 2, and the tail link from joint 2 through the tail pressure
point P2 to the tail tip (the link lengths and pressure-point distances are the plant's parameters). The view
follows the head. With a Karman street the vortices are drawn where the flow field puts them at each frame's
time (upper row clockwise for the default wake, marked by the sign of the circulation), and ``--background``
shades the water speed |u| of the field. The flow field's parameters are those of the run: the scenario
named in ``summary.json`` beside the CSV (its flow-field start values and the variant's overrides), or
``--scenario``. Frames are written with matplotlib's PillowWriter.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ..console.cli import Parser, add_output_options, command, output_path
from ..inputs.rules import read_json
from ..inputs.scenario import ScenarioError, one_line, scenario_document

#: The GIF the repository ships (README), written only with ``--update-committed``.
COMMITTED_GIF = Path(__file__).resolve().parents[2] / "results" / "karman" / "VMM.gif"
#: Top of the colour scale of the |u| shading [m/s] (faster water takes the top colour): the street's vortex cores
#: reach about this with karman.json's circulation.
BACKGROUND_MAX_SPEED = 0.5

#: Columns the animation reads.
POINT_COLUMNS = ("plant.p0x", "plant.p0y", "plant.p1x", "plant.p1y", "plant.p2x", "plant.p2y")
#: Drawn length of the head ahead of joint 1 [m] (the paper gives the head's cross-section, not its shape).
HEAD_LENGTH = 0.15
#: Grid of the background's water speed: points along x and y.
BACKGROUND_GRID = (72, 36)


class AnimationError(ValueError):
    """Bad input for the animation (a missing file or column, a bad option): one line."""


@dataclasses.dataclass
class Run:
    """What the animation needs of one recorded run."""

    time: np.ndarray
    points: dict[str, np.ndarray]
    flow: dict[str, Any]
    plant: dict[str, Any]
    label: str


def _overrides_for(component: str, scenario: dict, variant: dict[str, Any]) -> dict[str, Any]:
    values = dict((scenario.get("components", {}).get(component) or {}).get("start") or {})
    for key, value in variant.items():
        comp, _, var = key.partition(".")
        if comp == component:
            values[var] = value
    return values


def load_run(csv_path: str | Path, scenario_path: str | Path | None = None) -> Run:
    """The recorded points of ``csv_path`` and the flow field's and plant's settings of its run.

    The settings come from ``scenario_path``, else from the scenario that ``summary.json`` beside the CSV
    names (with the overrides of the CSV's variant); without either, the models' defaults.
    """
    from ..analysis.streamed import Columns

    csv_path = Path(csv_path)
    if not csv_path.is_file():
        raise AnimationError(f"{csv_path}: no such file (expected a result CSV, e.g. results/karman/VMM.csv)")
    try:  # only the columns drawn, parsed in chunks
        src = Columns.from_csv(csv_path, ["time", *POINT_COLUMNS])
        try:
            table = src.whole(list(src.names))
        finally:
            src.close()
    except (ValueError, OSError) as exc:
        raise AnimationError(f"{csv_path}: cannot read the result CSV: {exc}") from None
    missing = [c for c in ("time",) + POINT_COLUMNS if c not in table]
    if missing:
        raise AnimationError(f"{csv_path}: expected the columns {', '.join(missing)} (record the plant's outputs)")
    t = np.asarray(table["time"], dtype=float)
    if t.size < 2:
        raise AnimationError(f"{csv_path}: expected at least 2 rows, got {t.size}")
    variant: dict[str, Any] = {}
    scenario: dict = {}
    summary_path = csv_path.parent / "summary.json"
    if scenario_path is None and summary_path.is_file():
        try:
            summary = read_json(summary_path, "summary")
            entry = (summary.get("variants") or {}).get(csv_path.stem) or {}
            variant = entry.get("overrides") or {}
            named = Path(summary.get("scenario", ""))
            # as recorded (relative to the output folder), as given, beside the CSV, here
            for candidate in (csv_path.parent / named, named, csv_path.parent / named.name, Path.cwd() / named.name):
                if str(named) and candidate.is_file():
                    scenario_path = candidate
                    break
        except (OSError, ValueError, AttributeError) as exc:
            raise AnimationError(f"{summary_path}: cannot read the run's summary: {exc}") from None
    if scenario_path is not None:
        scenario_path = Path(scenario_path)
        try:  # with its base scenarios (extends) merged in
            scenario = scenario_document(scenario_path)
        except OSError as exc:
            raise AnimationError(f"{scenario_path}: cannot read the scenario: {exc.strerror}") from None
        except ScenarioError as exc:
            raise AnimationError(one_line(str(exc))) from None
        if not isinstance(scenario, dict):
            raise AnimationError(f"{scenario_path}: expected a JSON object (a scenario)")
    return Run(
        time=t,
        points={c: np.asarray(table[c], dtype=float) for c in POINT_COLUMNS},
        flow=_overrides_for("flowfield", scenario, variant),
        plant=_overrides_for("plant", scenario, variant),
        label=csv_path.stem,
    )


def _parameters(cls: type, values: dict[str, Any], what: str) -> Any:
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise AnimationError(f"{what}: unknown parameters {', '.join(unknown)}")
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        raise AnimationError(f"{what}: {exc}") from None


def fish_outline(points: dict[str, float], plant: Any) -> np.ndarray:
    """Polyline head tip, joint 1, joint 2, tail tip [m] (4 x 2) from the recorded points of one instant.

    Joint 2 lies on the line from joint 1 through P1 at L1 (P1 at Ld1), the tail tip on the line from joint 2
    through P2 at L2 (P2 at Ld2); the head points along +x (the head rides on its rail).
    """
    p0 = np.array([points["plant.p0x"], points["plant.p0y"]])
    p1 = np.array([points["plant.p1x"], points["plant.p1y"]])
    p2 = np.array([points["plant.p2x"], points["plant.p2y"]])
    j2 = p0 + (p1 - p0) * (plant.L1 / plant.Ld1)
    tip = j2 + (p2 - j2) * (plant.L2 / plant.Ld2)
    head = p0 + np.array([HEAD_LENGTH, 0.0])
    return np.array([head, p0, j2, tip])


def vortex_positions(flow_model: Any, t: float, x_min: float, x_max: float) -> list[tuple[float, float, float]]:
    """(x, y, circulation sign) of the street's vortices with x in [x_min, x_max] [m] at time ``t`` [s]."""
    p, s = flow_model.params, flow_model.street
    cu, cv = flow_model.field.street_velocity
    sign_upper = -p.stream_sign  # the row at y_centre + h/2 (docs/flowfield.md)
    out = []
    for x0, y0, sign in (
        (p.x_vortex, p.y_centre + 0.5 * s.h, sign_upper),
        (p.x_vortex + 0.5 * s.a, p.y_centre - 0.5 * s.h, -sign_upper),
    ):
        xs = x0 + cu * t
        n0, n1 = math.ceil((x_min - xs) / s.a), math.floor((x_max - xs) / s.a)
        out.extend((xs + n * s.a, y0 + cv * t, float(sign)) for n in range(n0, n1 + 1))
    return out


def _draw_vortices(ax, flow, rc: float, t: float, x_min: float, x_max: float) -> None:
    """The Karman street's vortex cores between x_min and x_max [m] at time t [s], each with its sense of rotation."""
    from matplotlib.patches import Circle

    radius = max(rc, 0.02)
    for xv, yv, sign in vortex_positions(flow, t, x_min, x_max):
        colour = "tab:blue" if sign > 0 else "tab:red"
        ax.add_patch(Circle((xv, yv), radius, fill=False, ec=colour, lw=1.5))
        # the sense of rotation: on top of a counter-clockwise vortex the water moves toward -x
        ax.annotate(
            "",
            xy=(xv - 0.6 * radius * sign, yv + radius),
            xytext=(xv + 0.6 * radius * sign, yv + radius),
            arrowprops={"arrowstyle": "->", "color": colour, "lw": 1.0},
        )


def _draw_fish(ax, fish: np.ndarray) -> None:
    """The fish's head, body link, tail link and joints from its outline points (:func:`fish_outline`)."""
    ax.plot(fish[:2, 0], fish[:2, 1], color="0.2", lw=7, solid_capstyle="round")  # head
    ax.plot(fish[1:3, 0], fish[1:3, 1], color="tab:orange", lw=5, solid_capstyle="round")  # body link
    ax.plot(fish[2:, 0], fish[2:, 1], color="tab:green", lw=3.5, solid_capstyle="round")  # tail link
    ax.plot(fish[1:3, 0], fish[1:3, 1], "ko", ms=3)  # joints


def animate(
    run: Run,
    out: str | Path,
    fps: float = 15.0,
    speedup: float = 1.0,
    start: float | None = None,
    stop: float | None = None,
    background: bool = False,
    window: float = 1.4,
    dpi: int = 80,
) -> Path:
    """Write the GIF of ``run`` to ``out``: frames every ``speedup / fps`` s of simulated time in [start, stop].

    Parameters
    ----------
    run : Run
        From :func:`load_run`.
    out : str or Path
        The GIF file.
    fps : float
        Frames per second of the GIF [1/s].
    speedup : float
        Simulated seconds per second of the GIF [1].
    start, stop : float, optional
        Simulated time span [s] (default: the whole record).
    background : bool
        Shade the water speed |u| [m/s] of the flow field.
    window : float
        Width of the view that follows the head [m].
    dpi : int
        Resolution of the frames.
    """
    from matplotlib.animation import PillowWriter
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from fmus.flowfield.model import FlowFieldModel, FlowFieldParameters
    from fmus.plant.model import FishPlantParameters

    for name, value in (("fps", fps), ("speedup", speedup), ("window", window)):
        if not (math.isfinite(value) and value > 0):
            raise AnimationError(f"--{name}: expected a positive number, got {value:g}")
    t = run.time
    t0 = float(t[0]) if start is None else float(start)
    t1 = float(t[-1]) if stop is None else float(stop)
    if not (t[0] <= t0 < t1 <= t[-1] + 1e-12):
        raise AnimationError(
            f"--start/--stop: expected {float(t[0]):g} <= start < stop <= {float(t[-1]):g} s (the record), "
            f"got {t0:g} and {t1:g}"
        )
    plant = _parameters(FishPlantParameters, run.plant, "plant")
    flow_params = _parameters(FlowFieldParameters, run.flow, "flowfield")
    flow = FlowFieldModel(flow_params)
    karman = flow_params.kind == "karman"
    frames = np.arange(t0, t1 + 1e-12, speedup / fps)
    out = Path(out)
    if not out.parent.is_dir():
        raise AnimationError(f"{out}: the folder {out.parent} does not exist")

    height = 0.5 * window
    fig = Figure(figsize=(7.0, 7.0 * height / window + 0.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_aspect("equal")
    shading = background and flow_params.kind != "recorded"
    if shading:  # one colour scale for every frame, so that a colour means one speed throughout
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import Normalize

        norm = Normalize(0.0, BACKGROUND_MAX_SPEED)
        fig.colorbar(
            ScalarMappable(norm, "Blues"), ax=ax, label="water speed |u| [m/s]", extend="max", shrink=0.8, pad=0.02
        )
    writer = PillowWriter(fps=fps)
    with writer.saving(fig, str(out), dpi):
        for tf in frames:
            pts = {c: float(np.interp(tf, t, y)) for c, y in run.points.items()}
            fish = fish_outline(pts, plant)
            xc = fish[1, 0] - 0.25 * window  # the view follows joint 1, the fish in its right half
            x_min, x_max = xc - 0.5 * window, xc + 0.5 * window
            y_min, y_max = -0.5 * height, 0.5 * height
            ax.clear()
            if shading:
                nx, ny = BACKGROUND_GRID
                gx, gy = np.linspace(x_min, x_max, nx), np.linspace(y_min, y_max, ny)
                speed = np.array([[math.hypot(*flow.velocity(x, y, tf)) for x in gx] for y in gy])
                ax.pcolormesh(gx, gy, speed, cmap="Blues", norm=norm, shading="auto")
            if karman:
                _draw_vortices(ax, flow, flow_params.rc, tf, x_min - 0.1, x_max + 0.1)
            _draw_fish(ax, fish)
            ax.set(xlim=(x_min, x_max), ylim=(y_min, y_max), xlabel="x [m] (world frame)", ylabel="y [m]")
            title = f"{run.label}: t = {tf:6.2f} s"
            if karman:
                title += "   (vortex cores: blue counter-clockwise, red clockwise)"
            ax.set_title(title, fontsize=9)
            writer.grab_frame()
    return out


def _parser() -> argparse.ArgumentParser:
    p = Parser(prog="python -m cosim.animate", description="Animate a recorded run as a GIF.")
    p.add_argument("csv", type=Path, help="result CSV of one variant, e.g. results/karman/VMM.csv")
    add_output_options(
        p,
        "GIF file (default: beside the CSV, <name>_animation.gif)",
        f"write the committed GIF {COMMITTED_GIF.relative_to(COMMITTED_GIF.parents[2])} instead (overwrites it)",
        short=True,
    )
    p.add_argument("--fps", type=float, default=15.0, help="frames per second of the GIF (default 15)")
    p.add_argument("--speedup", type=float, default=1.0, help="simulated seconds per GIF second (default 1)")
    p.add_argument("--start", type=float, default=None, help="first simulated time [s] (default: the record's)")
    p.add_argument("--stop", type=float, default=None, help="last simulated time [s] (default: the record's)")
    p.add_argument("--scenario", type=Path, default=None, help="scenario of the run (default: named in summary.json)")
    p.add_argument("--background", action="store_true", help="shade the water speed |u| of the flow field")
    p.add_argument("--window", type=float, default=1.4, help="width of the view that follows the head [m]")
    return p


@command
def main(argv: list[str] | None = None) -> int:
    """Command line entry point: 0 written, 2 bad input (one line on stderr)."""
    from ..inputs.scenario import one_line

    args = _parser().parse_args(argv)
    try:
        run = load_run(args.csv, args.scenario)
        default = args.csv.with_name(f"{args.csv.stem}_animation.gif")
        out = output_path(args, COMMITTED_GIF, default, what="the committed GIF")
        path = animate(run, out, args.fps, args.speedup, args.start, args.stop, args.background, args.window)
    except AnimationError as exc:
        print(f"error: {one_line(str(exc))} (see python -m cosim.animate --help)", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"error: {one_line(f'{exc.filename or args.out}: {exc.strerror}')}", file=sys.stderr)
        return 2
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
