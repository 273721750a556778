"""A static gain with a step counter: y = k * u, n = number of steps taken."""

from dataclasses import dataclass

import numpy as np

from fmus.common.component import Component, Port, parameter


@dataclass(frozen=True)
class GainParameters:
    k: float = parameter(2.0, "1", "Gain.")
    label: str = parameter("gain", "", "A string parameter.")
    fail_at: float = parameter(-1.0, "s", "Raise inside step at this time (negative: never).")

    def __post_init__(self):
        if self.k > 1e6:
            raise ValueError(f"k: expected at most 1e6, got {self.k}")


class GainModel(Component):
    """Static gain y = k u with a step counter (test fake)."""

    Parameters = GainParameters
    INPUTS = (Port("u", "m", "Input."),)
    OUTPUTS = (Port("y", "m", "Gain times input."), Port("n", "1", "Steps taken."))

    def initialize(self, t0, u):
        self.n = 0

    def outputs(self, u):
        return np.array([self.params.k * u[0], float(self.n)])

    def step(self, t, h, u):
        if 0 <= self.params.fail_at <= t:
            raise RuntimeError("deliberate failure")
        self.n += 1
