"""Test FMU: sampled gain, y(t + h) = g u(t): no direct feedthrough."""

from _structure import DeclaredSlave
from pythonfmu import Fmi2Causality, Fmi2Variability, Real


class Gain(DeclaredSlave):
    """Sampled gain: the output changes only in do_step."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.g = 1.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(
            Real("g", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable)
        )

    def do_step(self, current_time, step_size):
        self.y = self.g * self.u
        return True
