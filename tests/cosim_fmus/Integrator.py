"""Test FMU: x(t + h) = x(t) + k h u(t), x(0) = x0; fails on a step at t >= fail_time.

A failing step raises (PythonFMU answers fmi2Fatal); a step at t >= discard_time is refused
(``do_step`` returns False: fmi2Discard, the last successful time the step's start). Its
initialisation fails (fmi2Fatal) when k is NaN. On a step at t >= interrupt_time it sends SIGINT
to its own process and goes on computing: the KeyboardInterrupt lands inside its own Python
code, as a Ctrl-C during a long step would.
"""

import os
import signal

from _structure import DeclaredSlave
from pythonfmu import Fmi2Causality, Fmi2Variability, Real


class Integrator(DeclaredSlave):
    """Explicit-Euler integrator, no direct feedthrough."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.k = 1.0
        self.x0 = 1.0
        self.fail_time = 1.0e30
        self.discard_time = 1.0e30
        self.interrupt_time = 1.0e30
        self.integral = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(
            Real("x", causality=Fmi2Causality.output, getter=lambda: self.x0 + self.integral)
        )
        for name in ("k", "x0", "fail_time", "discard_time", "interrupt_time"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable)
            )

    def exit_initialization_mode(self):
        if self.k != self.k:
            raise ValueError("k must be a number")

    def do_step(self, current_time, step_size):
        if current_time >= self.fail_time:
            self.log(f"refusing to step at t = {current_time}")
            raise RuntimeError("a failing step")
        if current_time >= self.discard_time:
            self.log(f"discarding the step from t = {current_time}")
            return False
        if current_time >= self.interrupt_time:
            os.kill(os.getpid(), signal.SIGINT)
            sum(range(100_000))  # the signal's handler runs here, inside the FMU
        self.integral += self.k * step_size * self.u
        return True
