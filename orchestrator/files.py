"""Result files written atomically (a temporary file in the same folder, then a rename), so
a reader never sees a half-written file, and result folders held by one run at a time.
Shared by the studies and the command line; imports nothing of the orchestrator.

The security rules on what is written (docs/design.md, "Security rules") live here once:
only regular files are ever replaced (`atomic_write` refuses a device, FIFO, socket, folder
or symbolic link at the target, `check_output` says so before any work), a file the user
names that is not the project's own is replaced only with --force (`check_output` with an
`ours` test such as `has_mark`), and folders that code or caches run from are private to this
user (`private_folder`)."""
from __future__ import annotations

import json
import math
import os
import stat
import uuid
from contextlib import suppress
from datetime import datetime
from pathlib import Path

from stretcher_fmi.errors import InputError, WriteError


# What the project writes into the files it makes (a PNG's Software text, a PDF's or SVG's
# Creator, an .ssp's zip comment), so that a later run knows the file is its own.
MARK = "stretcher-fmi"
_MARK_SCAN = 64 << 20  # a file larger than this is not searched for the mark (never ours)


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISLNK, "a symbolic link"), (stat.S_ISDIR, "a folder"),
                       (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device")):
        if test(mode):
            return name
    return "not a regular file"


def not_regular(path: Path) -> str | None:
    """What is at `path` if it is anything but a regular file ('a FIFO', 'a symbolic link',
    ...); None when nothing is there or a regular file is."""
    try:
        mode = os.lstat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):  # nothing there (the caller says why not)
        return None
    except OSError as exc:
        return f"unreadable ({exc.strerror or exc})"
    return None if stat.S_ISREG(mode) else _kind(mode)


def has_mark(path: Path, mark: str = MARK) -> bool:
    """Whether the regular file at `path` carries the project's mark (written by it)."""
    try:
        if os.lstat(path).st_size > _MARK_SCAN:
            return False
        with open(path, "rb") as fh:
            return mark.encode() in fh.read()
    except OSError:
        return False


def check_output(path: Path, label: str, *, ours=None, force: bool = False,
                 names: tuple[str, ...] = ()) -> Path:
    """A file a command is to write, checked before any work: only a regular file is ever
    replaced (a device, FIFO, socket, folder or symbolic link there is refused), and an
    existing file that `ours(path)` does not recognise as the project's own is replaced only
    with `force`. Every refusal is a one-line InputError naming `label`.

    Parameters
    ----------
    path : Path
    label : str
        How the message names the file, e.g. '--plot x.png'.
    ours : callable, optional
        ``ours(path) -> bool`` for an existing regular file; None: any regular file may go.
    force : bool
    names : tuple of str
        The parameters the label names.

    Returns
    -------
    Path
    """
    path = Path(path)
    what = not_regular(path)
    if what:
        raise InputError(f"{label}: {path} is {what}; only a regular file is replaced (give "
                         f"another path)", names=names)
    if ours is not None and not force and path.exists() and not ours(path):
        raise InputError(f"{label}: {path} exists and was not written by stretcher-fmi; give "
                         f"force to replace it, or another path", names=tuple(names) + ("force",))
    return path


def atomic_write(path: Path, write) -> Path:
    """Call ``write(tmp_path)`` and move the result onto ``path``. The temporary name is
    unique to this process and call, so concurrent writers never share one. Only a regular
    file (or nothing) at `path` is replaced: anything else is an InputError, and the
    target is checked again just before the rename."""
    path = Path(path)
    check_output(path, "cannot write")  # before anything is written
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write(tmp)
        check_output(path, "cannot write")
        os.replace(tmp, path)
    except WriteError:
        raise
    except OSError as exc:  # a full disk is a failed run naming the file, not bad input
        raise WriteError(f"cannot write {path}: {exc.strerror or exc}") from exc
    finally:
        with suppress(OSError):
            if tmp.exists():
                tmp.unlink()
    return path


def _clean(obj):
    """JSON without NaN/inf (they become null)."""
    import numpy as np
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def to_json(obj) -> str:
    return json.dumps(_clean(obj), indent=2)


def write_json(path: Path, obj) -> Path:
    return atomic_write(path, lambda p: p.write_text(to_json(obj) + "\n"))


def csv_header(columns: list[str]) -> str:
    """One CSV header line, each name quoted where RFC 4180 needs it (a comma, a quote, a
    line break): a name from a user's FMU cannot shift the columns."""
    import csv
    import io
    buf = io.StringIO()
    csv.writer(buf, lineterminator="").writerow(
        [" ".join(str(c).splitlines()) for c in columns])  # a header stays one line
    return buf.getvalue()


def write_csv(path: Path, columns: list[str], data) -> Path:
    import numpy as np

    def write(p):
        np.savetxt(p, data, delimiter=",", header=csv_header(columns), comments="", fmt="%.9g")
    return atomic_write(path, write)


