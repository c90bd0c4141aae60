"""HexacopterPlant FMU: the rigid body of examples/vehicles/hexacopter.toml, one axis per
virtual control (altitude, roll, pitch, yaw), for the co-simulation example.

q'' = B diag(w(t)) u - weight per axis (unit inertias; the weight 3 units: hover at half thrust),
integrated by explicit Euler over each communication step with u held. y, the force the
command produced over the step, is what an ideal accelerometer and gyro give. Motor 2 keeps
``loss`` of its thrust from ``loss_time`` on. No output depends on u directly (u acts through
the step): every output declares ``depends_on=()``, so a Gauss-Seidel master can step this FMU
first and break every loop through it.
"""

from typing import NamedTuple

import numpy as np
from pythonfmu.default_experiment import DefaultExperiment

from pan_fmu.fmi.slave import BlockSlave, balance_module_references

#: B of examples/vehicles/hexacopter.toml (thrust, roll, pitch, yaw per rotor)
B = np.array([[1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
              [-1.0, 1.0, 0.5, -0.5, -0.5, 0.5],
              [0.0, 0.0, 0.8660254037844387, -0.8660254037844387, 0.8660254037844387,
               -0.8660254037844387],
              [-1.0, 1.0, -1.0, 1.0, 1.0, -1.0]])

balance_module_references(globals())


class Outputs(NamedTuple):
    """What the block gives the FMU's outputs, by name."""

    q: np.ndarray
    dq: np.ndarray
    y: np.ndarray


class Rotorcraft:
    """The plant's block: ``step(t, h, u) -> Outputs``; ``outputs`` before the first step."""

    def __init__(self, B, weight, loss_time, loss):
        self.B, self.weight, self.loss_time, self.loss = B, weight, loss_time, loss
        self.q, self.dq = np.zeros(4), np.zeros(4)
        self.outputs = Outputs(self.q.copy(), self.dq.copy(), np.zeros(4))

    def step(self, t, h, u):
        w = np.ones(self.B.shape[1])
        if t >= self.loss_time:
            w[1] = self.loss
        y = self.B @ (w * u)
        self.dq = self.dq + h * (y - self.weight)
        self.q = self.q + h * self.dq
        self.outputs = Outputs(self.q.copy(), self.dq.copy(), y)
        return self.outputs


class HexacopterPlant(BlockSlave):
    """The hexacopter's four axes as an FMU."""

    description = "Hexacopter rigid body, q'' = B diag(w) u - weight per axis"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=20.0, step_size=0.01)
    block_inputs = ("u",)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter("B", B, "1", "control matrix B (virtual control per rotor command)")
        self.parameter("weight", np.array([3.0, 0.0, 0.0, 0.0]), "1",
                       "weight per axis, in the units of the virtual controls")
        self.parameter("loss_time", 8.0, "s", "time from which motor 2 loses thrust")
        self.parameter("loss", 0.5, "1", "effectiveness of motor 2 from loss_time")
        self.input("u", (6,), "1", "rotor commands, fraction of full thrust")
        self.output("q", (4,), "1", "altitude, roll, pitch, yaw", depends_on=(),
                    continuous=True)
        self.output("dq", (4,), "1", "their rates", depends_on=(), continuous=True)
        self.output("y", (4,), "1", "virtual control the command produced over the step",
                    depends_on=())

    def make_block(self, p):
        return Rotorcraft(p["B"], p["weight"], p["loss_time"], p["loss"])
