"""y = gain * u * mode + count, if on; label and mode are echoed: one parameter of each FMI type."""

from dataclasses import dataclass, field

import numpy as np

from fmus.common.component import Component, Port, parameter

#: the Enumeration's items, as FMI numbers them (from 1)
MODES = ("single", "double", "triple")


@dataclass(frozen=True)
class SwitchParameters:
    gain: float = parameter(1.5, "1", "Real parameter.")
    count: int = parameter(2, "", "Integer parameter.")
    on: bool = parameter(True, "", "Boolean parameter.")
    label: str = parameter("abc", "", "String parameter.")
    # an Enumeration: an integer with declared items (metadata as fmus.common.slave3.enumeration_items reads it)
    mode: int = field(default=1, metadata={"description": "Enumeration parameter.", "unit": "", "items": MODES})

    def __post_init__(self):
        if not 1 <= self.mode <= len(MODES):
            raise ValueError(f"mode: expected 1..{len(MODES)}, got {self.mode}")


class SwitchModel(Component):
    """y = gain u mode + count when on, else 0; n_label is len(label) (test fake)."""

    Parameters = SwitchParameters
    INPUTS = (Port("u", "m", "Input."),)
    OUTPUTS = (Port("y", "m", "Output."), Port("n_label", "1", "Length of the label."))

    def initialize(self, t0, u):
        pass

    def outputs(self, u):
        p = self.params
        y = p.gain * u[0] * p.mode + p.count if p.on else 0.0
        return np.array([y, float(len(p.label))])

    def step(self, t, h, u):
        pass
