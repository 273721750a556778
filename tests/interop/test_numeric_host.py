"""Our exported archives in a host that applies only Real, Integer and Boolean start values (as OMSimulator does).

The host (:mod:`tests.interop.numeric_host`) drops every String and Enumeration value of an ``.ssv``. Every
switch of our FMUs (the controller's ``mode``, the flow field's ``kind``...) is an FMI Integer, so the host
runs the variant the archive names, and its run equals our master's Jacobi run of the same archive to the last
bit. A host that applied only the Real values would run the FMUs' default variant: the check below sees that.
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from cosim.interop import ssp
from cosim.simulation.master import run_scenario
from tests.interop import numeric_host

REPO = Path(__file__).resolve().parents[2]
STOP = 0.5  # [s] 500 steps of karman.json's 1 ms
MASTER = "{http://robofish-cosim.org/ssp/master}"

pytestmark = pytest.mark.fmu


@pytest.fixture(scope="module")
def archives(tmp_path_factory, fmu_dir):
    """karman.json's PM and VMM variants (the street: both the controller's mode and the flow's kind are set)."""
    out = tmp_path_factory.mktemp("numeric_host")
    return {
        variant: ssp.export(
            REPO / "karman.json", variant, out / f"karman_{variant}.ssp", fmu_dir=fmu_dir, stream=io.StringIO()
        )
        for variant in ("PM", "VMM")
    }


def _step(archive: Path) -> float:
    """The step of our annotation (what an OMSimulator user sets through its API: SSP 1.0 has none)."""
    with zipfile.ZipFile(archive) as z:
        ssd = ET.fromstring(z.read("SystemStructure.ssd"))
    (master,) = [el for el in ssd.iter() if el.tag.endswith("}Master")]
    return float(master.get("stepSize"))


def _master(archive: Path, out: Path) -> dict[str, np.ndarray]:
    outcome = run_scenario(archive, out=out, stop=STOP, algorithm="jacobi", quiet=True, plots=False, tables=True)
    assert outcome.ok, outcome.summary
    return next(iter(outcome.tables.values()))


@pytest.mark.parametrize("variant", ["PM", "VMM"])
def test_a_host_of_numeric_start_values_runs_the_archives_variant_bit_for_bit(variant, archives, tmp_path):
    archive = archives[variant]
    got, dropped, messages = numeric_host.run(archive, _step(archive), STOP)
    assert dropped == []  # the archive holds no value such a host would drop
    want = _master(archive, tmp_path / "master")
    columns = [c for c in want if c in got]
    assert len(columns) > 30 and "plant.speed" in columns and "controller.k1_rate" in columns
    for c in columns:
        np.testing.assert_array_equal(got[c], want[c], err_msg=c)
    # each FMU said once which variant it runs
    controller = [m for m in messages if m.startswith("controller: configuration:")]
    flow = [m for m in messages if m.startswith("flowfield: configuration:")]
    assert len(controller) == 1 and f"mode = {variant}," in controller[0], messages
    assert len(flow) == 1 and "kind = karman," in flow[0], messages


def test_a_host_that_dropped_the_switches_would_run_another_variant(archives, monkeypatch):
    """The check above can fail: without the Integer values (the switches) the PM archive runs VMM in a still
    field, and its speed differs."""
    archive = archives["PM"]
    got, _, _ = numeric_host.run(archive, _step(archive), STOP)
    monkeypatch.setattr(numeric_host, "NUMERIC", ("Real", "Boolean"))
    defaults, dropped, messages = numeric_host.run(archive, _step(archive), STOP)
    assert {"controller.mode", "flowfield.kind"} <= set(dropped)
    assert any("mode = VMM" in m for m in messages)
    assert np.max(np.abs(defaults["plant.speed"] - got["plant.speed"])) > 1e-3
