"""A third-party-style pythonfmu FMU (none of our wrapper's checks): y = t, NaN once t reaches ``nan_at``."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class PlainNan(Fmi2Slave):
    """y = t at the end of each step [s]; NaN from ``nan_at`` on (negative: never)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.nan_at = -1.0
        self.y = 0.0
        self.register_variable(Real("nan_at", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        t1 = current_time + step_size
        self.y = float("nan") if 0 <= self.nan_at <= t1 + 1e-12 else t1
        return True
