"""What an archive (.ssp, .fmu) and the references inside it may name: the rules of
docs/design.md "Security rules" for reading, kept here once.

- a member name is a plain relative path: no leading '/', no drive or device (':'), no
  backslash, no '..' or empty part, no control character; zipfile would silently rewrite
  such names and fmpy raises on them, so they are refused in one line before anything is
  unpacked;
- every member is at most `MEMBER_CAP` bytes unpacked and the archive `TOTAL_CAP` in all
  (declared sizes, checked before unpacking; zipfile stops reading a member at its declared
  size, so a member cannot unpack to more);
- a reference inside the archive (an .ssv `source=`, a component's `source=`) resolves inside
  the folder it was unpacked to, to a regular file (never a FIFO or device, which would
  hang or read without end);
- a component's name, which becomes a file name and a column prefix, is a plain name.
"""
from __future__ import annotations

import os
import re
import shutil
import stat
import zipfile
from pathlib import Path, PurePosixPath

from stretcher_fmi.errors import InputError

MEMBER_CAP = 256 << 20      # bytes: far above any FMU of this project (~1.2 MB)
TOTAL_CAP = 1 << 30         # bytes, all members together
MAX_MEMBERS = 20000
REFERENCE_CAP = 64 << 20    # bytes: an .ssv or .ssd read from a folder
NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_-]{0,63}\Z")


def _mib(n: int) -> str:
    return f"{n / (1 << 20):g} MiB"


def member_problem(name: str) -> str | None:
    """Why a zip member name is refused (None: a plain relative path)."""
    if not name:
        return "an empty name"
    if name.startswith("/"):
        return "an absolute path"
    if "\\" in name:
        return "a backslash (paths in an archive use '/')"
    if ":" in name:
        return "a drive or device letter (':')"
    if any(ord(c) < 32 or ord(c) == 127 for c in name):
        return "a control character"
    parts = name.rstrip("/").split("/")
    if any(p in ("", ".", "..") for p in parts):
        return "a '..', '.' or empty path part"
    return None


def check_members(zf: zipfile.ZipFile, label: str) -> list[zipfile.ZipInfo]:
    """Every member of `zf` checked by the rules above, before anything is unpacked.

    Parameters
    ----------
    zf : zipfile.ZipFile
    label : str
        The archive as the message names it (its path).

    Returns
    -------
    list of zipfile.ZipInfo
    """
    infos = zf.infolist()
    if len(infos) > MAX_MEMBERS:
        raise InputError(f"{len(infos)} members, more than the {MAX_MEMBERS} an archive may "
                         f"hold", source=label)
    total = 0
    for info in infos:
        why = member_problem(info.filename)
        if why:
            raise InputError(f"member {info.filename!r} is refused: its name has {why}",
                             source=label)
        if info.file_size > MEMBER_CAP:
            raise InputError(f"member {info.filename} unpacks to {_mib(info.file_size)}, more "
                             f"than the {_mib(MEMBER_CAP)} a member may hold", source=label)
        total += info.file_size
    if total > TOTAL_CAP:
        raise InputError(f"the members unpack to {_mib(total)}, more than the "
                         f"{_mib(TOTAL_CAP)} an archive may hold", source=label)
    return infos


def extract_checked(zf: zipfile.ZipFile, dest: Path, label: str) -> Path:
    """Unpack `zf` into the folder `dest` after `check_members`; members are written as
    regular files (a symbolic-link member is not made a link).

    Parameters
    ----------
    zf : zipfile.ZipFile
    dest : Path
    label : str

    Returns
    -------
    Path
    """
    dest = Path(dest)
    for info in check_members(zf, label):
        target = dest.joinpath(*PurePosixPath(info.filename).parts)
        if info.is_dir():
            target.mkdir(parents=True, exist_ok=True)
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        with zf.open(info) as src, open(target, "wb") as dst:
            shutil.copyfileobj(src, dst, 1 << 20)
        if info.external_attr >> 16 & 0o111:  # keep the executable bit (shared libraries)
            os.chmod(target, 0o755)
    return dest


def check_name(name: str, what: str, source: str) -> str:
    """A component name: letters, digits, '_' and '-', starting with a letter or '_', at most
    64 characters (it becomes a file name in an archive and the prefix of result columns)."""
    if not isinstance(name, str) or not NAME.match(name):
        raise InputError(f"{what} {name!r} is not a plain name (letters, digits, '_' and '-', "
                         f"starting with a letter or '_', at most 64 characters)", source=source)
    return name


def inside(base: Path, reference: str, what: str, source: str, cap: int = REFERENCE_CAP) -> Path:
    """The file a reference inside an archive (or a system folder) names: a relative path
    that stays inside `base` and leads to a regular file of at most `cap` bytes.

    Parameters
    ----------
    base : Path
        The folder the references are relative to.
    reference : str
    what : str
        What the message calls the reference, e.g. "component 'Road': parameter binding".
    source : str
        The file the reference is in.
    cap : int

    Returns
    -------
    Path
    """
    why = member_problem(reference)
    if reference.startswith("file:") or "://" in reference:
        why = "a URI scheme"
    if why:
        raise InputError(f"{what} {reference!r} is refused: it has {why}; it must name a file "
                         f"inside the archive", source=source)
    path = Path(base).joinpath(*PurePosixPath(reference).parts)
    try:
        real, root = path.resolve(), Path(base).resolve()
    except (OSError, RuntimeError) as exc:
        raise InputError(f"{what} {reference!r} cannot be resolved ({exc})", source=source) from None
    if real != root and root not in real.parents:
        raise InputError(f"{what} {reference!r} leads outside the archive (a link to "
                         f"{real}); it must name a file inside it", source=source)
    try:
        st = os.stat(real)
    except FileNotFoundError:
        return path  # the reader says what is missing
    except OSError as exc:
        raise InputError(f"{what} {reference!r}: {exc.strerror or exc}", source=source) from None
    if not stat.S_ISREG(st.st_mode):
        from ..files import not_regular
        raise InputError(f"{what} {reference!r} is {not_regular(real) or 'not a regular file'}, "
                         f"not a regular file", source=source)
    if st.st_size > cap:
        raise InputError(f"{what} {reference!r} holds {_mib(st.st_size)}, more than the "
                         f"{_mib(cap)} it may", source=source)
    return path
