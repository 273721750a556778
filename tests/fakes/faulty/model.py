"""A component that fails on purpose, one way at a time (test fake for cosim.watchdog and the master).

Its output ``y`` is its own time; from the step that starts at ``at`` on, ``fault`` decides what happens:
``raise`` (an exception inside ``step``), ``nan`` or ``inf`` (a non-finite output), ``hang`` (a busy loop in
``step`` that never returns), ``sleep`` (``step`` takes ``seconds`` once, then goes on). ``hang_init`` loops
forever in initialization instead.
"""

import time
from dataclasses import dataclass

import numpy as np

from fmus.common.component import Component, Port, parameter

FAULTS = ("none", "raise", "nan", "inf", "hang", "sleep", "hang_init")


@dataclass(frozen=True)
class FaultyParameters:
    fault: str = parameter("none", "", f"What goes wrong: {', '.join(FAULTS)}.")
    at: float = parameter(0.0, "s", "Start time of the first step that goes wrong.")
    seconds: float = parameter(1.0, "s", "How long the 'sleep' step takes (wall time).")

    def __post_init__(self):
        if self.fault not in FAULTS:
            raise ValueError(f"fault: expected one of {', '.join(FAULTS)}, got {self.fault!r}")


class FaultyModel(Component):
    """Own time as output, and one deliberate fault (test fake)."""

    Parameters = FaultyParameters
    INPUTS = (Port("u", "m", "Any input (unused)."),)
    OUTPUTS = (Port("y", "s", "Own time; NaN or inf after a 'nan' or 'inf' fault."),)

    def initialize(self, t0, u):
        self.t, self.bad, self.slept = t0, None, False
        while self.params.fault == "hang_init":
            pass

    def outputs(self, u):
        return np.array([self.t if self.bad is None else self.bad])

    def step(self, t, h, u):
        fault = self.params.fault
        if t >= self.params.at - 0.5 * h:
            if fault == "raise":
                raise RuntimeError(f"deliberate failure at t = {t:g} s")
            if fault in ("nan", "inf"):
                self.bad = float(fault)
            while fault == "hang":
                pass
            if fault == "sleep" and not self.slept:
                self.slept = True
                time.sleep(self.params.seconds)
        self.t = t + h
