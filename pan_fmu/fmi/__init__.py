"""Everything FMI- and PythonFMU-specific; the numerics below never import it.

* :mod:`pan_fmu.fmi.slave`: the base of every FMU slave (structured variables, units, state);
* :mod:`pan_fmu.fmi.allocator_slave`, :mod:`pan_fmu.fmi.slave_tables`: the Allocator slave (of
  any vehicle) and the fault and reference tables as FMU parameters;
* :mod:`pan_fmu.fmi.build`: one FMU from a slave script, with the native front (``front/*.c``);
* :mod:`pan_fmu.fmi.export`: the Allocator FMU of a vehicle file (``pan-fmu export allocator``);
* :mod:`pan_fmu.fmi.teardown`: the exit guard against PythonFMU's native teardown.
"""
