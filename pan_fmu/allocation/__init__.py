"""Control allocation: PAN (Tohidi, Khaki Sedigh & Buzorgnia 2016) and its baselines.

One interface, several strategies::

    alloc = make_allocator(name, B, umin, umax, **options)  # name in ALLOCATORS
    result = alloc.allocate(v, w=None)  # result.u, .status, .achieved, .iterations

``STATUS_CODES`` maps the status names to the Integers the FMUs report.

Examples
--------
>>> import numpy as np
>>> alloc = make_allocator("pinv", np.array([[1.0, 1.0, 1.0]]), -5.0, 5.0)
>>> r = alloc.allocate([3.0], w=[1.0, 0.5, 0.0])
>>> r.status, r.achieved
('exact', array([3.]))
"""

from __future__ import annotations

from .base import (
    EXACT_RTOL,
    STATUS_CODES,
    AllocationResult,
    Allocator,
    Factorisation,
    factorise,
)
from .direct import DirectAllocator
from .pan import PANAllocator
from .pinv import PinvAllocator
from .qp import QPAllocator
from .rpi import RPIAllocator

#: registry name -> strategy class
ALLOCATORS: dict[str, type[Allocator]] = {
    cls.name: cls
    for cls in (PANAllocator, PinvAllocator, RPIAllocator, DirectAllocator, QPAllocator)
}


def make_allocator(name: str, B, umin, umax, **options) -> Allocator:
    """Return the allocator ``name`` for the control matrix ``B`` and the box ``[umin, umax]``.

    Parameters
    ----------
    name : str
        One of :data:`ALLOCATORS`: ``pan``, ``pinv``, ``rpi``, ``direct``, ``qp``.
    B : array_like, shape (n, m)
        Control matrix.
    umin, umax : array_like, shape (m,) or scalar
        Actuator bounds, ``umin < umax``.
    **options
        Options of :class:`~pan_fmu.allocation.base.Allocator` (rate limits ``rate_min``,
        ``rate_max``, ``dt``; ``u0``; ``cache_size``) and of the strategy.

    Returns
    -------
    Allocator

    Raises
    ------
    ValueError
        For an unknown ``name`` or bad problem data (the message names the argument).
    """
    try:
        cls = ALLOCATORS[name]
    except KeyError:
        raise ValueError(f"name must be one of {sorted(ALLOCATORS)}, got {name!r}") from None
    return cls(B, umin, umax, **options)


__all__ = [
    "ALLOCATORS",
    "EXACT_RTOL",
    "STATUS_CODES",
    "AllocationResult",
    "Allocator",
    "Factorisation",
    "factorise",
    "make_allocator",
]
