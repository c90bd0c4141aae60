"""HexacopterController FMU: a PD controller per axis of the hexacopter, for the co-simulation
example: v = weight + kp (r - q) - kd dq, the reference r a step of altitude at 1 s, a slow
roll oscillation and a yaw step at 4 s. v depends on q and dq directly (``depends_on``): a
Gauss-Seidel master steps the plant before this FMU.
"""

from typing import NamedTuple

import numpy as np
from pythonfmu.default_experiment import DefaultExperiment

from pan_fmu.fmi.slave import BlockSlave, balance_module_references

balance_module_references(globals())


class Outputs(NamedTuple):
    """What the block gives the FMU's outputs, by name."""

    v: np.ndarray


class PD:
    """The controller's block: ``step(t, h, q, dq) -> Outputs``."""

    def __init__(self, weight, kp, kd):
        self.weight, self.kp, self.kd = weight, kp, kd
        self.outputs = Outputs(weight.copy())

    def step(self, t, h, q, dq):
        t = t + h  # the demand for the step after this one, from the state at its start
        r = np.array([1.0 if t >= 1.0 else 0.0, 0.1 * np.sin(0.5 * t), 0.0,
                      0.2 if t >= 4.0 else 0.0])
        self.outputs = Outputs(self.weight + self.kp * (r - q) - self.kd * dq)
        return self.outputs


class HexacopterController(BlockSlave):
    """PD control of the hexacopter's four axes."""

    description = "PD controller of the hexacopter's altitude, roll, pitch and yaw"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=20.0, step_size=0.01)
    block_inputs = ("q", "dq")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter("weight", np.array([3.0, 0.0, 0.0, 0.0]), "1", "weight per axis")
        self.parameter("kp", 4.0, "1/s2", "proportional gain")
        self.parameter("kd", 4.0, "1/s", "derivative gain")
        self.input("q", (4,), "1", "altitude, roll, pitch, yaw")
        self.input("dq", (4,), "1", "their rates")
        self.output("v", (4,), "1", "demanded virtual control", depends_on=("q", "dq"))

    def make_block(self, p):
        return PD(p["weight"], p["kp"], p["kd"])
