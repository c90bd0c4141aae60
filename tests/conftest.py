"""Test-host set-up shared by every test module."""

from __future__ import annotations

from pathlib import Path

import pytest

from pan_fmu.build import build_all
from pan_fmu.cosim import stepper
from pan_fmu.fmi import teardown


def pytest_configure(config: pytest.Config) -> None:
    """Arm the exit guard first, so that it runs after every other exit handler.

    The tests load PythonFMU FMUs into this process; see :mod:`pan_fmu.fmi.teardown` for why the
    process must end before the FMUs' native teardown. pytest's own status is kept.
    """
    teardown.guard()


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    teardown.set_exit_status(exitstatus)


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """Every FMU, built once per test session into a temporary folder."""
    return {path.stem: path for path in build_all(tmp_path_factory.mktemp("fmus"))}


@pytest.fixture(params=["compiled", "python"])
def steps(request, monkeypatch) -> str:
    """Each of the master's step loops: the compiled stepper (``pan_fmu.cosim.stepper``,
    compiled here), and the Python loop that runs where it cannot be compiled."""
    stepper.library.cache_clear()
    if request.param == "python":
        monkeypatch.setenv(stepper.ENVIRONMENT, "0")
        assert stepper.library() is None
    else:
        assert stepper.library() is not None
    yield request.param
    stepper.library.cache_clear()