_FIGURE_MARK_KEY = {"png": "Software", "pdf": "Creator", "svg": "Creator", "ps": "Creator",
                    "eps": "Creator"}


def figure_bytes(fig, fmt: str = "png") -> bytes:
    """The figure as the bytes of a `fmt` file, marked as the project's (`has_mark`) where
    the format holds metadata."""
    import io
    fmt = fmt.lower()
    key = _FIGURE_MARK_KEY.get(fmt)
    meta = {"metadata": {key: MARK}} if key else {}
    # zlib level 3: a third faster than PIL's 6, the same size for plots (mostly white)
    extra = {"pil_kwargs": {"compress_level": 3}} if fmt == "png" else {}
    buf = io.BytesIO()
    fig.savefig(buf, dpi=110, format=fmt, **extra, **meta)
    return buf.getvalue()


def write_bytes(path: Path, data: bytes) -> Path:
    return atomic_write(path, lambda p: p.write_bytes(data))


def write_figure(path: Path, fig) -> Path:
    """The figure written atomically (`figure_bytes`, in the format its suffix names)."""
    out = write_bytes(path, figure_bytes(fig, Path(path).suffix.lstrip(".") or "png"))
    import sys
    plt = sys.modules.get("matplotlib.pyplot")  # a figure made without pyplot: nothing to close
    if plt is not None:
        plt.close(fig)
    return out


def private_folder(path: Path) -> Path:
    """`path` as a folder private to this user: created with mode 0700 (its missing parents
    as usual), and, whether new or found, owned by this user and not writable by group or
    others (a symbolic link is followed, and the folder it leads to is what is checked).
    Raises OSError (PermissionError with the reason) when it cannot be made so.

    Parameters
    ----------
    path : Path

    Returns
    -------
    Path
    """
    path = Path(path)
    if not path.is_absolute():
        raise PermissionError(f"{path} is a relative path")
    path.parent.mkdir(parents=True, exist_ok=True)
    try:  # no one else may swap it: its parent is ours or root's, closed or sticky (/tmp)
        st = os.stat(path.parent)
    except OSError as exc:
        raise PermissionError(f"{path.parent} cannot be read ({exc.strerror or exc})") from None
    if st.st_uid not in (os.geteuid(), 0):
        raise PermissionError(f"{path.parent} belongs to another user (uid {st.st_uid})")
    if st.st_mode & 0o022 and not st.st_mode & stat.S_ISVTX:
        raise PermissionError(f"{path.parent} is writable by {_who(st.st_mode)} (mode "
                              f"{stat.S_IMODE(st.st_mode):04o})")
    with suppress(FileExistsError):  # an existing folder is checked below like a new one
        os.mkdir(path, 0o700)
    why = foreign(path)
    if why:
        raise PermissionError(f"{path} {why}")
    return path


def _who(mode: int) -> str:
    return {0o022: "group and others", 0o020: "group", 0o002: "others"}[mode & 0o022]


def foreign(path: Path) -> str | None:
    """Why the folder at `path` is not this user's own to run code from (None: it is):
    another owner, writable by group or others, or not a folder."""
    try:
        st = os.stat(path)
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    if not stat.S_ISDIR(st.st_mode):
        return "is not a folder"
    if st.st_uid != os.geteuid():
        return f"belongs to another user (uid {st.st_uid})"
    if st.st_mode & 0o022:
        return f"is writable by {_who(st.st_mode)} (mode {stat.S_IMODE(st.st_mode):04o})"
    return None


def make_folder(path: Path, label: str, names: tuple[str, ...] = ()) -> Path:
    """``mkdir -p path``; every failure is an InputError naming `label` (e.g. 'out X', with
    names ('out',): the parameters the label names)."""
    try:
        Path(path).mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise InputError(f"{label}: not a folder (a file of that name, or one on its path, "
                         f"exists)", names=names) from None
    except OSError as exc:
        raise InputError(f"{label}: cannot create the folder: {exc.strerror or exc}",
                         names=names) from None
    return Path(path)


