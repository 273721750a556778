"""Hostile scenario files and command lines: each gets its exact one-line error and exit 2, never a traceback
or a hang (docs/reliability.md).

The table runs through the real CLI entry ``cosim.simulation.master.main`` in-process; a few cases run as real
subprocesses for the exit status and the absence of a traceback. Every case compares the complete
standard error, line for line, so a changed message fails.
"""

from __future__ import annotations

import contextlib
import copy
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest

from cosim.inputs.scenario import MAX_STEPS, ScenarioError, validate
from cosim.simulation.master import main, run_scenario
from fmus import model_reference

REPO = Path(__file__).resolve().parents[2]
CLOCK = "tests.fakes.clock.model:ClockModel"
GAIN = "tests.fakes.gain.model:GainModel"
PLANT, CONTROLLER, FLOWFIELD = (model_reference(c) for c in ("plant", "controller", "flowfield"))

BASE = {
    "components": {"c": {"model": CLOCK}, "g": {"model": GAIN}},
    "connections": [["c.ramp", "g.u"]],
    "time": {"stop": 0.01, "step": 0.001},
    "variants": {"A": {"g.k": 2.0}},
    "recording": {"output": "out"},
}
DELETE = object()


class NotAModel:
    """Has the attributes a component model has, but ``Parameters`` is no dataclass."""

    Parameters = int
    INPUTS = ()
    OUTPUTS = ()


def changed(**changes: Any) -> dict:
    """BASE with ``a/b/c`` -> value (``DELETE`` removes the key)."""
    d = copy.deepcopy(BASE)
    for dotted, value in changes.items():
        *parents, last = dotted.split("/")
        node = d
        for k in parents:
            node = node[int(k)] if isinstance(node, list) else node.setdefault(k, {})
        if value is DELETE:
            del node[last]
        else:
            node[last] = value
    return d


def base_text(old: str = "", new: str = "") -> str:
    """BASE as JSON text with the first ``old`` replaced by ``new`` (for what a dict cannot hold)."""
    text = json.dumps(BASE)
    assert old in text
    return text.replace(old, new, 1)


@dataclass
class Case:
    """A hostile input: the scenario (a dict, JSON text, or a function of the test folder that makes the file
    and returns its path), the options after it, and the expected standard error (``{scn}`` is the scenario's
    path, ``{tmp}`` the test folder, the current directory)."""

    id: str
    scenario: dict | str | Callable[[Path], Path]
    argv: list[str]
    expected: list[str]
    run: bool = False  # run for real instead of --check (then nothing may be written either)
    setup: Callable[[Path], None] = field(default=lambda tmp: None)


def e(what: str) -> str:
    return "error: {scn}: " + what


def fifo(tmp: Path) -> Path:
    os.mkfifo(tmp / "fifo.json")
    return tmp / "fifo.json"


def sparse(size: int) -> Callable[[Path], Path]:
    def make(tmp: Path) -> Path:
        path = tmp / "big.json"
        with open(path, "wb") as f:
            f.truncate(size)
        return path

    return make


def file_at(name: str, content: str = "x") -> Callable[[Path], None]:
    def make(tmp: Path) -> None:
        (tmp / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp / name).write_text(content)

    return make


def folder_at(name: str) -> Callable[[Path], None]:
    return lambda tmp: (tmp / name).mkdir(parents=True)


DUP = "each key at most once (JSON readers disagree on which value counts)"
LONG = "x" * 300

