"""Test FMU: sources and sampled copies of every FMI 2.0 type.

Each step from t over h sets the outputs from the inputs as they were at t (no direct
feedthrough): ``x_copy = x_in``, ``n_copy = n_in``, ``flag_copy = flag_in``,
``text_copy = text_in``, ``mode_copy = mode_in``; and the sources ``x = gain (t + h)``,
``n`` the steps made, ``flag`` whether ``n`` is odd, ``text = "step <n>"``,
``mode = 1 + n mod 3`` (an Enumeration: off, on, fault). ``x*`` are in metres. Before the first
step the copies hold the inputs' values at the end of initialisation and the sources those of
t = 0.
"""

from _structure import DeclaredSlave
from pythonfmu import Boolean, Fmi2Causality, Fmi2Variability, Integer, Real, String

MODES = (("off", 1), ("on", 2), ("fault", 3))


class Signals(DeclaredSlave):
    """Every FMI 2.0 type in and out."""

    UNITS = {"x_in": "m", "x": "m", "x_copy": "m"}
    UNIT_DEFINITIONS = {"m": {"m": "1"}}
    ENUMERATIONS = {"mode_in": "Mode", "mode": "Mode", "mode_copy": "Mode"}
    ENUMERATION_TYPES = {"Mode": MODES}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x_in, self.n_in, self.flag_in, self.text_in, self.mode_in = 0.5, 7, True, "start", 2
        self.gain = 1.0
        self.steps = 0
        self.x = 0.0
        self._copy()
        inputs = {"x_in": Real, "n_in": Integer, "flag_in": Boolean, "text_in": String,
                  "mode_in": Integer}
        for name, kind in inputs.items():
            variability = Fmi2Variability.continuous if kind is Real else \
                Fmi2Variability.discrete
            self.register_variable(kind(name, causality=Fmi2Causality.input,
                                        variability=variability, start=getattr(self, name)))
        for name, kind in inputs.items():
            copy = name.replace("_in", "_copy")
            variability = Fmi2Variability.continuous if kind is Real else \
                Fmi2Variability.discrete
            self.register_variable(kind(copy, causality=Fmi2Causality.output,
                                        variability=variability))
        for name, kind in (("x", Real), ("n", Integer), ("flag", Boolean), ("text", String),
                           ("mode", Integer)):
            variability = Fmi2Variability.continuous if kind is Real else \
                Fmi2Variability.discrete
            self.register_variable(kind(name, causality=Fmi2Causality.output,
                                        variability=variability,
                                        getter=lambda n=name: self._source(n)))
        self.register_variable(Real("gain", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))

    def exit_initialization_mode(self):
        self._copy()

    def _copy(self):
        self.x_copy, self.n_copy, self.flag_copy = self.x_in, self.n_in, self.flag_in
        self.text_copy, self.mode_copy = self.text_in, self.mode_in

    def _source(self, name):
        return {"x": self.x, "n": self.steps, "flag": self.steps % 2 == 1,
                "text": f"step {self.steps}", "mode": 1 + self.steps % 3}[name]

    def do_step(self, current_time, step_size):
        self._copy()
        self.steps += 1
        self.x = self.gain * (current_time + step_size)
        return True
