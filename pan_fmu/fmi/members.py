"""Members of the archives pan-fmu writes (FMUs and SSPs), readable by every user.

Python's ``zipfile`` gives a member written from bytes the mode 0600, and one written from a file
that file's mode (the umask of whoever made it): an FMU unpacked by one account would then be
unreadable by another (a host running as a service user, a shared install). Every member is
written here with an explicit Unix mode instead, which ``unzip`` and Python's ``zipfile``
restore: 0755 for an FMU's binaries (``binaries/...``), any shared library (``.so``,
``.so.1.0``, ...) and the programs of a ``bin/`` folder (a self-contained FMU's Python), 0644
for the rest.

Examples
--------
>>> member_mode("binaries/linux64/ScalarPlant.so"), member_mode("modelDescription.xml")
(493, 420)
>>> oct(member_mode("resources/python/lib/libpython3.11.so.1.0"))
'0o755'

"""

from __future__ import annotations

import re
import shutil
import stat
import time
import zipfile
from pathlib import Path

__all__ = ["EXECUTABLE", "READABLE", "member_mode", "write_member", "write_file"]

#: the mode of an FMU's binaries and of shared libraries: rwxr-xr-x
EXECUTABLE = 0o755
#: the mode of every other member: rw-r--r--
READABLE = 0o644
_EXECUTABLE = re.compile(r"^binaries/|\.(so(\.\d+)*|dll|dylib)$|(^|/)bin/[^/]+$")
#: ``ZipInfo.create_system`` of Unix, whose mode bits ``unzip`` reads
_UNIX = 3


def member_mode(name: str) -> int:
    """The Unix mode of the archive member called ``name``."""
    if _EXECUTABLE.search(name):
        return EXECUTABLE
    return READABLE


def _info(name: str, date_time: tuple[int, ...], compress_type: int) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name, date_time=date_time)
    info.compress_type = compress_type
    info.create_system = _UNIX
    info.external_attr = (stat.S_IFREG | member_mode(name)) << 16
    return info


def write_member(archive: zipfile.ZipFile, name: str, data: bytes | str, *,
                 compress_type: int = zipfile.ZIP_DEFLATED,
                 date_time: tuple[int, ...] | None = None) -> None:
    """Write ``data`` as member ``name`` of ``archive``, with its :func:`member_mode`.

    Parameters
    ----------
    archive : zipfile.ZipFile
        Open for writing.
    name : str
        The member's name (POSIX separators).
    data : bytes or str
        Its content (a str is written as UTF-8).
    compress_type : int
        ``zipfile.ZIP_DEFLATED`` (default) or ``zipfile.ZIP_STORED``.
    date_time : tuple of int, optional
        The member's time stamp (year, month, day, hour, minute, second); default: now.
    """
    stamp = date_time if date_time is not None else time.localtime()[:6]
    archive.writestr(_info(name, stamp, compress_type), data)


def write_file(archive: zipfile.ZipFile, path: str | Path, name: str, *,
               compress_type: int = zipfile.ZIP_DEFLATED) -> None:
    """Copy the file at ``path`` into ``archive`` as member ``name``, with its
    :func:`member_mode` (whatever the file's own mode) and the file's time stamp."""
    path = Path(path)
    stamp = time.localtime(max(path.stat().st_mtime, 315619200))[:6]  # ZIP times start in 1980
    with path.open("rb") as source, archive.open(_info(name, stamp, compress_type), "w") as target:
        shutil.copyfileobj(source, target, 2**20)