CASES = [
    # -- the document itself
    Case(
        "integer of 5000 digits",
        base_text('"stop": 0.01', '"stop": ' + "1" * 5000),
        ["--check"],
        [e("time.stop: an integer of 5000 digits is beyond float64; expected a number of magnitude below 1.8e308")],
    ),
    Case(
        "negative integer of 5000 digits",
        base_text('"stop": 0.01', '"stop": -' + "9" * 5000),
        ["--check"],
        [e("time.stop: an integer of 5000 digits is beyond float64; expected a number of magnitude below 1.8e308")],
    ),
    Case(
        "integer of 400 digits in a start value",
        base_text('"g.k": 2.0', '"g.k": 1' + "0" * 399),
        ["--check"],
        [
            e(
                'variants.A["g.k"]: an integer of 400 digits is beyond float64; expected a number of magnitude below '
                "1.8e308"
            )
        ],
    ),
    Case(
        "integer just beyond float64",
        base_text('"g.k": 2.0', '"g.k": ' + str(2**1024)),
        ["--check"],
        [
            e(
                'variants.A["g.k"]: an integer of 309 digits is beyond float64; expected a number of magnitude below '
                "1.8e308"
            )
        ],
    ),
    Case(
        "100000-deep list",
        "[" * 100_000 + "]" * 100_000,
        ["--check"],
        [e("line 1 column 33: nested more than 32 levels deep; expected at most 32")],
    ),
    Case(
        "100000-deep object",
        '{"a":' * 100_000 + "1" + "}" * 100_000,
        ["--check"],
        [e("line 1 column 161: nested more than 32 levels deep; expected at most 32")],
    ),
    Case(
        "deep nesting on line 3",
        base_text('"variants": {', '\n\n"description": ' + "[" * 40 + "]" * 40 + ', "variants": {'),
        ["--check"],
        [e("line 3 column 47: nested more than 32 levels deep; expected at most 32")],
    ),
    Case(
        "a megabyte of escaped quotes (quadratic for a naive string scan)",
        '"\\' * 500_000,
        ["--check"],
        [e("line 1 column 1: invalid JSON: Unterminated string starting at")],
    ),
    Case(
        "duplicate top-level key",
        base_text('"time": {', '"time": {"stop": 1.0, "step": 0.5}, "time": {'),
        ["--check"],
        [e(f"time: key 'time' given more than once; {DUP}")],
    ),
    Case(
        "duplicate key in an object",
        base_text('"stop": 0.01', '"stop": 0.01, "stop": 0.02'),
        ["--check"],
        [e(f"time.stop: key 'stop' given more than once; {DUP}")],
    ),
    Case(
        "duplicate component",
        base_text('"g": {', '"g": {"model": "x:y"}, "g": {'),
        ["--check"],
        [e(f"components.g: key 'g' given more than once; {DUP}")],
    ),
    Case(
        "duplicate variant value, reported with the other problems",
        base_text('"g.k": 2.0', '"g.k": 2.0, "g.k": 3.0, "g.kk": 1'),
        ["--check"],
        [
            e(f"variants.A[\"g.k\"]: key 'g.k' given more than once; {DUP}"),
            e("variants.A[\"g.kk\"]: component 'g' has no variable 'kk'; did you mean 'k'?"),
        ],
    ),
    Case("empty file", "", ["--check"], [e("line 1 column 1: invalid JSON: Expecting value")]),
    Case(
        "byte-order mark",
        "\ufeff" + json.dumps(BASE),
        ["--check"],
        [e("line 1 column 1: invalid JSON: Unexpected UTF-8 BOM (decode using utf-8-sig)")],
    ),
    Case(
        "not UTF-8",
        lambda tmp: (tmp / "latin.json").write_bytes(b'{"description": "\xe9"}') and tmp / "latin.json",
        ["--check"],
        [e("cannot read: 'utf-8' codec can't decode byte 0xe9 in position 17: invalid continuation byte")],
    ),
    Case("scenario is a folder", lambda tmp: tmp, ["--check"], [e("cannot read: not a regular file")]),
    Case(
        "scenario is /dev/zero (never ends)",
        lambda tmp: Path("/dev/zero"),
        ["--check"],
        [e("cannot read: not a regular file")],
    ),
    Case("scenario is a FIFO (would block)", fifo, ["--check"], [e("cannot read: not a regular file")]),
    Case(
        "scenario of 17 MiB",
        sparse(17 * 2**20),
        ["--check"],
        [e("cannot read: 17825792 bytes; a scenario file is at most 16 MiB")],
    ),
    Case(
        "scenario below a file",
        lambda tmp: (tmp / "f").write_text("x") and tmp / "f" / "s.json",
        ["--check"],
        [e("cannot read: [Errno 20] Not a directory: '{tmp}/f/s.json'")],
    ),
    Case(
        "scenario path with a NUL byte",
        lambda tmp: Path("a\0b.json"),
        ["--check"],
        ["error: a\\x00b.json: cannot read: embedded null byte"],
    ),
    Case("NaN as the top level", "NaN", ["--check"], [e("expected an object, got a number")]),
    # -- time: counts that would hang, values that would overflow, time stamps that would repeat
    Case(
        "10^18 macro steps",
        changed(**{"time/stop": 1e15}),
        ["--check"],
        [e("time.stop: (stop - start) / step = 1e+18 macro steps; expected at most 10^9")],
    ),
    Case(
        "stop 1e308 in steps of 1e-300 (overflows)",
        changed(**{"time/stop": 1e308, "time/step": 1e-300}),
        ["--check"],
        [e("time.stop: (stop - start) / step = inf macro steps; expected at most 10^9")],
    ),
    Case(
        "stop - start overflows",
        changed(**{"time/start": -1e308, "time/stop": 1e308, "time/step": 1e300}),
        ["--check"],
        [e("time.stop: (stop - start) / step = inf macro steps; expected at most 10^9")],
    ),
    Case(
        "one step more than 10^9",
        changed(**{"time/stop": 1_000_000_001, "time/step": 1}),
        ["--check"],
        [e("time.stop: (stop - start) / step = 1000000001 macro steps; expected at most 10^9")],
    ),
    Case(
        "step below the time resolution at a large start",
        changed(**{"time/start": 1e6, "time/stop": 1e6 + 1e-9, "time/step": 1e-12}),
        ["--check"],
        [
            e(
                "time.step: 1e-12 s is below the time resolution at 1000000.000000001 s (float64 spacing 1.16e-10 s): "
                "the time stamps start + n * step would repeat; expected a step above 4.66e-10 s"
            )
        ],
    ),
    Case(
        "a microsecond step at Unix time",
        changed(**{"time/start": 1.7e9, "time/stop": 1.7e9 + 1e-4, "time/step": 1e-7}),
        ["--check"],
        [
            e(
                "time.step: 1e-07 s is below the time resolution at 1700000000.0001 s (float64 spacing 2.38e-07 s): "
                "the time stamps start + n * step would repeat; expected a step above 9.54e-07 s"
            )
        ],
    ),
    Case(
        "stop Infinity",
        base_text('"stop": 0.01', '"stop": Infinity'),
        ["--check"],
        [e("time.stop: expected a finite number, got a number inf")],
    ),
    Case(
        "stop 1e999 (inf)",
        base_text('"stop": 0.01', '"stop": 1e999'),
        ["--check"],
        [e("time.stop: expected a finite number, got a number inf")],
    ),
    Case(
        "step NaN",
        base_text('"step": 0.001', '"step": NaN'),
        ["--check"],
        [e("time.step: expected a finite number, got a number nan")],
    ),
    Case(
        "step 1e-400 (zero)",
        base_text('"step": 0.001', '"step": 1e-400'),
        ["--check"],
        [e("time.step: expected a positive step, got 0.0")],
    ),
    Case(
        "init_sweeps 10^9",
        changed(**{"algorithm/init_sweeps": 10**9}),
        ["--check"],
        [e("algorithm.init_sweeps: expected at most 1000 sweeps, got 1000000000")],
    ),
    Case(
        "init_sweeps 1001",
        changed(**{"algorithm/init_sweeps": 1001}),
        ["--check"],
        [e("algorithm.init_sweeps: expected at most 1000 sweeps, got 1001")],
    ),
    Case(
        "init_sweeps 1e9 (a float)",
        changed(**{"algorithm/init_sweeps": 1e9}),
        ["--check"],
        [e("algorithm.init_sweeps: expected an integer >= 1, got 1000000000.0")],
    ),
    Case(
        "event at 1e308",
        changed(events=[{"time": 1e308, "set": {"c.u": 1.0}}]),
        ["--check"],
        [e("events[0].time: 1e+308 s is outside the run [0.0, 0.01] s")],
    ),
    Case(
        "event at -1e308",
        changed(events=[{"time": -1e308, "set": {"c.u": 1.0}}]),
        ["--check"],
        [e("events[0].time: -1e+308 s is outside the run [0.0, 0.01] s")],
    ),
    Case(
        "step_multiple 10^20",
        changed(**{"components/g/step_multiple": 10**20}),
        ["--check"],
        [
            e(
                "components.g.step_multiple: the run's 10 steps are not a whole number of this component's steps of "
                "100000000000000000000"
            )
        ],
    ),
    Case(
        "algorithm order of 100001 names (quadratic before)",
        changed(**{"algorithm/order": ["c", "g"] + ["c"] * 100_000 + ["x"]}),
        ["--check"],
        [e("algorithm.order: unknown component(s) 'x'"), e("algorithm.order: component(s) listed more than once: 'c'")],
    ),
    Case(
        "components null with an algorithm order",
        changed(components=None, **{"algorithm/order": ["c", "g"]}),
        ["--check"],
        [
            e("components: expected an object, got null"),
            e("connections[0][0]: unknown component 'c' in 'c.ramp'; no component is defined"),
            e("connections[0][1]: unknown component 'g' in 'g.u'; no component is defined"),
            e("algorithm.order: unknown component(s) 'c', 'g'"),
            e("variants.A[\"g.k\"]: unknown component 'g' in 'g.k'; no component is defined"),
        ],
    ),
    # -- a parameter typo that would hang inside the step
    Case(
        "plant max_substep 1e-300",
        changed(**{"components/p": {"model": PLANT, "start": {"max_substep": 1e-300}}}),
        ["--check"],
        [
            e(
                "components.p.start.max_substep: p.max_substep: a communication step of 0.001 s in substeps of at most "
                "1e-300 s takes 1e+297 substeps; expected at most 10^5 (max_substep >= 1e-08 s)"
            )
        ],
    ),
    Case(
        "plant max_substep 5e-324",
        changed(**{"components/p": {"model": PLANT, "start": {"max_substep": 5e-324}}}),
        ["--check"],
        [
            e(
                "components.p.start.max_substep: p.max_substep: a communication step of 0.001 s in substeps of at most "
                "5e-324 s takes inf substeps; expected at most 10^5 (max_substep >= 1e-08 s)"
            )
        ],
    ),
    Case(
        "plant max_substep in a variant, for real",
        changed(**{"components/p": {"model": PLANT}, "variants/A/p.max_substep": 1e-12}),
        [],
        [
            e(
                'variants.A["p.max_substep"]: p.max_substep: a communication step of 0.001 s in substeps of at most '
                "1e-12 s takes 1e+09 substeps; expected at most 10^5 (max_substep >= 1e-08 s)"
            )
        ],
        run=True,
    ),
    Case(
        "plant with a 100 s communication step",
        changed(**{"components/p": {"model": PLANT}, "time": {"stop": 200.0, "step": 100.0}}),
        ["--check"],
        [
            e(
                "components.p: p.max_substep: a communication step of 100.0 s in substeps of at most 0.0005 s takes "
                "2e+05 substeps; expected at most 10^5 (max_substep >= 0.001 s)"
            )
        ],
    ),
    Case(
        "plant step_multiple makes the step too long",
        changed(**{"components/p": {"model": PLANT, "step_multiple": 10, "start": {"max_substep": 1e-9}}}),
        ["--check"],
        [
            e(
                "components.p.start.max_substep: p.max_substep: a communication step of 0.01 s in substeps of at most "
                "1e-09 s takes 1e+07 substeps; expected at most 10^5 (max_substep >= 1e-07 s)"
            )
        ],
    ),
    Case(
        "Hasan spindle with a 100 s step",
        changed(
            **{
                "components/k": {"model": CONTROLLER, "start": {"spindle": "hasan"}},
                "time": {"stop": 200.0, "step": 100.0},
            }
        ),
        ["--check"],
        [
            e(
                "components.k.start.spindle: k.spindle: the Hasan spindle integrates a communication step of 100.0 s "
                "in substeps of at most 0.0005 s, 2e+05 of them; expected at most 10^5 (a step of at most 50 s)"
            )
        ],
    ),
    Case(
        "Karman street with a vortex spacing of 1e-9 m (its image sum would never finish)",
        changed(**{"components/f": {"model": FLOWFIELD, "start": {"kind": "karman", "a": 1e-9}}}),
        ["--check"],
        [
            e(
                "components.f.start.a: f.a: a vortex spacing of 1e-09 m with a core radius of 0.05 m needs more than "
                "1000 "
                "image corrections per row; expected rc / a below about 200"
            )
        ],
    ),
    Case(
        "Karman street with a vortex spacing of 1e-300 m",
        changed(**{"components/f": {"model": FLOWFIELD, "start": {"kind": "karman", "a": 1e-300}}}),
        ["--check"],
        [
            e(
                "components.f.start.a: f.a: a vortex spacing of 1e-300 m with a core radius of 0.05 m needs more than "
                "1000 "
                "image corrections per row; expected rc / a below about 200"
            )
        ],
    ),
    # -- output folders (recording.output, --out) and the FMU folder (--fmu-dir)
    Case(
        "recording.output is a file",
        changed(**{"recording/output": "taken"}),
        ["--check"],
        [e("recording.output: taken is a file, not a folder")],
        setup=file_at("taken"),
    ),
    Case(
        "recording.output below a file",
        changed(**{"recording/output": "taken/out"}),
        ["--check"],
        [e("recording.output: taken/out cannot be created: {tmp}/taken is a file, not a folder")],
        setup=file_at("taken"),
    ),
    Case(
        "recording.output deep below a file",
        changed(**{"recording/output": "taken/a/b/c"}),
        ["--check"],
        [e("recording.output: taken/a/b/c cannot be created: {tmp}/taken is a file, not a folder")],
        setup=file_at("taken"),
    ),
    Case(
        "recording.output /dev/null",
        changed(**{"recording/output": "/dev/null"}),
        ["--check"],
        [e("recording.output: /dev/null is a character device, not a folder")],
    ),
    Case(
        "recording.output with a NUL byte",
        changed(**{"recording/output": "out\0put"}),
        ["--check"],
        [e("recording.output: expected a folder path, got a string with a NUL byte")],
    ),
    Case(
        "recording.output name too long",
        changed(**{"recording/output": LONG}),
        ["--check"],
        [e(f"recording.output: {LONG} is not a usable folder path: File name too long")],
    ),
    Case(
        "recording.output FIFO",
        changed(**{"recording/output": "pipe"}),
        ["--check"],
        [e("recording.output: pipe is a FIFO, not a folder")],
        setup=lambda tmp: os.mkfifo(tmp / "pipe"),
    ),
    Case(
        "--out /dev/null",
        BASE,
        ["--check", "--out", "/dev/null"],
        [e("--out: /dev/null is a character device, not a folder")],
    ),
    Case(
        "--out /dev/null, for real",
        BASE,
        ["--out", "/dev/null"],
        [e("--out: /dev/null is a character device, not a folder")],
        run=True,
    ),
    Case(
        "--out a file",
        BASE,
        ["--check", "--out", "taken"],
        [e("--out: taken is a file, not a folder")],
        setup=file_at("taken"),
    ),
    Case(
        "--out below a file, for real",
        BASE,
        ["--out", "taken/o"],
        [e("--out: taken/o cannot be created: {tmp}/taken is a file, not a folder")],
        setup=file_at("taken"),
        run=True,
    ),
    Case(
        "--out with a NUL byte",
        BASE,
        ["--check", "--out", "o\0ut"],
        [e("--out: 'o\\x00ut' has a NUL byte; expected a folder path")],
    ),
    Case(
        "--out name too long",
        BASE,
        ["--check", "--out", LONG],
        [e(f"--out: {LONG} is not a usable folder path: File name too long")],
    ),
    Case(
        "--out holds a folder where a CSV goes",
        BASE,
        ["--check", "--out", "o"],
        [e("--out: o/A.csv is not a file; the run writes A.csv there")],
        setup=folder_at("o/A.csv"),
    ),
    Case(
        "--out holds a folder where the summary goes",
        BASE,
        ["--check", "--out", "o"],
        [e("--out: o/summary.json is not a file; the run writes summary.json there")],
        setup=folder_at("o/summary.json"),
    ),
    Case(
        "--out holds a FIFO where a log goes (opening it would block)",
        BASE,
        ["--check", "--out", "o"],
        [e("--out: o/A.log is not a file; the run writes A.log there")],
        setup=lambda tmp: ((tmp / "o").mkdir(), os.mkfifo(tmp / "o" / "A.log")),
    ),
    Case(
        "--fmu-dir /dev/null, unused",
        BASE,
        ["--check", "--fmu-dir", "/dev/null"],
        [e("--fmu-dir: /dev/null is a character device, not a folder")],
    ),
    Case(
        "--fmu-dir /dev/null for our plant",
        changed(**{"components/p": {"fmu": "plant"}}),
        ["--check", "--fmu-dir", "/dev/null"],
        [e("--fmu-dir: /dev/null is a character device, not a folder")],
    ),
    Case(
        "--fmu-dir below a file for our plant",
        changed(**{"components/p": {"fmu": "plant"}}),
        ["--check", "--fmu-dir", "taken/fmus"],
        [e("--fmu-dir: taken/fmus cannot be created: {tmp}/taken is a file, not a folder")],
        setup=file_at("taken"),
    ),
    Case(
        "--fmu-dir with a NUL byte",
        changed(**{"components/p": {"fmu": "plant"}}),
        ["--check", "--fmu-dir", "f\0"],
        [e("--fmu-dir: 'f\\x00' has a NUL byte; expected a folder path")],
    ),
    # -- command-line options
    Case(
        "--stop 1e300",
        BASE,
        ["--check", "--stop", "1e300"],
        [e("--stop: (stop - start) / step = 1e+303 macro steps; expected at most 10^9")],
    ),
    Case(
        "--stop 1e300, for real",
        BASE,
        ["--stop", "1e300"],
        [e("--stop: (stop - start) / step = 1e+303 macro steps; expected at most 10^9")],
        run=True,
    ),
    Case(
        "--stop 1e308 (overflows)",
        BASE,
        ["--check", "--stop", "1e308"],
        [e("--stop: (stop - start) / step = inf macro steps; expected at most 10^9")],
    ),
    Case("--stop inf", BASE, ["--check", "--stop", "inf"], [e("--stop: expected a finite time [s], got inf")]),
    Case("--stop 1e999", BASE, ["--check", "--stop", "1e999"], [e("--stop: expected a finite time [s], got inf")]),
    Case("--stop nan", BASE, ["--check", "--stop", "nan"], [e("--stop: expected a finite time [s], got nan")]),
    Case(
        "--stop before the start",
        BASE,
        ["--check", "--stop", "-1"],
        [e("--stop: -1.0 s is not on the step grid start + n * 0.001 s after the start")],
    ),
    Case(
        "--stop not a number",
        BASE,
        ["--check", "--stop", "soon"],
        ["error: argument --stop: invalid float value: 'soon' (see python -m cosim.master --help)"],
    ),
    Case(
        "--algorithm unknown",
        BASE,
        ["--check", "--algorithm", "euler"],
        [
            "error: argument --algorithm: invalid choice: 'euler' (choose from 'jacobi', 'gauss-seidel') "
            "(see python -m cosim.master --help)"
        ],
    ),
    Case(
        "unknown option",
        BASE,
        ["--check", "--frobnicate"],
        ["error: unrecognized arguments: --frobnicate (see python -m cosim.master --help)"],
    ),
    Case(
        "--variant twice",
        BASE,
        ["--check", "--variant", "A", "--variant", "A"],
        [e("--variant: 'A' given more than once; each variant runs once")],
    ),
    Case(
        "--variant unknown", BASE, ["--check", "--variant", "B"], [e("--variant: no variant 'B'; the scenario has A")]
    ),
    Case(
        "--variant with a newline",
        BASE,
        ["--check", "--variant", "A\nerror: forged"],
        [e("--variant: no variant 'A\\nerror: forged'; the scenario has A")],
    ),
    # -- names and imports
    Case(
        "variant name of 150 characters",
        changed(variants={"v" * 150: {}}),
        ["--check"],
        [e(f"variants.{'v' * 150}: variant name of 150 characters; expected at most 100 (it names files)")],
    ),
    Case(
        "a newline in an FMU path stays on one line",
        changed(**{"components/g": {"fmu": "a\nerror: forged.fmu"}}),
        ["--check"],
        [e("components.g.fmu: FMU file not found: {tmp}/a\\nerror: forged.fmu")],
    ),
    Case(
        "a terminal escape in a key",
        base_text('"time": {', '"time": {"\\u001b[2J": 1, '),
        ["--check"],
        [e("time[\"\\u001b[2J\"]: unknown key '\\x1b[2J'; allowed: start, step, stop")],
    ),
    Case(
        "model names a function",
        changed(**{"components/g/model": "os:system"}),
        ["--check"],
        [
            e(
                "components.g.model: cannot import 'os:system': 'builtin_function_or_method' object has no attribute "
                "'Parameters'"
            )
        ],
    ),
    Case(
        "model module exits on import",
        changed(**{"components/g/model": "tests.fakes.exits_on_import:Gain"}),
        ["--check"],
        [
            e(
                "components.g.model: cannot import 'tests.fakes.exits_on_import:Gain': the module exited (SystemExit: "
                "3) on import"
            )
        ],
    ),
    Case(
        "fmu is a FIFO",
        changed(**{"components/g": {"fmu": "pipe.fmu"}}),
        ["--check"],
        [e("components.g.fmu: {tmp}/pipe.fmu is not a regular file")],
        setup=lambda tmp: os.mkfifo(tmp / "pipe.fmu"),
    ),
    Case(
        "fmu is a link to /dev/zero",
        changed(**{"components/g": {"fmu": "zero.fmu"}}),
        ["--check"],
        [e("components.g.fmu: {tmp}/zero.fmu is not a regular file")],
        setup=lambda tmp: (tmp / "zero.fmu").symlink_to("/dev/zero"),
    ),
    Case(
        "fmu path with a NUL byte",
        changed(**{"components/g": {"fmu": "g\0.fmu"}}),
        ["--check"],
        [e("components.g.fmu: '{tmp}/g\\x00.fmu' has a NUL byte; expected an .fmu path")],
    ),
    Case(
        "model with no module",
        changed(**{"components/g/model": ":Gain"}),
        ["--check"],
        [e("components.g.model: cannot import ':Gain': Empty module name")],
    ),
    Case(
        "model whose Parameters is not a dataclass",
        changed(**{"components/g/model": "tests.master.test_hostile:NotAModel"}),
        ["--check"],
        [
            e(
                "components.g.model: 'tests.master.test_hostile:NotAModel' is not a component model "
                "(fmus.common.component.Component): must be called with a dataclass type or instance"
            )
        ],
    ),
]


