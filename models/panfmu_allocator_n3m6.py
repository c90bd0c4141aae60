"""Allocator FMU for the supply vessel (n = 3, m = 6): PAN + RLS, start values of section 4.2."""

from pythonfmu.default_experiment import DefaultExperiment

from pan_fmu.allocator_slave import AllocatorSlave
from pan_fmu.scenarios import VesselScenario
from pan_fmu.slave import FORCE_UNITS, balance_module_references

balance_module_references(globals())


class Allocator_n3m6(AllocatorSlave):
    """Adaptive control allocation, 3 virtual controls, 6 thrusters."""

    description = "Adaptive control allocation (PAN + RLS), n = 3, m = 6"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=557.0, step_size=0.2785)
    scenario = VesselScenario()
    force_unit = FORCE_UNITS
