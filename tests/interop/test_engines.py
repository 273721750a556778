"""Our exported systems in libcosim and ECOS (cosim.engines) against our master's Jacobi run of the same scenario.

Both engines are fixed-step Jacobi masters; fed the same inputs they compute the same doubles as our master
under ``--algorithm jacobi``. Every recorded trace must agree to ``REL`` in the norm of :func:`rel_error`.
Each engine run is a subprocess (``python -m cosim.engines``): an engine may crash its process on an FMU error,
and pythonfmu keeps an FMU's modules imported for the life of a process, which must not leak between tests.

The shipped scenarios run their full 30 s, with the set-point change at 15 s applied by each engine's own API;
their metrics also agree with our master's Gauss-Seidel run within the step convergence of docs/master.md.
"""

from __future__ import annotations

import io
import json
import os
import re
import shlex
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cosim.analysis.metrics import compute_metrics
from cosim.inputs.scenario import scenario_document
from cosim.interop import engines, ssp
from cosim.simulation.master import run_scenario
from cosim.stepping.recorder import read_csv
from fmus.build import build_component

REPO = Path(__file__).resolve().parents[2]
REL = 1e-9
#: Absolute floor of the norm [in each column's unit]: far below any resolution that matters here, so a
#: column that is zero in the master's run must be zero (to 1e-21) in the engine's.
SCALE = 1e-12
SSD = "{http://ssp-standard.org/SSP1/SystemStructureDescription}"

pytestmark = [pytest.mark.fmu, pytest.mark.engines]


def rel_error(a: np.ndarray, b: np.ndarray) -> float:
    """``max |a - b| / max(max |b|, SCALE)`` over one column (``b`` is the master's)."""
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), SCALE))


def engine_csv(
    engine: str, archive: Path, out: Path, stop: float | None = None, step: float | None = None
) -> dict[str, np.ndarray]:
    """Run ``python -m cosim.engines ENGINE ARCHIVE`` in a subprocess and read its CSV."""
    args = [sys.executable, "-m", "cosim.engines", engine, str(archive), "-o", str(out)]
    if stop is not None:
        args += ["--stop", repr(stop)]
    if step is not None:
        args += ["--step", repr(step)]
    r = subprocess.run(args, cwd=REPO, capture_output=True, text=True, timeout=300)
    # what it printed and whether its CSV was written say whether a failure came during the run or at its exit
    written = f"{out} written" if Path(out).is_file() else f"no {out}"
    assert r.returncode == 0, (
        f"{engine} failed (exit {r.returncode}; {written}): {r.stderr.strip()[-1500:]} | stdout: {r.stdout[-500:]}"
    )
    assert r.stdout.startswith(f"{engine}: "), r.stdout
    return read_csv(out)


#: Our master's runs of a scenario, by (its text, variant, stop, algorithm): the engines' cases compare both engines
#: against the same run, computed once per worker (the cases of one scenario run on one worker: their xdist group).
_MASTER_RUNS: dict[tuple, Any] = {}


def _once(key: tuple, run):
    if key not in _MASTER_RUNS:
        _MASTER_RUNS[key] = run()
    return _MASTER_RUNS[key]


def master_jacobi(scenario: Path, variant: str | None, stop: float, out: Path, fmu_dir: Path) -> dict[str, np.ndarray]:
    key = (Path(scenario).read_text(), variant, stop, "jacobi", str(fmu_dir))
    return _once(key, lambda: _master_jacobi(scenario, variant, stop, out, fmu_dir))


def _master_jacobi(scenario: Path, variant: str | None, stop: float, out: Path, fmu_dir: Path) -> dict[str, np.ndarray]:
    outcome = run_scenario(
        scenario,
        out=out,
        variants=[variant] if variant else None,
        stop=stop,
        algorithm="jacobi",
        quiet=True,
        plots=False,
        fmu_dir=fmu_dir,
        tables=True,
    )
    assert outcome.ok, outcome.summary
    return next(iter(outcome.tables.values()))


