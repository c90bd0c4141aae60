"""Host mistakes the front refuses with fmi2Error, where they crashed the host or were answered
fmi2OK: NULL arrays and states, an instance freed twice, calls the FMI 2.0 co-simulation state
machine does not allow, and setting an output; and serialised states nested too deeply, which
were fatal.

Each case runs in a Python process of its own (FMPy's thin ctypes wrapper of the C API, which
passes ``None`` as a NULL pointer), so that a crash is the case's failure, not the test run's;
the process prints the status of every call and exits 0 when nothing crashed.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

FMI_OK, FMI_ERROR = 0, 3

SCRIPT = """
import ctypes, json, sys
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

md = read_model_description(sys.argv[1])
folder = extract(sys.argv[1])
log = []

def status(call, *args):
    try:
        call(*args)
        return 0
    except FMICallException as exc:
        return exc.status

def instance(name):
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    fmu.instantiate(callbacks=None)
    return fmu

real = [v for v in md.modelVariables if v.type == "Real"]
OUTPUT = (ctypes.c_uint * 1)(next(v.valueReference for v in real if v.causality == "output"))
INPUT = (ctypes.c_uint * 1)(next(v.valueReference for v in real if v.causality == "input"))
VR = OUTPUT
VALUE = (ctypes.c_double * 1)(0.0)
H = float(md.defaultExperiment.stepSize)
fmu = instance("a")
c = fmu.component
out = {}
case = sys.argv[2]
if case == "null":
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    out["getReal values"] = status(fmu.fmi2GetReal, c, VR, 1, None)
    out["getReal vr"] = status(fmu.fmi2GetReal, c, None, 1, VALUE)
    out["setReal values"] = status(fmu.fmi2SetReal, c, INPUT, 1, None)
    out["getInteger"] = status(fmu.fmi2GetInteger, c, None, 1, None)
    out["getBoolean"] = status(fmu.fmi2GetBoolean, c, None, 1, None)
    out["getFMUstate"] = status(fmu.fmi2GetFMUstate, c, None)
    out["setFMUstate"] = status(fmu.fmi2SetFMUstate, c, None)
    size = ctypes.c_size_t()
    out["serializedFMUstateSize"] = status(fmu.fmi2SerializedFMUstateSize, c, None,
                                           ctypes.byref(size))
    state = ctypes.c_void_p()
    out["deSerializeFMUstate bytes"] = status(fmu.fmi2DeSerializeFMUstate, c, None, 5,
                                              ctypes.byref(state))
    out["deSerializeFMUstate state"] = status(fmu.fmi2DeSerializeFMUstate, c,
                                              (ctypes.c_char * 2)(), 2, None)
    out["freeFMUstate of none"] = status(fmu.fmi2FreeFMUstate, c, ctypes.byref(ctypes.c_void_p()))
    nested = b"[" * 100000 + b"]" * 100000  # 200 kB of JSON nested too deeply to read
    out["setFMUstate of nested bytes"] = status(fmu.setFMUstate, fmu.deSerializeFMUstate(nested))
    own = json.loads(bytes(fmu.serializeFMUstate(fmu.getFMUstate())))
    deep = '{"$list": [' * 400 + "null" + "]}" * 400  # JSON reads it, decoding recurses too deep
    crafted = json.dumps({**own, "block": "DEEP"}).replace('"DEEP"', deep).encode()
    out["setFMUstate of a state nested deeply"] = status(fmu.setFMUstate,
                                                         fmu.deSerializeFMUstate(crafted))
    fmu.doStep(0.0, H)  # still usable
    out["usable"] = 0
    fmu.terminate()
    fmu.fmi2FreeInstance(c)
    fmu.fmi2FreeInstance(c)  # twice
    out["freed twice"] = 0
elif case == "states":
    out["exit without enter"] = status(fmu.fmi2ExitInitializationMode, c)
    out["doStep before initialisation"] = status(fmu.fmi2DoStep, c, 0.0, H, 1)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    out["setupExperiment in initialization mode"] = status(fmu.fmi2SetupExperiment, c, 0, 0.0,
                                                          0.0, 0, 0.0)
    fmu.exitInitializationMode()
    out["setupExperiment after initialisation"] = status(fmu.fmi2SetupExperiment, c, 0, 0.0,
                                                        0.0, 0, 0.0)
    out["enter again"] = status(fmu.fmi2EnterInitializationMode, c)
    out["setReal of an output"] = status(fmu.fmi2SetReal, c, VR, 1, VALUE)
    out["setReal of an input"] = status(fmu.fmi2SetReal, c, INPUT,
                                        1, VALUE)
    out["doStep"] = status(fmu.fmi2DoStep, c, 0.0, H, 1)
    fmu.terminate()
    out["doStep after terminate"] = status(fmu.fmi2DoStep, c, H, H, 1)
    out["setReal after terminate"] = status(fmu.fmi2SetReal, c,
                                            INPUT, 1, VALUE)
    out["enter after terminate"] = status(fmu.fmi2EnterInitializationMode, c)
    out["getReal after terminate"] = status(fmu.fmi2GetReal, c, VR, 1, VALUE)
    out["reset"] = status(fmu.fmi2Reset, c)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    out["doStep after reset"] = status(fmu.fmi2DoStep, c, 0.0, H, 1)
    fmu.terminate()
    fmu.freeInstance()
print(json.dumps(out))
"""


def _run(fmu, case: str) -> dict[str, int]:
    done = subprocess.run([sys.executable, "-c", SCRIPT, str(fmu), case], capture_output=True,
                          text=True, timeout=300, check=False)
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
    return json.loads(done.stdout.splitlines()[-1])


def test_null_arrays_and_states_are_errors_and_a_second_free_is_ignored(fmus):
    out = _run(fmus["Allocator_n3m6"], "null")
    assert out.pop("usable") == FMI_OK and out.pop("freed twice") == FMI_OK
    assert out.pop("freeFMUstate of none") == FMI_OK
    assert out == dict.fromkeys(out, FMI_ERROR), out


@pytest.mark.parametrize("name", ["Allocator_n3m6", "ScalarPlant"])
def test_the_state_machine_is_kept(fmus, name):
    out = _run(fmus[name], "states")
    allowed = {"setReal of an input", "doStep", "getReal after terminate", "reset",
               "doStep after reset"}
    assert {k: v for k, v in out.items() if k in allowed} == dict.fromkeys(allowed, FMI_OK), out
    refused = set(out) - allowed
    assert {k: out[k] for k in refused} == dict.fromkeys(refused, FMI_ERROR), out
