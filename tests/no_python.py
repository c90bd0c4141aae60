"""Run a command on this machine as if no Python were installed.

:func:`run_without_python` runs a command in a private mount namespace of its own (``unshare
-m``, root only) in which every Python installation of the machine is hidden: each folder of
:func:`python_places` (pyenv's versions, this environment and its base, the distribution's
``/usr/lib/python3*``, ``/usr/local/lib/python3*``) is covered by an empty ``tmpfs``, and each
file (``/usr/bin/python3*``, every ``libpython3*``) by ``/dev/null``. Before the command runs,
the namespace checks that no ``python``, ``python3`` or ``python3.X`` can be found on ``PATH``
(exit status 97 otherwise). The rest of the system (the C library, ``/tmp``) stays as it is.
"""

from __future__ import annotations

import glob
import os
import shlex
import shutil
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

#: the exit status of a namespace in which a Python was still found
PYTHON_FOUND = 97


def no_python_skip() -> str | None:
    """Why this machine cannot hide its Pythons from a command, or None if it can."""
    if os.geteuid() != 0:
        return "hiding the Python installations needs root (unshare -m, mount)"
    for tool in ("unshare", "mount"):
        if shutil.which(tool) is None:
            return f"{tool} is not installed"
    return None


def python_places() -> tuple[list[Path], list[Path]]:
    """The folders and the files of this machine's Python installations (none inside another
    one of them)."""
    folders = {Path(p) for p in (sys.prefix, sys.base_prefix, sys.exec_prefix,
                                 sys.base_exec_prefix)}
    folders.update(Path(p) for pattern in ("/usr/lib/python3*", "/usr/local/lib/python3*",
                                           "/root/.pyenv", "/opt/*python*")
                   for p in glob.glob(pattern) if Path(p).is_dir())
    files = {Path(p).resolve() for pattern in ("/usr/bin/python*", "/usr/local/bin/python*",
                                               "/usr/lib/x86_64-linux-gnu/libpython3*",
                                               "/usr/local/lib/libpython3*")
             for p in glob.glob(pattern) if Path(p).is_file()}  # links: their targets
    outer = [f for f in folders if not any(o != f and o in f.parents for o in folders)]
    return sorted(outer), sorted(f for f in files if not any(o in f.parents for o in outer))


def run_without_python(command: Sequence[str], env: Mapping[str, str],
                       cwd: str | Path | None = None, timeout: float = 600.0
                       ) -> subprocess.CompletedProcess:
    """Run ``command`` with exactly the environment ``env`` where no Python is visible."""
    folders, files = python_places()
    script = ["set -e"]
    script += [f"mount -t tmpfs -o mode=755 tmpfs {shlex.quote(str(f))}" for f in folders]
    script += [f"mount --bind /dev/null {shlex.quote(str(f))}" for f in files]
    script.append(f"for p in python python3 python3.10 python3.11 python3.12 python3.13; do "
                  f"if PATH={shlex.quote(env.get('PATH', '/usr/bin:/bin'))} command -v $p; "
                  f"then exit {PYTHON_FOUND}; fi; done")
    script.append("exec " + shlex.join(["env", "-i", *(f"{k}={v}" for k, v in env.items()),
                                        *command]))
    return subprocess.run(["unshare", "-m", "--propagation", "private", "sh", "-c",
                           "\n".join(script)], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout, check=False)