class Hang(Exception):
    pass


@contextlib.contextmanager
def time_limit(seconds: float):
    """Fail instead of hanging: SIGALRM raises in the main thread after ``seconds``."""

    def alarm(signum, frame):
        raise Hang(f"still running after {seconds} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def scenario_file(case: Case, tmp: Path) -> Path:
    if callable(case.scenario):
        return case.scenario(tmp)
    path = tmp / "case.json"
    path.write_text(case.scenario if isinstance(case.scenario, str) else json.dumps(case.scenario), encoding="utf-8")
    return path


def test_the_table_is_large_and_its_ids_unique():
    assert len(CASES) >= 60
    assert len({c.id for c in CASES}) == len(CASES)


def test_the_base_scenario_is_valid(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "case.json"
    path.write_text(json.dumps(BASE))
    assert main([str(path), "--check"]) == 0
    assert capsys.readouterr().err == f"{path}: valid\n"


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_hostile_input_gets_its_one_line_error(case: Case, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # relative output folders land here
    case.setup(tmp_path)
    path = scenario_file(case, tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    argv = [str(path)] + case.argv + (["--quiet", "--no-plots"] if case.run else [])
    t0 = time.monotonic()
    with time_limit(20):
        rc = main(argv)
    elapsed = time.monotonic() - t0
    err = capsys.readouterr().err
    expected = [line.format(scn=path, tmp=tmp_path) for line in case.expected]
    assert err.splitlines() == expected, f"{case.id}: got\n{err}"
    assert rc == 2, f"{case.id}: exit status {rc}"
    assert elapsed < 10, f"{case.id}: took {elapsed:.1f} s"
    after = sorted(p.name for p in tmp_path.iterdir())
    assert after == before, f"{case.id}: wrote {sorted(set(after) - set(before))}"


# -- the limits: just inside is valid (each is a limit on the input, not an approximation) --------------
@pytest.mark.parametrize(
    "data",
    [
        changed(**{"time/stop": MAX_STEPS, "time/step": 1}),
        changed(**{"algorithm/init_sweeps": 1000}),
        changed(variants={"v" * 100: {}}),
        changed(**{"components/p": {"model": PLANT, "start": {"max_substep": 1e-8}}}),  # exactly 10^5 substeps
        changed(**{"time/start": 1.7e9, "time/stop": 1.7e9 + 1e-3, "time/step": 1e-6}),
        base_text(
            '"variants": {', '"description": "' + "[" * 100 + '", "variants": {'
        ),  # brackets in a string: no nesting
        base_text('"g.k": 2.0', '"g.k": 2.0, "c.scale": 1' + "0" * 300),  # a JSON integer of 301 digits is a float64
    ],
    ids=[
        "10^9 steps",
        "1000 sweeps",
        "100-character variant",
        "10^5 substeps",
        "1 us steps at Unix time",
        "brackets in a string",
        "301-digit integer",
    ],
)
def test_just_inside_the_limits_is_valid(data, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "case.json"
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    validate(path, build=False)


def test_nesting_of_32_levels_passes_to_the_structure_pass(tmp_path):
    path = tmp_path / "case.json"
    for levels, expected in [
        (32, "description: expected a string, got a list"),
        (33, "line 1 column 245: nested more than 32 levels deep; expected at most 32"),
    ]:
        path.write_text(
            base_text('"variants": {', '"description": ' + "[" * (levels - 1) + "]" * (levels - 1) + ', "variants": {')
        )
        with pytest.raises(ScenarioError) as info:
            validate(path, build=False)
        assert info.value.lines() == [f"{path}: {expected}"]


def test_rejected_time_grid_really_repeats_and_the_accepted_one_does_not():
    # the oracle: the time stamps the master writes, t0 + n h in float64, for the two cases of the table
    n = np.arange(1001)
    rejected = 1e6 + n * 1e-12
    assert np.unique(rejected).size < n.size
    rejected = 1.7e9 + n * 1e-7
    assert np.unique(rejected).size < n.size
    accepted = 1.7e9 + n * 1e-6
    assert np.all(np.diff(accepted) > 0)


def test_the_plant_refuses_a_step_of_too_many_substeps_in_any_host():
    # another FMI host runs no scenario validation: the plant's own step refuses (an FMU error, not a hang)
    from fmus.plant.model import FishPlantModel

    model = FishPlantModel(FishPlantModel.Parameters(max_substep=1e-300))
    model.initialize(0.0, model.default_inputs())
    with (
        time_limit(5),
        pytest.raises(
            ValueError,
            match=r"^max_substep: a communication step of 0.001 s .* "
            r"expected at most 10\^5",
        ),
    ):
        model.step(0.0, 1e-3, model.default_inputs())


def test_a_write_failure_during_a_run_is_one_line_exit_1(tmp_path, monkeypatch, capsys):
    import errno

    from cosim.stepping.recorder import CsvRecorder

    def full(self, rows):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "o" / "A.csv"))

    path = tmp_path / "case.json"
    path.write_text(json.dumps(BASE))
    monkeypatch.setattr(CsvRecorder, "write", full)  # the disk fills after the checks passed
    assert main([str(path), "--out", str(tmp_path / "o"), "--quiet", "--no-plots"]) == 1
    assert (
        capsys.readouterr().err
        == f"error: cannot write {tmp_path / 'o' / 'A.csv'}: [Errno 28] No space left on device\n"
    )


# -- the importable API: data given in-process ------------------------------------------------------------
def _shared(depth: int) -> list:
    node: list = [0]
    for _ in range(depth):
        node = [node, node]  # 2^depth leaves if walked as a tree
    return node


@pytest.mark.parametrize(
    "data,expected",
    [
        ({1: 2}, "(top level): expected string keys, got a number key 1"),
        (
            dict(BASE, description={"x": {1, 2}}),
            "description.x: expected a JSON value (object, list, string, number, true/false, null), got set",
        ),
        (
            dict(BASE, description=_shared(40)),
            "description" + "[0]" * 31 + ": nested more than 32 levels deep; expected at most 32",
        ),
        (dict(BASE, description=[_shared(18)] * 20), "more than 10^6 values; expected at most that many"),
        (
            changed(**{"variants/A/g.k": 10**5000}),
            'variants.A["g.k"]: an integer of 5001 digits is beyond float64; '
            "expected a number of magnitude below 1.8e308",
        ),
    ],
)
def test_in_process_data_is_checked_without_recursion(data, expected, tmp_path):
    with time_limit(20), pytest.raises(ScenarioError) as info:
        run_scenario(tmp_path / "api.json", out=tmp_path / "o", data=data)
    assert info.value.lines() == [f"{tmp_path / 'api.json'}: {expected}"]
    assert not (tmp_path / "o").exists()


def test_a_list_that_contains_itself(tmp_path):
    loop: list = []
    loop.append(loop)
    with time_limit(5), pytest.raises(ScenarioError, match=r"description(\[0\]){31}: nested more than 32 levels deep"):
        validate(tmp_path / "api.json", build=False, data=dict(BASE, description=loop))


# -- real processes: exit status 2, one line, no traceback -------------------------------------------------
def _without_root_override() -> None:
    """In the child before exec: drop CAP_DAC_OVERRIDE and CAP_DAC_READ_SEARCH from the bounding set, so root
    is refused a folder without write permission as any user is (prctl PR_CAPBSET_DROP)."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (1, 2):
        if libc.prctl(24, cap, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")


def _cli(*args: str, cwd: Path = REPO, unprivileged: bool = False) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run(
        [sys.executable, "-m", "cosim.master", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=_without_root_override if unprivileged and os.geteuid() == 0 else None,
    )


@pytest.mark.parametrize(
    "content,argv,expected",
    [
        (
            "[" * 100_000,
            ["{scn}", "--check"],
            [e("line 1 column 33: nested more than 32 levels deep; expected at most 32")],
        ),
        (
            base_text('"stop": 0.01', '"stop": ' + "7" * 5000),
            ["{scn}", "--check"],
            [e("time.stop: an integer of 5000 digits is beyond float64; expected a number of magnitude below 1.8e308")],
        ),
        (
            json.dumps(changed(**{"time/stop": 1e308, "time/step": 1e-300})),
            ["{scn}"],
            [e("time.stop: (stop - start) / step = inf macro steps; expected at most 10^9")],
        ),
        (
            json.dumps(BASE),
            ["{scn}", "--stop", "1e300"],
            [e("--stop: (stop - start) / step = 1e+303 macro steps; expected at most 10^9")],
        ),
        (
            json.dumps(BASE),
            ["{scn}", "--fmu-dir", "/dev/null", "--out", "/dev/null"],
            [
                e("--out: /dev/null is a character device, not a folder"),
                e("--fmu-dir: /dev/null is a character device, not a folder"),
            ],
        ),
        (
            json.dumps(BASE),
            ["{scn}", "--stop", "soon"],
            ["error: argument --stop: invalid float value: 'soon' (see python -m cosim.master --help)"],
        ),
        (
            json.dumps(BASE),
            ["--check"],
            ["error: the following arguments are required: scenario (see python -m cosim.master --help)"],
        ),
    ],
    ids=["deep", "5000 digits", "overflow", "--stop 1e300", "/dev/null folders", "--stop soon", "no scenario"],
)
def test_subprocess_exit_2_without_traceback(content, argv, expected, tmp_path):
    path = tmp_path / "case.json"
    path.write_text(content)
    proc = _cli(*[a.format(scn=path) for a in argv], cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.splitlines() == [line.format(scn=path) for line in expected]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["case.json"]


def test_an_unwritable_output_folder(tmp_path):
    # a real folder without write permission; root, who may write anywhere, runs the CLI without that privilege
    locked = tmp_path / "locked"
    locked.mkdir()
    path = tmp_path / "case.json"
    path.write_text(json.dumps(changed(**{"recording/output": str(locked)})))
    locked.chmod(0o555)
    try:
        for out, where, reason in [
            (None, "recording.output", f"{locked} is not a writable folder"),
            (str(locked / "sub"), "--out", f"{locked / 'sub'} cannot be created: {locked} is not writable"),
        ]:
            for argv in (["--check"], ["--quiet", "--no-plots"]):
                proc = _cli(str(path), *argv, *(["--out", out] if out else []), cwd=tmp_path, unprivileged=True)
                assert proc.returncode == 2, proc.stderr
                assert proc.stderr == f"error: {path}: {where}: {reason}\n"
        assert list(locked.iterdir()) == []
    finally:
        locked.chmod(0o755)


@pytest.mark.fmu
def test_a_read_only_fmu_folder_is_fine_when_nothing_must_be_built(build_fmu, tmp_path):
    shared = tmp_path / "shared"
    empty = tmp_path / "empty"
    shared.mkdir()
    empty.mkdir()
    shutil.copy(build_fmu("plant"), shared)  # built from the current sources: not stale
    path = tmp_path / "case.json"
    path.write_text(json.dumps(changed(**{"components/p": {"fmu": "plant"}})))
    for folder in (shared, empty):
        folder.chmod(0o555)
    try:
        ok = _cli(str(path), "--check", "--fmu-dir", str(shared), cwd=tmp_path, unprivileged=True)
        assert (ok.returncode, ok.stderr) == (0, f"{path}: valid\n")
        bad = _cli(str(path), "--check", "--fmu-dir", str(empty), cwd=tmp_path, unprivileged=True)
        assert (bad.returncode, bad.stderr) == (2, f"error: {path}: --fmu-dir: {empty} is not a writable folder\n")
    finally:
        for folder in (shared, empty):
            folder.chmod(0o755)


def test_the_default_fmu_folder_is_checked_too(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("ROBOFISH_FMU_DIR", "/dev/null")  # fmus.build.default_out_dir
    path = tmp_path / "case.json"
    path.write_text(json.dumps(changed(**{"components/p": {"fmu": "plant"}, "recording/output": str(tmp_path / "o")})))
    assert main([str(path), "--check"]) == 2
    assert capsys.readouterr().err == f"error: {path}: the FMU folder: /dev/null is a character device, not a folder\n"


# -- size: a large scenario is checked in linear time, and messages stay short ----------------------------
def test_a_large_scenario_is_checked_in_linear_time_with_short_lines(tmp_path, capsys):
    # 10^4 components, variants and bad connections: checking each variant against each component, or
    # sorting every component name for each bad reference, would take hours
    n = 10_000
    doc = {
        "components": {f"g{i}": {"model": GAIN} for i in range(n)},
        "connections": [[f"x{i}.y", f"g{i}.u"] for i in range(n)],
        "time": {"stop": 0.01, "step": 0.001},
        "variants": {f"v{i}": {f"g{i}.k": 2e6 if i == 7 else 3.0} for i in range(n)},
        "recording": {"output": str(tmp_path / "o")},
    }
    path = tmp_path / "big.json"
    path.write_text(json.dumps(doc))
    with time_limit(120):
        assert main([str(path), "--check"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == n + 1
    assert err[0] == e(
        "connections[0][0]: unknown component 'x0' in 'x0.y'; components are g0, g1, g10, g100, "
        "g1000, g1001, g1002, g1003, g1004, g1005, ... (10000 in all)"
    ).format(scn=path)
    assert err[-1] == e('variants.v7["g7.k"]: g7.k: expected at most 1e6, got 2000000.0').format(scn=path)


@pytest.mark.parametrize(
    "fixed,other,listing",
    [
        (3, 12, "o0, o1, o2, o3, o4, o5, o6, o7, o8, o9 and 2 more"),
        (12, 3, "o0, o1, o2"),
        (1, 1, "o0"),
    ],
)
def test_the_variants_a_start_value_breaks_are_listed_up_to_ten(fixed, other, listing, tmp_path):
    # a start value fine in the variants that override the other parameter, wrong in the others
    doc = {
        "components": {"k": {"model": CONTROLLER, "start": {"v_cmd_min": 1.0, "v_cmd_max": 0.8}}},
        "connections": [],
        "time": {"stop": 0.01, "step": 0.001},
        "recording": {"output": str(tmp_path)},
        "variants": {**{f"fix{i}": {"k.v_cmd_max": 2.0} for i in range(fixed)}, **{f"o{i}": {} for i in range(other)}},
    }
    with pytest.raises(ScenarioError) as info:
        validate(tmp_path / "case.json", build=False, data=doc)
    variant = "variants" if other > 1 else "variant"
    assert info.value.lines() == [
        f"{tmp_path / 'case.json'}: components.k.start.v_cmd_max: k.v_cmd_max: expected more "
        f"than v_cmd_min = 1.0, got 0.8 (in {variant} {listing})"
    ]
