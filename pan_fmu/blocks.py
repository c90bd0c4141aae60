"""What every block of the closed loop shares: parameter validation and output naming.

A *block* is one box of the paper's Figure 1 (plant, observer, controller, allocator) as a plain,
picklable Python object with the contract of docs/closed-loop.md "Timing convention": ``step(t, h,
inputs)`` reads its inputs at ``t``, advances over ``[t, t + h]`` and returns its outputs at ``t +
h`` as a :class:`typing.NamedTuple`; the property ``outputs`` gives the same tuple at any time (the
start values before the first step). :func:`variables` turns such a tuple into the structured FMI
variable names (``x``, ``u[1]``, ``eta[3]``) used by the FMUs, the master and the result arrays.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

__all__ = ["all_finite", "as_vector", "as_scalar", "as_positive", "as_step", "variables"]


def all_finite(arr: np.ndarray) -> bool:
    """Whether every element of a 1-D float array is finite (no NaN, no +-Inf).

    The same answer as ``np.isfinite(arr).all()``, at a fifth of its cost on the closed loop's
    short vectors: a sum with a NaN or an Inf among its terms is not finite, so a finite sum
    answers at once; only a sum that is not (a non-finite element, or finite elements whose
    sum overflows) is answered element by element.

    Examples
    --------
    >>> all_finite(np.array([1e308, 1e308])), all_finite(np.array([1.0, np.inf]))
    (True, False)
    """
    values = arr.tolist()
    return math.isfinite(sum(values)) or all(map(math.isfinite, values))


def as_vector(name: str, value: Any, size: int | None = None) -> np.ndarray:
    """Return ``value`` as a finite 1-D float array, or raise ValueError naming ``name``.

    Parameters
    ----------
    name : str
        Parameter name used in the error message.
    value : array_like
        The value to check; a scalar becomes a length-1 array.
    size : int, optional
        Required length.

    Returns
    -------
    numpy.ndarray
        A new float64 array of shape ``(size,)``.

    Examples
    --------
    >>> as_vector("umax", [5, 5, 5], 3)
    array([5., 5., 5.])
    """
    if type(value) is np.ndarray and value.dtype == np.float64 and value.ndim == 1:
        arr = value.copy()  # the closed loop's case, without the conversions below
    else:
        try:
            arr = np.atleast_1d(np.array(value, dtype=float))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name} must be numeric, got {value!r}") from exc
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a vector, got shape {arr.shape}")
    if size is not None and arr.shape[0] != size:
        raise ValueError(f"{name} must have length {size}, got {arr.shape[0]}")
    if not all_finite(arr):
        raise ValueError(f"{name} must be finite, got {arr}")
    return arr


def as_scalar(name: str, value: Any) -> float:
    """Return ``value`` (a number or a length-1 array) as a finite float, or raise ValueError.

    The checks and messages are those of :func:`as_vector` with ``size=1``.

    Examples
    --------
    >>> as_scalar("gain", [-2.2])
    -2.2
    """
    if type(value) is float and math.isfinite(value):
        return value  # the closed loop's case, without the conversions of as_vector
    return float(as_vector(name, value, 1)[0])


def as_positive(name: str, value: Any) -> float:
    """Return ``value`` as a finite float > 0, or raise ValueError naming ``name``.

    Examples
    --------
    >>> as_positive("h", 0.1)
    0.1
    """
    try:
        number = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(number) or number <= 0.0:
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return number


def as_step(t: float, h: float) -> tuple[float, float]:
    """Validate the ``(t, h)`` of a ``step`` call: finite ``t``, finite ``h > 0``.

    Examples
    --------
    >>> as_step(0, 0.1)
    (0.0, 0.1)
    """
    t = float(t)
    if not math.isfinite(t):
        raise ValueError(f"t must be finite, got {t!r}")
    return t, as_positive("h", h)


def whole_steps(stop_time: float, step: float) -> int:
    """The number of communication steps of ``step`` s nearest to ``stop_time`` s, at least one.

    Examples
    --------
    >>> whole_steps(557.0, 0.2785), whole_steps(0.01, 0.1)
    (2000, 1)
    """
    return max(1, round(stop_time / step))


def variables(outputs: NamedTuple) -> dict[str, float]:
    """Flatten a block's output tuple into FMI variable names with 1-based indices.

    A scalar field ``x`` gives ``"x"``; an array field ``w`` of length m gives ``"w[1]"`` ...
    ``"w[m]"``.

    Parameters
    ----------
    outputs : NamedTuple
        The value returned by a block's ``step`` or ``outputs``.

    Returns
    -------
    dict
        Variable name -> value (float, or int for Integer variables).

    Examples
    --------
    >>> from typing import NamedTuple
    >>> class Out(NamedTuple):
    ...     x: float
    ...     w: np.ndarray
    >>> variables(Out(1.0, np.array([1.0, 0.5])))
    {'x': 1.0, 'w[1]': 1.0, 'w[2]': 0.5}
    """
    flat: dict[str, float] = {}
    for field, value in zip(outputs._fields, outputs, strict=True):
        if np.ndim(value) == 0:
            flat[field] = value.item() if isinstance(value, np.generic) else value
        else:
            for index, item in enumerate(np.asarray(value).ravel(), start=1):
                flat[f"{field}[{index}]"] = item.item()
    return flat