class ResultFolder:
    """The output folder of one command: created (a new, unique ``runs/<kind-stamp>`` when
    none is given), held by this process alone (a lock file naming its pid; a folder that a
    live run holds is refused, one whose holder died is taken over), and cleared of the
    files an earlier run left there, so it holds the files of exactly one run. `file(name)`
    is the path of a result file; `release()` (also called for every held folder when the
    command ends, see `release_all`) leaves the list of files this run wrote
    (`.stretcher-fmi-files`) for the next run to clear and drops the lock. Every problem is
    an InputError before any work."""

    LOCK = ".stretcher-fmi.lock"
    MANIFEST = ".stretcher-fmi-files"

    def __init__(self, path: Path | None, kind: str = "", owned: tuple = (), keep: tuple = ()):
        self.path = Path(path) if path is not None else None
        self.kind, self.owned = kind, tuple(owned)
        self.keep = {Path(k).name for k in keep if k}  # files of an earlier run to keep (a checkpoint)
        self._locked = False
        self._since = 0.0
        self._created = False  # this run made the folder: an empty one is removed again
        self._new_parents: list[Path] = []  # and the folders above it that it made

    def claim(self) -> "ResultFolder":
        import time
        self.path = self._create()
        for name in self.owned:  # a FIFO, device or link where a result file goes: refused
            check_output(self.path / name, f"out {self.path}", names=("out",))
        self._since = time.time() - 1.0  # file times may lag the clock a little
        lock = self.path / self.LOCK
        for _ in range(2):
            try:
                fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                holder = _pid_in(lock)
                if holder is None and _age(lock) < 10.0:  # just created, pid not yet written
                    raise InputError(f"{self.path} is being written by another run; choose "
                                     f"another out or wait for it", names=("out",)) from None
                if holder is not None and holder != os.getpid() and _alive(holder):
                    raise InputError(f"{self.path} is being written by another run (process "
                                     f"{holder}); choose another out or wait for it",
                                     names=("out",)) from None
                lock.unlink(missing_ok=True)  # its holder is gone: a stale lock
                continue
            except OSError as exc:
                raise InputError(f"cannot write into the output folder {self.path}: "
                                 f"{exc.strerror or exc}") from None
            with os.fdopen(fd, "w") as fh:
                fh.write(f"{os.getpid()}\n")
            self._locked = True
            _HELD.append(self)
            break
        else:
            raise InputError(f"cannot lock the output folder {self.path}")
        self._clear_earlier_run()
        return self

    def _create(self) -> Path:
        if self.path is None:  # a new folder for this run, never one another run made
            stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
            base = Path("runs") / (f"{self.kind}-{stamp}" if self.kind else stamp)
            for n in range(1, 1000):
                candidate = base if n == 1 else base.with_name(f"{base.name}-{n}")
                try:
                    self._new_parents = [d for d in candidate.parents if not d.exists()]
                    candidate.mkdir(parents=True)
                    self._created = True
                    return candidate
                except FileExistsError:
                    continue
                except OSError as exc:
                    raise InputError(f"cannot create the output folder {candidate}: "
                                     f"{exc.strerror or exc}") from None
            raise InputError(f"no free output folder name beside {base}")
        self._created = not self.path.exists()
        self._new_parents = [d for d in self.path.parents if not d.exists()]
        return make_folder(self.path, f"out {self.path}", names=("out",))

    def _clear_earlier_run(self) -> None:
        names = set(self.owned)
        manifest = self.path / self.MANIFEST
        with suppress(OSError, UnicodeDecodeError):  # no readable list: the command's own names
            names |= {n for n in manifest.read_text().split("\n") if n and "/" not in n}
        for name in (names - self.keep) | {self.MANIFEST}:
            target = self.path / name
            try:
                if target.is_file() or target.is_symlink():
                    target.unlink()
            except OSError as exc:
                raise InputError(f"cannot remove {target}, left by an earlier run: "
                                 f"{exc.strerror or exc}") from None

    def file(self, name: str) -> Path:
        return self.path / name

    def release(self) -> None:
        if not self._locked:
            return
        try:
            mine = sorted(p.name for p in self.path.iterdir() if p.is_file()
                          and not p.name.startswith(".") and p.stat().st_mtime >= self._since)
            if mine or not self._created:
                text = "".join(f"{n}\n" for n in mine)
                atomic_write(self.path / self.MANIFEST, lambda p: p.write_text(text))
        except OSError:
            mine = True  # the folder went away, or cannot be read: leave it as it is
        finally:
            (self.path / self.LOCK).unlink(missing_ok=True)
            if not mine and self._created:  # nothing written (an error, a Ctrl-C): no trace
                for folder in [self.path, *self._new_parents]:  # innermost first
                    try:
                        folder.rmdir()
                    except OSError:
                        break
            self._locked = False
            if self in _HELD:
                _HELD.remove(self)

    def __enter__(self) -> "ResultFolder":
        return self.claim()

    def __exit__(self, *exc) -> None:
        self.release()


_HELD: list[ResultFolder] = []


def release_all() -> None:
    """Release every folder this process still holds (the end of a command, however it ends)."""
    for folder in list(_HELD):
        folder.release()


def _pid_in(lock: Path) -> int | None:
    try:
        return int(lock.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


def _age(path: Path) -> float:
    import time
    try:
        return time.time() - path.stat().st_mtime
    except OSError:
        return float("inf")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


# ---- the layout version of the JSON files the commands write ----------------------------
# summary.json, compare.json, shock.json, rig.json, identify.json, optimize.json, study.json:
# each holds "schema_version": SCHEMA_VERSION first. It is raised when a key is removed,
# renamed or changes its meaning or unit; new keys leave it unchanged.
SCHEMA_VERSION = 1


def versioned(obj: dict) -> dict:
    """`obj` with ``schema_version`` as its first key."""
    return {"schema_version": SCHEMA_VERSION, **{k: v for k, v in obj.items()
                                                  if k != "schema_version"}}
