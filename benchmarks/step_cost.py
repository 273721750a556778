"""Cost of one macro step of the fish system, measured three ways in the same run.

``python benchmarks/step_cost.py [--stop 3]``

1. bare loop: the three FMUs through :class:`cosim.slaves.FmuSlave`, hand-written Gauss-Seidel in the
   scenario's order, no recording: what FMI itself costs here;
2. master: ``steady.json`` (PM variant) through :func:`cosim.master.run_scenario`, recording every output;
3. in-process: the same scenario with the pure models behind :class:`cosim.slaves.ModelSlave` (no FMI).

Prints microseconds per macro step and the ratios to the bare loop. The machines are shared: compare
ratios within one run, not absolute times between runs.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from cosim.master import run_scenario  # noqa: E402
from cosim.slaves import FmuSlave  # noqa: E402
from fmus import model_reference  # noqa: E402
from fmus.build import ensure_built  # noqa: E402


def bare_loop(fmus: dict[str, Path], steps: int, h: float) -> float:
    """Seconds per macro step of a hand-written Gauss-Seidel loop over the three FMUs."""
    scenario = json.loads((REPO / "steady.json").read_text())
    slaves = {name: FmuSlave(path, name) for name, path in fmus.items()}
    try:
        slaves["controller"].start_up(0.0, None, {"mode": "PM", "v_ref": 0.4})
        slaves["plant"].start_up(0.0)
        slaves["flowfield"].start_up(0.0, None, scenario["components"]["flowfield"].get("start", {}))
        links: dict[str, list[tuple[str, str]]] = {n: [] for n in slaves}
        for src, dst in scenario["connections"]:
            (sc, sv), (dc, dv) = src.split("."), dst.split(".")
            links[dc].append((sc, sv, dv))
        order = scenario["algorithm"]["order"]
        # per slave: its outputs buffer, and its inputs as (source buffer, index) pairs
        outs = {
            n: slaves[n].real_buffer(sorted({sv for d in links.values() for sc, sv, _ in d if sc == n})) for n in order
        }
        out_pos = {
            n: {name: k for k, name in enumerate(sorted({sv for d in links.values() for sc, sv, _ in d if sc == n}))}
            for n in order
        }
        ins = {
            n: (
                slaves[n].real_buffer([dv for _, _, dv in links[n]]),
                [(outs[sc][1], out_pos[sc][sv]) for sc, sv, _ in links[n]],
            )
            for n in order
        }
        for n in order:
            slaves[n].get_real(*outs[n])
        t0 = time.perf_counter()
        for k in range(steps):
            t = k * h
            for n in order:
                (vr_in, val_in), sources = ins[n]
                for j, (buf, i) in enumerate(sources):
                    val_in[j] = buf[i]
                slaves[n].set_real(vr_in, val_in)
                slaves[n].do_step(t, h)
                slaves[n].get_real(*outs[n])
        return (time.perf_counter() - t0) / steps
    finally:
        for s in slaves.values():
            s.free()


def master_run(data: dict, stop: float, out: Path) -> float:
    outcome = run_scenario(REPO / "steady.json", out=out, variants=["PM"], stop=stop, plots=False, data=data)
    result = outcome.results["PM"]
    if result.status != "ok":
        raise SystemExit(f"run failed: {result.error}")
    return result.step_time / result.steps


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--stop", type=float, default=3.0, help="simulated seconds per measurement (default 3)")
    args = parser.parse_args(argv)
    scenario = json.loads((REPO / "steady.json").read_text())
    h = scenario["time"]["step"]
    steps = int(round(args.stop / h))
    fmus = ensure_built()
    with tempfile.TemporaryDirectory() as tmp:
        bare = bare_loop(fmus, steps, h)
        master = master_run(scenario, args.stop, Path(tmp) / "fmu")
        in_process = json.loads(json.dumps(scenario))
        for comp, spec in in_process["components"].items():
            spec.pop("fmu")
            spec["model"] = model_reference(comp)
        models = master_run(in_process, args.stop, Path(tmp) / "models")
    rows = [
        ("bare FMU loop (no recording)", bare),
        ("master, three FMUs, all outputs recorded", master),
        ("master, pure models in-process (no FMI)", models),
    ]
    print(f"steady.json, PM, {steps} macro steps of {h * 1e3:g} ms")
    for label, sec in rows:
        print(f"  {label:<42} {sec * 1e6:8.1f} us/step   x{sec / bare:5.2f} of the bare loop")
    assert all(math.isfinite(s) for _, s in rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
