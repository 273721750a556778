"""Bytecode instructions the drag plant and the reactive free plant execute per macro step: a count that does not drift.

``python benchmarks/plant_bytecode.py``

Runs steady.json PM and steady_reactive.json PM in the monolithic loop (:func:`cosim.tools.bench.monolithic`) for 1 s,
then counts, with ``sys.settrace`` opcode events, the instructions of one further ``step`` (5 ms: ten substeps of
four stages) and one ``outputs`` call of each plant from that state, and of one right-hand side of each (the drag
plant's at a fixed state, the reactive one's in still water). CPython's instructions are not time, but on a shared
machine whose wall times drift by tens of percent they show what a change removed (docs/performance.md).
"""

from __future__ import annotations

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from cosim.tools import bench  # noqa: E402
from fmus.plant import reactive  # noqa: E402
from fmus.plant.model import FishPlantModel, FishPlantParameters  # noqa: E402


def executed(fn, *args) -> int:
    """Bytecode instructions executed by ``fn(*args)``, callees included."""
    n = 0

    def trace(frame, event, arg):
        frame.f_trace_opcodes = True
        return local

    def local(frame, event, arg):
        nonlocal n
        if event == "opcode":
            n += 1
        return local

    sys.settrace(trace)
    try:
        fn(*args)
    finally:
        sys.settrace(None)
    return n


def plant_after(scenario: Path, stop: float = 1.0):
    """The plant model and its last inputs after ``stop`` [s] of the scenario's PM variant."""
    seen = {}
    step = FishPlantModel.step

    def spy(self, t, h, u):
        seen["model"], seen["u"] = self, u.copy()
        return step(self, t, h, u)

    FishPlantModel.step = spy
    try:
        bench.monolithic(scenario, stop=stop)
    finally:
        FishPlantModel.step = step
    return seen["model"], seen["u"]


def main() -> int:
    counts = {}
    for name, scenario in (("drag, rail", bench.SCENARIO), ("reactive, free", bench.REACTIVE_SCENARIO)):
        model, u = plant_after(scenario)
        state = model.get_state()
        n_step = executed(model.step, 1.0, 0.005, u)
        model.set_state(state)
        counts[name] = n_step + executed(model.outputs, u)
        print(f"{name:>15}: step {n_step}, outputs {counts[name] - n_step}, together {counts[name]} per macro step")
    print(f"ratio {counts['reactive, free'] / counts['drag, rail']:.2f}")
    drag = FishPlantModel(FishPlantParameters())
    drag._setup()
    n_drag = executed(drag._rhs, 0.1, 0.2, 0.3, 0.4, -0.4, 0.1, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0)
    rhs = reactive.make_fast_rhs(FishPlantParameters(hydrodynamics="reactive", head_motion="free"), True, True)
    g = (0.0, 0.0, 0.05, 0.2, -0.5, 0.45, 0.01, 0.1, 0.8, -1.5)
    n_reactive = executed(rhs, g, 0.3, 0.2, (0.0,) * 6, (0.0,) * 6)
    print(f"right-hand side: drag {n_drag}, reactive free (still water) {n_reactive}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
