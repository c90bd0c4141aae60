"""The cross-check: the same ``.ssp`` run by libcosim (``libcosimpy``), in FMPy's result format.

libcosim reads the archive itself (``CosimExecution.from_ssp_file``), with the fixed-step
algorithm and step size of the SSD's OSP annotation; its time is counted in integer
nanoseconds. A buffered time-series observer records the chosen variables at every step. The
result has the fields and rows of :func:`pan_fmu.cosim.simulate` on the same archive, so the two
compare column by column.

libcosimpy 0.0.6 trims a sample list by the number of zero step numbers in it, which drops the
last sample whenever step 0 is included; the samples are therefore fetched in two calls. Its
time-series observer keeps Reals and Integers only: Booleans and Strings are read from the
CSV files of libcosim's file observer (every value of every step, step 0 included; Reals there
have six digits, so only those two types are taken from it). libcosim ignores FMI 2.0
Enumeration variables and aborts the process on an SSD connector typed ``ssc:Enumeration``:
such an archive is refused here first.
"""

from __future__ import annotations

import csv
import tempfile
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from lxml import etree

from pan_fmu.cosim.archive import check_members
from pan_fmu.extras import require

_NANOSECONDS = 1_000_000_000


def simulate_libcosim(ssp: str | Path, stop_time: float | None = None,
                      record: Sequence[str] | None = None) -> np.ndarray:
    """Run an SSP archive under libcosim and return FMPy's result format.

    Parameters
    ----------
    ssp : str or Path
        The ``.ssp`` archive; its SSD must give the step size (``osp:FixedStepAlgorithm``).
    stop_time : float, optional
        End of the run (s); default: the SSD's ``DefaultExperiment/@stopTime``.
    record : sequence of str, optional
        ``"component.variable"`` names of Real, Integer, Boolean or String variables, at least
        one; default: every output of every component.

    Returns
    -------
    numpy.ndarray
        Structured array, ``time`` then the recorded fields, one row per step and one for the
        initial state.

    Raises
    ------
    ValueError
        If the archive is malicious, has no step size or stop time, has an Enumeration
        connector, or ``record`` is empty or names an unknown variable.
    RuntimeError
        If libcosim cannot load the system or a step fails.
    """
    require("libcosimpy", "the libcosim cross-check")
    from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    from pan_fmu.cosim.archive import unpacked
    from pan_fmu.cosim.system import read_ssp

    check_members(ssp)
    _refuse_enumerations(ssp)
    with unpacked(ssp) as folder:
        system = read_ssp(ssp, folder)
    stop = system.stop_time if stop_time is None else stop_time
    if system.step_size is None or stop is None:
        raise ValueError(f"ssp {str(ssp)!r}: libcosim needs a step size and a stop time")
    step_ns = round(system.step_size * _NANOSECONDS)
    count = round((stop - system.start_time) * _NANOSECONDS / step_ns)

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(ssp))
    if execution is None or execution.num_slaves() != len(system.components):
        raise RuntimeError(f"libcosim could not load {str(ssp)!r}")
    variables = {}
    for info in execution.slave_infos():
        for v in execution.slave_variables(info.index):
            variables[f"{info.name.decode()}.{v.name.decode()}"] = (info.index, v)
    if record is None:
        record = [name for c in system.components for name, (_i, v) in variables.items()
                  if name.startswith(f"{c.name}.")
                  and v.causality == CosimVariableCausality.OUTPUT.value]
    if not record:
        raise ValueError("record: name at least one variable (libcosim's time series give the "
                         "time column)")
    for name in record:
        if name not in variables:
            raise ValueError(f"record: {name!r} is no variable of the system")

    series = [n for n in record if variables[n][1].type in (CosimVariableType.REAL.value,
                                                           CosimVariableType.INTEGER.value)]
    observer = CosimObserver.create_time_series(buffer_size=count + 1)
    execution.add_observer(observer)
    for name in series:
        index, v = variables[name]
        observer.start_time_series(index, v.reference, CosimVariableType(v.type))
    others = [n for n in record if n not in series]
    with tempfile.TemporaryDirectory(prefix="pan_fmu_libcosim_") as logs:
        if others:  # Booleans and Strings: from the file observer's logs
            execution.add_observer(CosimObserver.create_to_dir(logs))
        if not execution.step(count):
            raise RuntimeError(f"libcosim: a step of {str(ssp)!r} failed")
        del execution  # with its observers: the file observer writes its logs when destroyed
        logged = _logged(Path(logs), others, count + 1)

    kinds = {CosimVariableType.REAL.value: np.float64, CosimVariableType.INTEGER.value: np.int32,
             CosimVariableType.BOOLEAN.value: np.bool_, CosimVariableType.STRING.value: object}
    fields = [("time", np.float64)] + [(n, kinds[variables[n][1].type]) for n in record]
    out = np.empty(count + 1, dtype=fields)
    out["time"] = (system.start_time * _NANOSECONDS + np.arange(count + 1) * step_ns) \
        / _NANOSECONDS
    for name in series:
        index, v = variables[name]
        fetch = (observer.time_series_real_samples if v.type == CosimVariableType.REAL.value
                 else observer.time_series_integer_samples)
        times, steps, values = fetch(index, v.reference, 0, count + 1)
        last_times, last_steps, last_values = fetch(index, v.reference, count, 1)
        if list(steps) + list(last_steps) != list(range(count + 1)):
            raise RuntimeError(f"libcosim: incomplete time series of {name!r}")
        out[name] = list(values) + list(last_values)
        out["time"] = np.array(list(times) + list(last_times)) / _NANOSECONDS
    for name, values in logged.items():
        kind = variables[name][1].type
        out[name] = [v == "1" for v in values] if kind == CosimVariableType.BOOLEAN.value \
            else values
    return out


def _refuse_enumerations(ssp: str | Path) -> None:
    """libcosim aborts the process on an ``ssc:Enumeration`` connector: refuse the archive."""
    with zipfile.ZipFile(ssp) as zf, zf.open("SystemStructure.ssd") as xml:
        root = etree.parse(xml).getroot()
    found = root.xpath("//*[local-name()='Connector'][*[local-name()='Enumeration']]/@name")
    if found:
        raise ValueError(f"ssp {str(ssp)!r}: libcosim cannot run Enumeration connectors "
                         f"({sorted(set(found))}); it aborts the process on one")


def _logged(folder: Path, names: Sequence[str], rows: int) -> dict[str, list[str]]:
    """The values of ``names`` (``component.variable``) in the file observer's CSV files."""
    wanted: dict[str, list[str]] = {}
    for name in names:
        component, variable = name.split(".", 1)
        wanted.setdefault(component, []).append(variable)
    found = {}
    for component, variables in wanted.items():
        files = sorted(folder.glob(f"{component}_*.csv"))
        if len(files) != 1:
            raise RuntimeError(f"libcosim: no single log file of {component!r} ({files})")
        with files[0].open(newline="") as stream:
            table = list(csv.reader(stream))
        header, body = table[0], table[1:]
        if len(body) != rows or any(len(row) != len(header) for row in body):
            raise RuntimeError(f"libcosim: the log of {component!r} does not hold {rows} rows "
                               f"of {len(header)} values (a String with a comma?)")
        for variable in variables:
            column = header.index(variable)
            found[f"{component}.{variable}"] = [row[column] for row in body]
    return found
