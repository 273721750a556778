"""Regenerate the golden results: ``python -m tests.golden.make_golden`` (from the repository's top folder).

Runs every variant of each shipped scenario (:data:`SCENARIOS`) for :data:`STOP` seconds through the master,
keeps every output of the plant, the controller and the flow field (:func:`signals`) every :data:`EVERY`
seconds, and writes ``tests/golden/<scenario>/<variant>.csv`` (the master's CSV format: ``name [unit]``
header, shortest round-trip floats), replacing the folder's files. ``tests/golden/test_golden.py`` reruns the
same and compares in a tolerance tube (``tests/golden/README.md``). Nothing else writes these files.
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

from cosim.inputs.scenario import our_model_class, scenario_document
from cosim.simulation.master import run_scenario
from cosim.stepping.recorder import Table, header_cell, read_csv

REPO = Path(__file__).resolve().parents[2]
GOLDEN = Path(__file__).resolve().parent
#: The scenarios whose variants have golden results, relative to the repository.
SCENARIOS = ("steady.json", "karman.json")
#: Length of each run [s]: past the start-up transient into steady swimming, a few seconds of CPU in all.
STOP = 3.0
#: Spacing of the kept rows [s]: a tail beat (about 1 s) is 100 rows.
EVERY = 0.01
COMPONENTS = ("plant", "controller", "flowfield")


def signals() -> list[str]:
    """The compared signals: every output of our three components (the flow field's are u, v at the points)."""
    return [f"{c}.{p.name}" for c in COMPONENTS for p in our_model_class(c).OUTPUTS]


def variants_of(scenario: str) -> list[str]:
    """The variant names of a shipped scenario (its base scenarios merged in)."""
    return list(scenario_document(REPO / scenario).get("variants") or {})


def run(scenario: str, variant: str, work: Path, data: dict | None = None, fmu_dir: Path | None = None) -> Table:
    """One variant run for :data:`STOP` s, every :data:`EVERY` s, the :func:`signals` (and ``time``).

    ``data`` replaces the scenario's content (a perturbed copy, for checking that the comparison notices).
    """
    outcome = run_scenario(
        REPO / scenario, out=work, variants=[variant], stop=STOP, plots=False, data=data, fmu_dir=fmu_dir
    )
    if not outcome.ok:
        raise RuntimeError(f"{scenario} {variant}: the run ended {outcome.results[variant].status}")
    table = read_csv(work / f"{variant}.csv")
    h = outcome.scenario.step_size
    every = round(EVERY / h)
    if not math.isclose(every * h, EVERY):
        raise ValueError(f"{scenario}: its step {h} s does not divide {EVERY} s")
    names = ["time"] + [s for s in signals() if s in table]
    return Table({n: table[n][::every] for n in names}, {n: table.units.get(n, "") for n in names})


def write(path: Path, table: Table) -> None:
    """``table`` as a CSV in the master's format (values as shortest round-trip floats)."""
    names = list(table)
    rows = [",".join(header_cell(n, table.units.get(n, "")) for n in names)]
    rows += [",".join(repr(float(v)) for v in row) for row in np.column_stack([table[n] for n in names])]
    path.write_text("\n".join(rows) + "\n")


def main(argv: list[str] | None = None) -> int:
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("``", "")).parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        for scenario in SCENARIOS:
            folder = GOLDEN / Path(scenario).stem
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir()
            for variant in variants_of(scenario):
                table = run(scenario, variant, Path(tmp) / Path(scenario).stem)
                missing = sorted(set(signals()) - set(table))
                if missing:
                    raise RuntimeError(f"{scenario} {variant}: not recorded: {', '.join(missing)}")
                write(folder / f"{variant}.csv", table)
                print(f"{folder.relative_to(REPO)}/{variant}.csv: {len(table['time'])} rows, {len(table) - 1} signals")
    return 0


if __name__ == "__main__":
    sys.exit(main())
