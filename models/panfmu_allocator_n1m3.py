"""Allocator FMU for the scalar plant (n = 1, m = 3): PAN + RLS, start values of section 4.1."""

from pythonfmu.default_experiment import DefaultExperiment

from pan_fmu.allocator_slave import AllocatorSlave
from pan_fmu.scenarios import ScalarScenario
from pan_fmu.slave import balance_module_references

balance_module_references(globals())


class Allocator_n1m3(AllocatorSlave):
    """Adaptive control allocation, 1 virtual control, 3 actuators."""

    description = "Adaptive control allocation (PAN + RLS), n = 1, m = 3"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=500.0, step_size=0.1)
    scenario = ScalarScenario()
    force_unit = "1/s"
