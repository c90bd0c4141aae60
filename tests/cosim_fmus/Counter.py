"""Test FMU: the master's discrete outputs, one of each kind: ``steps`` (Integer, the steps
made, 0 at the start) and ``odd`` (Boolean, whether ``steps`` is odd); ``sign`` (Real) is the
sign of its input ``u`` at the last step."""

from _structure import DeclaredSlave
from pythonfmu import Boolean, Fmi2Causality, Fmi2Variability, Integer, Real


class Counter(DeclaredSlave):
    """Counts its steps; no direct feedthrough."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.sign = 0.0
        self.steps = 0
        self.odd = False
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("sign", causality=Fmi2Causality.output))
        self.register_variable(Integer("steps", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("odd", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))

    def do_step(self, current_time, step_size):
        self.sign = float((self.u > 0) - (self.u < 0))
        self.steps += 1
        self.odd = self.steps % 2 == 1
        return True
