"""Run a command as another account than the one that made the files, as a shared install does.

:func:`run_as_other_user` runs a command as ``nobody`` (with ``setpriv``; the tests must run as
root for that) in a private mount namespace (``unshare -m``) of its own. The namespace only
makes the paths the command needs reachable where one of their folders is closed to others (a
Python installed under ``/root``, mode 0700): such a folder is covered by an empty ``tmpfs`` open
to all, and the needed folder inside it is bound back, its own modes unchanged. Nothing of the
files under test is changed: what ``nobody`` cannot read stays unreadable.

:func:`other_user_skip` gives the reason the machine cannot do this (not root, no ``setpriv``,
``unshare`` or ``nobody``), for ``pytest.skip``.
"""

from __future__ import annotations

import os
import pwd
import shlex
import shutil
import stat
import subprocess
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

ACCOUNT = "nobody"


def other_user_skip() -> str | None:
    """Why a command cannot be run as another user here, or None if it can."""
    if os.geteuid() != 0:
        return "running as another user needs root (setpriv, unshare)"
    for tool in ("setpriv", "unshare", "mount"):
        if shutil.which(tool) is None:
            return f"{tool} is not installed"
    try:
        pwd.getpwnam(ACCOUNT)
    except KeyError:
        return f"no account {ACCOUNT!r}"
    return None


def account() -> pwd.struct_passwd:
    """The other user's account."""
    return pwd.getpwnam(ACCOUNT)


def open_folder(path: Path, owner: bool = False) -> Path:
    """``path`` as a folder others can enter (made if missing), theirs if ``owner``."""
    path.mkdir(parents=True, exist_ok=True)
    path.chmod(0o755)
    if owner:
        os.chown(path, account().pw_uid, account().pw_gid)
    return path


def unpacked(archive: Path, folder: Path) -> Path:
    """``archive`` unpacked into ``folder`` with ``unzip`` by this (root) process, its folders
    open to others as with a umask of 022 (the files keep the archive's modes)."""
    subprocess.run(["unzip", "-q", str(archive), "-d", str(folder)], check=True)
    for path in [folder, *folder.rglob("*")]:
        if path.is_dir():
            path.chmod(0o755)
    return folder


def _closed_folders(path: Path) -> list[tuple[Path, Path]]:
    """The folders on the way to ``path`` that others cannot enter, top down, each with its
    child on that way."""
    path = path.resolve()
    way = [*path.parents[::-1], path]
    return [(parent, child) for parent, child in zip(way[:-1], way[1:], strict=True)
            if not parent.stat().st_mode & stat.S_IXOTH]


def _openings(paths: Sequence[Path], stage: Path) -> list[str]:
    """Shell commands that make every one of ``paths`` reachable (see the module's text): each
    closed folder, from the top down, is covered once, and every needed child bound back."""
    children: dict[Path, list[Path]] = {}
    for path in paths:
        for folder, child in _closed_folders(Path(path)):
            if child not in children.setdefault(folder, []):
                children[folder].append(child)
    commands: list[str] = []
    for number, folder in enumerate(sorted(children, key=lambda f: len(f.parts))):
        kept = []
        for index, child in enumerate(children[folder]):
            keep = stage / f"{number}_{index}"
            keep.mkdir()
            kept.append((shlex.quote(str(child)), shlex.quote(str(keep))))
        commands += [f"mount --bind {child} {keep}" for child, keep in kept]
        commands.append(f"mount -t tmpfs -o mode=755 tmpfs {shlex.quote(str(folder))}")
        commands += [f"mkdir -p {child} && mount --bind {keep} {child}" for child, keep in kept]
    return commands


def run_as_other_user(command: Sequence[str], reachable: Sequence[str | Path],
                      env: Mapping[str, str], timeout: float = 600.0
                      ) -> subprocess.CompletedProcess:
    """Run ``command`` as :data:`ACCOUNT` with exactly the environment ``env``.

    Parameters
    ----------
    command : sequence of str
        The program and its arguments.
    reachable : sequence of str or Path
        Paths the command needs to reach (a Python installation, the command itself); folders
        closed to others on the way are opened as the module's text says.
    env : mapping of str to str
        The command's whole environment.
    timeout : float
        Seconds before the run is killed.
    """
    user = account()
    with tempfile.TemporaryDirectory(prefix="panfmu_other_") as stage:
        script = ["set -e", *_openings([Path(p) for p in reachable], Path(stage)),
                  "exec " + shlex.join(["setpriv", f"--reuid={user.pw_uid}",
                                        f"--regid={user.pw_gid}", "--clear-groups", "--",
                                        "env", "-i", *(f"{k}={v}" for k, v in env.items()),
                                        *command])]
        return subprocess.run(["unshare", "-m", "--propagation", "private", "sh", "-c",
                               "\n".join(script)], capture_output=True, text=True,
                              timeout=timeout, check=False)
