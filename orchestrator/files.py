"""Result files written atomically (a temporary file in the same folder, then a rename), so
a reader never sees a half-written file, and result folders held by one run at a time.
Shared by the studies and the command line; imports nothing of the orchestrator."""
from __future__ import annotations

import json
import math
import os
import uuid
from contextlib import suppress
from datetime import datetime
from pathlib import Path

from stretcher_fmi.errors import InputError, WriteError


def atomic_write(path: Path, write) -> Path:
    """Call ``write(tmp_path)`` and move the result onto ``path``. The temporary name is
    unique to this process and call, so concurrent writers never share one."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write(tmp)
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


def write_figure(path: Path, fig) -> Path:
    def write(p):
        fmt = Path(path).suffix.lstrip(".") or "png"
        # zlib level 3: a third faster than PIL's 6, the same size for plots (mostly white)
        extra = {"pil_kwargs": {"compress_level": 3}} if fmt == "png" else {}
        with open(p, "wb") as fh:
            fig.savefig(fh, dpi=110, format=fmt, **extra)
    out = atomic_write(path, write)
    import sys
    plt = sys.modules.get("matplotlib.pyplot")  # a figure made without pyplot: nothing to close
    if plt is not None:
        plt.close(fig)
    return out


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
