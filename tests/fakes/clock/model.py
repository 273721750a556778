"""A clock: t = its own time, u_held = the input held over its last step, n = steps taken, ramp = n metres,
t_last = the time its last step started at."""

from dataclasses import dataclass

import numpy as np

from fmus.common.component import Component, Port, parameter


@dataclass(frozen=True)
class ClockParameters:
    scale: float = parameter(1.0, "1", "Factor on the reported time.")
    nan_at: float = parameter(-1.0, "s", "Report a NaN output from this time on (negative: never).")

    def __post_init__(self):
        if not self.scale > 0:
            raise ValueError(f"scale: expected a positive number, got {self.scale}")


class ClockModel(Component):
    """Own time, the input held over the last step, and a step counter (test fake)."""

    Parameters = ClockParameters
    INPUTS = (Port("u", "m", "Any input; sampled at each step start."),)
    OUTPUTS = (
        Port("t", "s", "Own time (scaled)."),
        Port("u_held", "m", "Input held over the last step."),
        Port("n", "1", "Steps taken."),
        Port("h_last", "s", "Size of the last step."),
        Port("ramp", "m", "Steps taken times 1 m (a source for chains of gains)."),
        Port("t_last", "s", "Start time the last step was called with."),
    )

    def initialize(self, t0, u):
        self.t, self.u_held, self.n, self.h_last, self.t_last = t0, float(u[0]), 0, 0.0, t0

    def outputs(self, u):
        t = self.params.scale * self.t
        if 0 <= self.params.nan_at <= self.t:
            t = float("nan")
        return np.array([t, self.u_held, float(self.n), self.h_last, float(self.n), self.t_last])

    def step(self, t, h, u):
        self.t, self.u_held, self.h_last, self.t_last = t + h, float(u[0]), h, t
        self.n += 1
