"""Test FMU: direct feedthrough gain, y = g u at every instant (declared in ModelStructure)."""

from _structure import DeclaredSlave
from pythonfmu import Fmi2Causality, Fmi2Variability, Real


class Feedthrough(DeclaredSlave):
    """Static gain whose output is computed from the input when it is read."""

    FEEDTHROUGH = {"y": ("u",)}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.g = 1.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(
            Real("y", causality=Fmi2Causality.output, getter=lambda: self.g * self.u)
        )
        self.register_variable(
            Real("g", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable)
        )

    def do_step(self, current_time, step_size):
        return True
