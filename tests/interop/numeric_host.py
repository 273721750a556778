"""A host of our own that runs an SSP archive as OMSimulator does with it: numeric start values only.

Written on fmpy's low-level API (``fmpy.fmi2.FMU2Slave``) and the standard's XML alone, independently of
``cosim``: it reads ``SystemStructure.ssd`` and the ``.ssv`` parameter sets it binds, applies every
``ssv:Real``, ``ssv:Integer`` and ``ssv:Boolean`` value and drops every other (``ssv:String``,
``ssv:Enumeration``), as OMSimulator does. SSP 1.0 carries no step size: the caller gives it, as an
OMSimulator user sets it through its API.

Initialization: every instance in initialization mode, then Jacobi sweeps (set every connected input from
the outputs read before, read every output) until no connected value changes, then exit initialization mode.
Stepping: fixed-step Jacobi, t = t0 + n h, every input set from the outputs at t, every instance stepped,
every output read.
"""

from __future__ import annotations

import ctypes
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    calloc,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    free,
)
from fmpy.logging import addLoggerProxy

SSD = "{http://ssp-standard.org/SSP1/SystemStructureDescription}"
SSV = "{http://ssp-standard.org/SSP1/SystemStructureParameterValues}"
NUMERIC = ("Real", "Integer", "Boolean")
MAX_SWEEPS = 20


def _parameters(pset: ET.Element) -> list[tuple[str, str, str]]:
    """``(name, type, value text)`` of every parameter of an ``ssv:ParameterSet``."""
    out = []
    for p in pset.iter(f"{SSV}Parameter"):
        (value,) = [c for c in p if c.tag.startswith(SSV) and c.tag != f"{SSV}Annotations"]
        out.append((p.get("name"), value.tag[len(SSV) :], value.get("value")))
    return out


def run(archive: Path, step: float, stop: float) -> tuple[dict[str, np.ndarray], list[str], list[str]]:
    """Run ``archive`` to ``stop`` [s] with macro step ``step`` [s].

    Returns
    -------
    columns : dict
        ``"time"`` and ``"component.output"`` for every Real output -> values at t0, t0 + h, ... [SI].
    dropped : list of str
        ``"component.parameter"`` of every start value it did not apply (not numeric).
    messages : list of str
        The FMUs' log messages, ``"<instance>: <text>"``.
    """
    folder = Path(tempfile.mkdtemp(prefix="numeric_host_"))
    with zipfile.ZipFile(archive) as z:
        z.extractall(folder)
    ssd = ET.parse(folder / "SystemStructure.ssd").getroot()
    system = ssd.find(f"{SSD}System")
    t0 = float(ssd.find(f"{SSD}DefaultExperiment").get("startTime", "0"))
    messages: list[str] = []
    dropped: list[str] = []
    units = {}
    for comp in system.iter(f"{SSD}Component"):
        name = comp.get("name")
        fmu = folder / comp.get("source")
        md = read_model_description(str(fmu), validate=False)
        slave = FMU2Slave(
            guid=md.guid,
            unzipDirectory=extract(str(fmu), str(folder / f"{name}.fmu.d")),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        starts = []
        for binding in comp.iter(f"{SSD}ParameterBinding"):
            inline = binding.find(f"{SSD}ParameterValues/{SSV}ParameterSet")
            pset = inline if inline is not None else ET.parse(folder / binding.get("source")).getroot()
            starts += _parameters(pset)
        units[name] = (slave, md, starts)
    connections = [
        (c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
        for c in system.iter(f"{SSD}Connection")
    ]

    def log(env, instance, status, category, text):  # fmpy's logger proxy formats the message
        messages.append(text.decode())

    outputs: dict[str, list] = {}
    vr: dict[str, dict[str, int]] = {}
    callbacks = []
    try:
        for name, (slave, md, starts) in units.items():
            vr[name] = {v.name: v.valueReference for v in md.modelVariables}
            types = {v.name: v.type for v in md.modelVariables}
            outputs[name] = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(log)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            addLoggerProxy(ctypes.byref(cb))
            callbacks.append(cb)
            slave.instantiate(callbacks=cb, loggingOn=True)
            slave.setupExperiment(startTime=t0)
            for var, kind, text in starts:
                if kind not in NUMERIC:
                    dropped.append(f"{name}.{var}")
                    continue
                if types[var] == "Real":  # the ssv type must be the variable's; OMSimulator checks it too
                    assert kind == "Real", (name, var, kind)
                    slave.setReal([vr[name][var]], [float(text)])
                elif types[var] in ("Integer", "Enumeration"):
                    assert kind == "Integer", (name, var, kind)
                    slave.setInteger([vr[name][var]], [int(text)])
                else:
                    assert kind == "Boolean" and types[var] == "Boolean", (name, var, kind)
                    slave.setBoolean([vr[name][var]], [text.strip() in ("true", "1")])
            slave.enterInitializationMode()

        def read_all() -> dict[tuple[str, str], float]:
            return {
                (name, v): x
                for name, (slave, _, _) in units.items()
                for v, x in zip(outputs[name], slave.getReal([vr[name][v] for v in outputs[name]]), strict=True)
            }

        def route(values: dict[tuple[str, str], float]) -> None:
            for sc, sv, dc, dv in connections:
                units[dc][0].setReal([vr[dc][dv]], [values[(sc, sv)]])

        y = read_all()
        for _ in range(MAX_SWEEPS):
            route(y)
            again = read_all()
            if again == y:
                break
            y = again
        else:
            raise RuntimeError(f"initialization did not settle in {MAX_SWEEPS} sweeps")
        for slave, _, _ in units.values():
            slave.exitInitializationMode()
        y = read_all()
        columns = ["time"] + [f"{c}.{v}" for c, v in y]
        rows = [[t0, *y.values()]]
        for k in range(round((stop - t0) / step)):
            route(y)  # every input from the outputs at t
            for slave, _, _ in units.values():
                slave.doStep(currentCommunicationPoint=t0 + k * step, communicationStepSize=step)
            y = read_all()
            rows.append([t0 + (k + 1) * step, *y.values()])
        for slave, _, _ in units.values():
            slave.terminate()
    finally:
        for slave, _, _ in units.values():
            try:
                slave.freeInstance()
            except Exception:  # noqa: BLE001 - not instantiated
                pass
    table = np.array(rows)
    return {c: table[:, j] for j, c in enumerate(columns)}, dropped, messages
