"""The compiled kernels of the closed loop: numba when present, the same source otherwise.

The numerics that run on every communication step (PAN's search, the check of every
allocator's answer, the factorisation of ``B diag(w)``, the RLS update, the null-space
excitation, the vessel's RK4) are written once, as functions of NumPy arrays and floats, and
decorated with :func:`jit`. When numba is installed they are compiled (``njit``, cached on disk
in the ``__pycache__`` folder next to their module; the first call in a fresh location compiles,
some seconds per kernel). Where numba is absent, with ``PAN_FMU_JIT=0`` in the environment before
the import, or with numba's own ``NUMBA_DISABLE_JIT=1``, the same source runs uncompiled and
gives the same numbers, only slower.

Inside an FMU (the copy of this package in ``<fmu>/resources/pan_fmu``) the kernels are compiled
only if the FMU carries their cache files (:func:`cache_files`, shipped by the build) and the
cache was made for this host's numba, Python and CPU (:func:`cache_target`, recorded beside it
in :data:`CACHE_RECORD`): numba then loads them in a fraction of a second, where compiling them
again on every load would take tens of seconds. Otherwise the FMU runs the kernels uncompiled
(the same numbers, slower), unless ``PAN_FMU_JIT=1`` is set, which compiles them on their first
call. An FMU whose folder this process cannot write (unpacked by another account, a read-only
mount) loads the cache it carries in place and writes nothing, neither there nor in a home or
cache folder (:func:`_shipped_cache`). A host that has imported the installed ``pan_fmu`` first
(our master, the campaign workers) runs the FMUs on its own, compiled kernels. Every slave of
an FMU logs (fmi2OK) :data:`KERNELS_NOTE`, how the kernels run and why, when they are not
simply compiled.

Linear algebra inside a kernel goes through :data:`eigh`, :data:`svd` and :data:`solve`: numba's
``np.linalg`` when compiled, :mod:`pan_fmu.lapack` (NumPy's gufuncs without their
wrappers) when not; both call the same LAPACK drivers (``syevd``, ``gesdd``, ``gesv``).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from pan_fmu import lapack

__all__ = ["COMPILED", "CACHE_RECORD", "KERNELS_NOTE", "jit", "cache_files", "cache_target",
           "eigh", "svd", "solve"]

PACKAGE = Path(__file__).resolve().parent
#: whether this is an FMU's copy of the package (``<fmu>/resources/pan_fmu``)
IN_FMU = PACKAGE.parent.name == "resources"

#: the file, beside this module in an FMU's copy of the package, naming the target of its cache
CACHE_RECORD = "kernel_cache.txt"

#: the compiled functions (numba dispatchers), for :func:`cache_files`
JITTED: list = []


def cache_target() -> str:
    """What a numba cache is valid for: numba's version, the Python minor version (numba keeps a
    cache per version) and the LLVM target (triple, CPU name, CPU features) it compiles for
    here. Imports numba (ImportError without it)."""
    import sys

    import numba
    from numba.core.registry import cpu_target

    triple, cpu, features = cpu_target.target_context.codegen().magic_tuple()
    python = f"{sys.version_info.major}.{sys.version_info.minor}"
    return (f"numba {numba.__version__}\npython {python}\ntriple {triple}\ncpu {cpu}\n"
            f"features {features}\n")


def _target_summary(target: str) -> str:
    """numba, Python and CPU of a :func:`cache_target` text, for a message."""
    fields = dict(line.split(" ", 1) for line in target.splitlines() if " " in line)
    return (f"numba {fields.get('numba', '?')}, Python {fields.get('python', '?')}, "
            f"CPU {fields.get('cpu', '?')}")


def _cache_problem() -> str | None:
    """Why the kernel cache of this FMU's copy of the package cannot serve here; None if it can
    (it was made for this host's numba, Python and CPU)."""
    try:
        shipped = (PACKAGE / CACHE_RECORD).read_text()
    except OSError:
        return "the FMU carries no kernel cache"
    try:
        here = cache_target()
    except ImportError:
        return "numba is not installed here"
    except Exception as error:  # a numba that cannot start
        return f"numba cannot start here ({error})"
    if shipped != here:
        return (f"the FMU's kernel cache was made for {_target_summary(shipped)}, this host has "
                f"{_target_summary(here)}")
    return None


def _writable(folder: Path) -> bool:
    """Whether this process can write into ``folder`` (made if missing), tested as numba tests
    its cache folders: with a temporary file."""
    try:
        folder.mkdir(exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def _shipped_cache() -> type | None:
    """The numba cache of the kernels in an FMU whose folder this process cannot write; None
    where it can (numba's own cache beside each module, as outside an FMU).

    numba caches a function only where it can write: beside its module, else in a home or
    cache folder, else nowhere, and then refuses to compile it at all ("no locator
    available"). The returned class (a ``numba.core.caching.FunctionCache``) reads the cache
    the FMU carries in place, from each module's ``__pycache__``, and never writes: a
    signature it lacks is compiled in memory for this process only.

    Raises
    ------
    ImportError
        If this numba lacks the classes it builds on: the kernels then run uncompiled.
    """
    if _writable(PACKAGE / "__pycache__"):
        return None
    try:
        from numba.core.caching import CompileResultCacheImpl, FunctionCache, InTreeCacheLocator
    except ImportError as error:
        raise ImportError(f"a read-only FMU folder and numba without {error.name}: the kernels "
                          "run uncompiled") from error

    class ShippedLocator(InTreeCacheLocator):
        """The ``__pycache__`` beside the module, read only (a kernel without a cache there,
        one that only other kernels call, is a miss)."""

        def ensure_cache_path(self) -> None:
            return None

    class ShippedImpl(CompileResultCacheImpl):
        _locator_classes = [ShippedLocator]

    class ShippedCache(FunctionCache):
        """Loads what the FMU carries; saves nothing."""

        _impl_class = ShippedImpl

        def save_overload(self, sig, data) -> None:
            return None

    return ShippedCache


#: inside an FMU, how its kernels run here when not simply compiled (every slave logs it), or ""
KERNELS_NOTE = ""
try:
    _CHOICE = os.environ.get("PAN_FMU_JIT")
    if _CHOICE == "0":
        raise ImportError("PAN_FMU_JIT=0")
    _PROBLEM = _cache_problem() if IN_FMU and _CHOICE != "1" else None
    if _PROBLEM is not None:
        raise ImportError(_PROBLEM)
    from numba import config as _numba_config
    from numba import njit as _njit

    if _numba_config.DISABLE_JIT:
        raise ImportError("NUMBA_DISABLE_JIT=1")
    _SHIPPED = _shipped_cache() if IN_FMU else None
    if _SHIPPED is not None:
        KERNELS_NOTE = ("the kernels load from the FMU's cache in place: its folder cannot be "
                        "written here")

    def jit(func: Callable) -> Callable:
        """Compile ``func`` with numba (cached on disk), or return it as it is without numba."""
        if _SHIPPED is None:
            dispatcher = _njit(cache=True, nogil=True)(func)
        else:  # numba's cache slot of the dispatcher, which cache=True would fill
            dispatcher = _njit(nogil=True)(func)
            dispatcher._cache = _SHIPPED(func)
        JITTED.append(dispatcher)
        return dispatcher

    COMPILED = True
    eigh, svd, solve = np.linalg.eigh, np.linalg.svd, np.linalg.solve
except ImportError as _error:
    if IN_FMU:
        KERNELS_NOTE = f"the kernels run uncompiled (the same numbers, slower): {_error}"

    def jit(func: Callable) -> Callable:
        """Compile ``func`` with numba (cached on disk), or return it as it is without numba."""
        return func

    COMPILED = False
    eigh, svd, solve = lapack.eigh, lapack.svd, lapack.solve


def cache_files() -> list[Path]:
    """The numba cache files of every kernel compiled in this process so far.

    A copy of this package (an FMU's ``resources/pan_fmu``) that carries them in the same
    ``__pycache__`` folders loads the compiled kernels instead of compiling them: numba checks a
    cached kernel against its source by content hash, not by the file's time. Empty when the
    kernels run uncompiled or numba caches elsewhere (``NUMBA_CACHE_DIR``).

    Returns
    -------
    list of pathlib.Path
    """
    files = []
    for dispatcher in JITTED:
        if not dispatcher.signatures:
            continue
        code = dispatcher.py_func.__code__
        source = Path(code.co_filename)
        pattern = f"{source.stem}.{code.co_name}-{code.co_firstlineno}.*"
        files += sorted((source.parent / "__pycache__").glob(pattern))
    return files


@jit
def matvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``A @ x`` by the BLAS routine NumPy picks, compiled or not: the same bits in both modes.

    NumPy computes a one-row product as a dot product (BLAS ``ddot``), numba as ``dgemv``; the
    two round differently. Every other shape is ``dgemv`` in both.
    """
    if A.shape[0] == 1:
        out = np.empty(1)
        out[0] = np.ascontiguousarray(A[0]) @ x
        return out
    return A @ x


@jit
def matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A @ B`` by the BLAS routine NumPy picks, compiled or not (see :func:`matvec`).

    NumPy computes a product with one column as a matrix-vector product, numba as ``dgemm``.
    """
    if B.shape[1] == 1:
        out = np.empty((A.shape[0], 1))
        out[:, 0] = matvec(A, np.ascontiguousarray(B[:, 0]))
        return out
    return A @ B