def rows_differ_by_reread(archive: Path) -> set[str]:
    """Outputs that ECOS shows computed from the *next* step's inputs: no connection carries them (so there
    is no copy of the value read right after the step) and they depend directly on a connected input, per
    the FMUs' ``ModelStructure/Outputs`` (read here from the XML, independently of cosim.engines; an
    ``Unknown`` without ``dependencies`` depends on every input)."""
    with zipfile.ZipFile(archive) as z:
        ssd = ET.fromstring(z.read("SystemStructure.ssd"))
        connections = [
            (c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
            for c in ssd.iter(f"{SSD}Connection")
        ]
        carried = {(sc, sv) for sc, sv, _, _ in connections}
        driven = {(dc, dv) for _, _, dc, dv in connections}
        out = set()
        for comp in ssd.iter(f"{SSD}Component"):
            name = comp.get("name")
            with zipfile.ZipFile(io.BytesIO(z.read(comp.get("source")))) as fmu:
                md = ET.fromstring(fmu.read("modelDescription.xml"))
            variables = md.find("ModelVariables").findall("ScalarVariable")
            inputs = [v.get("name") for v in variables if v.get("causality") == "input"]
            for u in md.find("ModelStructure").find("Outputs").findall("Unknown"):
                var = variables[int(u.get("index")) - 1].get("name")
                deps = u.get("dependencies")
                deps = inputs if deps is None else [variables[int(i) - 1].get("name") for i in deps.split()]
                if (name, var) not in carried and any((name, d) in driven for d in deps):
                    out.add(f"{name}.{var}")
    return out


def assert_agree(got: dict, want: dict, what: str, skip: set[str] = frozenset()) -> None:
    assert list(got) == list(want), f"{what}: columns differ: {set(got) ^ set(want)}"
    np.testing.assert_array_equal(got["time"], want["time"], err_msg=f"{what}: time column")
    bad = {c: rel_error(got[c], want[c]) for c in want if c != "time" and c not in skip}
    bad = {c: e for c, e in bad.items() if not e <= REL}
    assert not bad, f"{what}: traces differ from the master's Jacobi run (relative error > {REL}): {bad}"


# -- fixtures -------------------------------------------------------------------------------------------
def _variant_scenario(src: Path, tmp: Path, changes: dict) -> Path:
    """A copy of the scenario ``src`` (its base scenarios merged in) with top-level keys updated (``time``
    merged, others replaced)."""
    data = scenario_document(src)
    for key, value in changes.items():
        data[key] = {**data[key], **value} if key == "time" else value
    out = tmp / src.name
    out.write_text(json.dumps(data))
    return out


@pytest.fixture(scope="module")
def exported(tmp_path_factory, fmu_dir, build_fmu):
    """``exported(scenario, variant, changes={})`` -> (scenario file, .ssp archive), cached."""
    for c in ("plant", "controller", "flowfield"):
        build_fmu(c)
    cache: dict = {}

    def _export(scenario: str, variant: str, changes: dict | None = None) -> tuple[Path, Path]:
        key = (scenario, variant, json.dumps(changes, sort_keys=True))
        if key not in cache:
            tmp = tmp_path_factory.mktemp(f"{Path(scenario).stem}_{variant}")
            scn = _variant_scenario(REPO / scenario, tmp, changes or {})
            cache[key] = (
                scn,
                ssp.export(
                    scn, variant, tmp / f"{Path(scenario).stem}_{variant}.ssp", fmu_dir=fmu_dir, stream=io.StringIO()
                ),
            )
        return cache[key]

    return _export


# -- the fish system ------------------------------------------------------------------------------------
#: scenario, variant, changes to the scenario, stop [s]: the shipped scenarios at full length (the set point
#: changes at 15 s), and a 0.1 ms case with the change inside a short span.
#: The whole 30 s runs are closed-loop simulations of several seconds (marked slow, as the suite's others are);
#: the 0.1 ms case with its event stays in the quick suite.
def _whole(name: str) -> list:
    """A whole-length case: slow, and its two engines on one worker (its master runs are shared, :func:`_once`)."""
    return [pytest.mark.slow, pytest.mark.xdist_group(f"engines-{name}")]


CASES = [
    pytest.param("steady.json", "PM", {}, 30.0, marks=_whole("steady-30s")),
    pytest.param("karman.json", "VMM", {}, 30.0, marks=_whole("karman-30s")),
    ("steady.json", "PM", {"time": {"step": 1e-4}, "events": [{"time": 0.1, "set": {"controller.v_ref": 0.5}}]}, 0.2),
    # the reactive plant with the head free in the street (the water's accelerations, course keeping): 1 s
    ("karman_reactive.json", "VMM", {}, 1.0),
    # steady_reactive.json at full length, as the shipped ones, at 5 ms (it ships 0.125 ms, 240 000 steps: the
    # engines' agreement does not need them). karman_reactive.json stays at 1 s: over 15 s the
    # free fish's path through the street amplifies the engines' rounding (libcosim's traces 9 % off the master's
    # Jacobi run by then, ECOS's 4e-8; docs/plant.md: the street is not step-converged either)
    pytest.param("steady_reactive.json", "PM", {"time": {"step": 5e-3}}, 30.0, marks=_whole("steady_reactive-30s")),
]


@pytest.mark.parametrize("engine", engines.ENGINES)
@pytest.mark.parametrize(
    "scenario, variant, changes, stop",
    CASES,
    ids=[
        "steady-PM-30s",
        "karman-VMM-30s",
        "steady-PM-0.1ms-event",
        "karman_reactive-VMM-1s",
        "steady_reactive-PM-30s",
    ],
)
def test_fish_system_agrees_with_master_jacobi(engine, scenario, variant, changes, stop, exported, fmu_dir, tmp_path):
    scn, archive = exported(scenario, variant, changes)
    want = master_jacobi(scn, variant, stop, tmp_path / "master", fmu_dir)
    got = engine_csv(engine, archive, tmp_path / f"{engine}.csv", stop=stop)
    # ECOS may differ only where its re-read can show (the FMUs declare a superset of their true dependencies)
    skip = rows_differ_by_reread(archive) if engine == "ecos" else set()
    # the traces that matter must move, or agreeing says little: speed, joint angles, the controller's commands
    commands = [
        f"{sc}.{sv}"
        for sc, sv, dc, _ in engines.read_system(archive).connections
        if sc == "controller" and dc == "plant"
    ]
    assert commands, "no controller -> plant connection in the exported system"
    for name in ["plant.speed", "plant.theta10", "plant.theta21"] + commands:
        assert name not in skip, f"{name} is not compared in {engine}"
    # every trace that moves in the master's run is compared (PM's stiffness is constant, its rate zero)
    moving = [n for n in ["plant.speed", "plant.theta10", "plant.theta21"] + commands if np.ptp(want[n]) > 1e-5]
    assert {
        "plant.speed",
        "plant.theta10",
        "plant.theta21",
        "controller.theta10_rest",
        "controller.theta21_rest_jerk",
    } <= set(moving), moving
    assert np.ptp(want["plant.torque1"]) > 1.0 and np.ptp(want["plant.torque2"]) > 1.0
    for ev in changes.get("events", []):  # the set point changes in the row at the event's time
        ((ref, value),) = ev["set"].items()
        k = round(ev["time"] / changes["time"]["step"])
        assert got[ref][k - 1] != value and got[ref][k] == value, ref
    if stop >= 30.0:
        # the shipped scenarios' set point changes at 15 s. Both engines read outputs only after a step, so an
        # output that feeds through from the set point (VMM's stiffness: Kv (v* - v)) shows the change one step
        # later than in our master, which reads the outputs an event touched (docs/interop.md). The traces are
        # compared up to the event, the metrics over the whole run.
        t_event = min(ev["time"] for ev in json.loads(scn.read_text())["events"])
        full = got
        keep = want["time"] < t_event
        got, want = ({c: v[keep] for c, v in tab.items()} for tab in (got, want))
        assert want["time"][-1] >= 5.0
    assert_agree(got, want, f"{engine}, {scenario} {variant}", skip)
    if stop >= 30.0:
        assert_metrics_agree_with_gauss_seidel(
            full, scn, variant, tmp_path / "gs", fmu_dir, f"{engine}, {scenario}", STEP_CONVERGENCE[scenario]
        )


#: The engines' metrics (Jacobi) against our master's Gauss-Seidel run at the same step: at most the sum of the
#: two algorithms' largest deviations from the 0.1 ms reference at the shipped step (docs/step_convergence.md),
#: since |J - GS| <= |J - ref| + |GS - ref|. karman.json runs VMM here: its re-measured deviations since the
#: spindle normalisation (1.09 % GS, 0.68 % Jacobi, on the tail-torque amplitude).
#: steady_reactive.json PM: its deviations at 5 ms (4.43 % GS, 6.54 % Jacobi, on the joint-torque amplitudes;
#: docs/step_convergence.md).
STEP_CONVERGENCE = {
    "steady.json": 0.0022 + 0.0032,
    "karman.json": 0.0109 + 0.0068,
    "steady_reactive.json": 0.0443 + 0.0654,
}
METRICS = (
    "mean_speed",
    "efficiency_printed",
    "efficiency_positive",
    "phase_lag_joint1_deg",
    "M1_amplitude",
    "M2_amplitude",
)


def assert_metrics_agree_with_gauss_seidel(
    got: dict, scenario: Path, variant: str, out: Path, fmu_dir: Path, what: str, tolerance: float
) -> None:
    def gauss_seidel():
        outcome = run_scenario(scenario, out=out, variants=[variant], quiet=True, plots=False, fmu_dir=fmu_dir)
        assert outcome.ok, outcome.summary
        return outcome.summary

    summary = _once((Path(scenario).read_text(), variant, None, "gauss-seidel", str(fmu_dir)), gauss_seidel)
    reference = summary["variants"][variant]["metrics"]["segments"]
    segments = [{k: seg[k] for k in ("start", "stop", "v_ref")} for seg in summary["segments"]]
    mine = compute_metrics(got, segments)["segments"]
    assert len(mine) == len(reference) == 2
    for i, (a, b) in enumerate(zip(mine, reference, strict=False)):
        for key in METRICS:
            assert abs(a[key] - b[key]) <= tolerance * abs(b[key]), (what, i, key, a[key], b[key])


# -- a chain of fakes: events, input columns, initial values --------------------------------------------
def _chain(tmp: Path, fmu_dir: Path, gain_fmu: Path, gain_start: dict) -> tuple[Path, Path]:
    """clock.u_held -> gain.u, clock.u set at the start and by events at 0.3 s and 0.6 s; exported as .ssp."""
    clock = build_component(
        REPO / "tests" / "fakes" / "clock", "Clock", fmu_dir / "fakes", package="robofish_fake_clock"
    )
    scn = tmp / "chain.json"
    scn.write_text(
        json.dumps(
            {
                "components": {
                    "clock": {"fmu": str(clock), "start": {"u": 3.0}},
                    "gain": {"fmu": str(gain_fmu), "start": {"k": 2.0, **gain_start}},
                },
                "connections": [["clock.u_held", "gain.u"]],
                "time": {"start": 0.0, "stop": 0.6, "step": 0.1},
                "algorithm": {"kind": "jacobi"},
                "events": [{"time": 0.3, "set": {"clock.u": 7.0}}, {"time": 0.6, "set": {"clock.u": 9.0}}],
                "recording": {"variables": ["all outputs", "clock.u"]},
            }
        )
    )
    return scn, ssp.export(scn, None, tmp / "chain.ssp", fmu_dir=fmu_dir, stream=io.StringIO())


@pytest.fixture(scope="module")
def fake_chain(tmp_path_factory, fmu_dir, gain_fmu):
    return _chain(tmp_path_factory.mktemp("fake_chain"), fmu_dir, gain_fmu, {})


@pytest.fixture(scope="module")
def failing_chain(tmp_path_factory, fmu_dir, gain_fmu):
    """The chain with a gain whose step from 0.3 s fails (``fail_at``)."""
    return _chain(tmp_path_factory.mktemp("failing_chain"), fmu_dir, gain_fmu, {"fail_at": 0.3})


@pytest.mark.parametrize("engine", engines.ENGINES)
def test_fake_chain_events_and_initial_values_agree(engine, fake_chain, fmu_dir, tmp_path):
    scn, archive = fake_chain
    want = master_jacobi(scn, None, 0.6, tmp_path / "master", fmu_dir)
    got = engine_csv(engine, archive, tmp_path / f"{engine}.csv")
    # oracles independent of any master: the event at 0.3 s shows in the row at 0.3 s, the step from 0.3 s
    # holds the new input, and gain.u starts from the clock's initial output (3 m, not its own start 0)
    np.testing.assert_array_equal(got["clock.u"], [3, 3, 3, 7, 7, 7, 9])
    np.testing.assert_array_equal(got["clock.u_held"], [3, 3, 3, 3, 7, 7, 7])
    np.testing.assert_array_equal(got["gain.n"], np.arange(7))
    skip = rows_differ_by_reread(archive) if engine == "ecos" else set()
    if engine == "ecos":
        assert "gain.y" in skip, skip
        np.testing.assert_array_equal(got["gain.y"], 2 * got["clock.u_held"])  # re-read with the routed input
    if engine == "libcosim":
        # libcosim samples its t0 row after the initial values of connections reached the inputs, as our
        # master does: 6 = k * the clock's initial 3 m (outputs read in initialization mode follow the inputs
        # set then; before they did, libcosim showed k * gain.u's start 0 there)
        assert got["gain.y"][0] == want["gain.y"][0] == 6.0
    # the clock's own time comes from libcosim's integer-nanosecond clock: equal to ~1e-16 relative
    assert_agree(got, want, f"{engine}, fake chain", skip)


@pytest.mark.slow
def test_libcosim_keeps_every_step_beyond_its_default_buffer(fake_chain, tmp_path):
    # libcosim's time-series observer keeps the last 10000 samples unless given room for more
    _, archive = fake_chain
    n = 10_050
    got = engine_csv("libcosim", archive, tmp_path / "long.csv", stop=n * 1e-4, step=1e-4)
    np.testing.assert_array_equal(got["clock.n"], np.arange(n + 1))
    np.testing.assert_array_equal(got["time"], np.arange(n + 1) * 1e-4)


# -- errors -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("engine", engines.ENGINES)
def test_bad_input_is_one_line_and_exit_2(engine, exported, tmp_path):
    _, archive = exported("steady.json", "PM")
    not_zip = tmp_path / "x.ssp"
    not_zip.write_text("hello")
    for args, needle in (
        ([str(tmp_path / "missing.ssp")], "not found"),
        ([str(not_zip)], "not a zip"),
        ([str(archive), "--stop", "0.0105"], "not on the step grid"),
    ):
        r = subprocess.run(
            [sys.executable, "-m", "cosim.engines", engine, *args, "-o", str(tmp_path / "o.csv")],
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 2, (args, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"error: {engine}: ") and needle in lines[0], r.stderr


def test_libcosim_failure_names_the_component(failing_chain, tmp_path):
    _, archive = failing_chain
    r = subprocess.run(
        [sys.executable, "-m", "cosim.engines", "libcosim", str(archive), "-o", str(tmp_path / "o.csv")],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 1, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        "error: libcosim: component 'gain' at t = 0.3 s: gain: Step not complete; FMU said: gain: "
    ), r.stderr
    assert lines[0].endswith("deliberate failure"), r.stderr
    assert "deliberate failure" in r.stdout, "libcosim's own log (stdout) is passed on"


def test_ecos_failure_names_the_component(failing_chain, tmp_path):
    _, archive = failing_chain
    r = subprocess.run(
        [sys.executable, "-m", "cosim.engines", "ecos", str(archive), "-o", str(tmp_path / "o.csv")],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 1, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ecos: component 'gain' at t = 0.4 s: non-finite gain.y"), (
        r.stderr
    )


# -- ten simulations in one process ---------------------------------------------------------------------
TEN_RUNS = textwrap.dedent("""
    import sys
    import numpy as np
    from cosim.interop import engines
    engine, archive = sys.argv[1], sys.argv[2]
    first = None
    for i in range(10):
        try:
            rows = engines.run(engine, archive, stop=1.0).rows
        except engines.EngineError as exc:
            sys.exit(f"run {i + 1}: {exc}")
        if first is None:
            first = rows
        elif not np.array_equal(rows, first):
            sys.exit(f"run {i + 1} differs from run 1")
    print("ten runs agree")
""")


@pytest.mark.slow
@pytest.mark.parametrize("engine", engines.ENGINES)
def test_ten_simulations_in_one_process(engine, exported):
    # each engine extracts the FMUs into a fresh folder per run and deletes it afterwards, while pythonfmu keeps
    # the FMU's modules imported: the controller must find its data through the instance's resource location
    _, archive = exported("steady.json", "PM")
    r = subprocess.run(
        [sys.executable, "-c", TEN_RUNS, engine, str(archive)], cwd=REPO, capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0 and "ten runs agree" in r.stdout, r.stderr.strip().splitlines()[-3:]


@pytest.mark.slow
def test_ten_master_runs_in_one_process(exported, fmu_dir, tmp_path):
    _, archive = exported("steady.json", "PM")
    code = textwrap.dedent("""
        import sys
        import numpy as np
        from cosim.simulation.master import run_scenario
        first = None
        for i in range(10):
            o = run_scenario(sys.argv[1], out=sys.argv[2], stop=1.0, algorithm="jacobi", quiet=True, plots=False,
                             tables=True)
            if not o.ok:
                sys.exit(f"run {i + 1}: {o.summary}")
            t = next(iter(o.tables.values()))
            rows = np.array([t[c] for c in t])
            if first is None:
                first = rows
            elif not np.array_equal(rows, first):
                sys.exit(f"run {i + 1} differs from run 1")
        print("ten runs agree")
    """)
    r = subprocess.run(
        [sys.executable, "-c", code, str(archive), str(tmp_path)], cwd=REPO, capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0 and "ten runs agree" in r.stdout, r.stderr.strip().splitlines()[-3:]


# -- the commands of docs/interop.md ----------------------------------------------------------------------
def test_interop_doc_commands_run(tmp_path, fmu_dir, build_fmu):
    doc = (REPO / "docs" / "interop.md").read_text()
    commands = [
        line.strip()
        for block in re.findall(r"```console\n(.*?)```", doc, flags=re.S)
        for line in block.splitlines()
        if line.strip()
    ]
    assert any("cosim.ssp export" in c for c in commands) and {"libcosim", "ecos"} <= {
        shlex.split(c)[3] for c in commands if "cosim.engines" in c
    }
    for scenario in ("steady.json", "karman.json"):
        (tmp_path / scenario).write_text((REPO / scenario).read_text())
    build_fmu("plant"), build_fmu("controller"), build_fmu("flowfield")
    env = {**os.environ, "ROBOFISH_FMU_DIR": str(fmu_dir), "PYTHONPATH": str(REPO)}
    for command in commands:
        argv = [sys.executable if a == "python" else a for a in shlex.split(command)]
        r = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, f"{command}: {r.stderr[-2000:]}"
        if "-o" in argv:
            out = tmp_path / argv[argv.index("-o") + 1]
            assert out.is_file(), command
            if out.suffix == ".csv":
                # the archive's default experiment at the scenario's step, with the row at t0
                grid = json.loads((REPO / "steady.json").read_text())["time"]
                assert len(read_csv(out)["time"]) == round(grid["stop"] / grid["step"]) + 1, command
