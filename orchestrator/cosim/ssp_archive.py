"""SSP archives (.ssp = zip of SystemStructure.ssd + resources/*.fmu + resources/*.ssv)."""
from __future__ import annotations

import os
import shutil
import tempfile
import zipfile
import zlib
from pathlib import Path

from stretcher_fmi.errors import InputError

from .system import PARAMETER_SET, System, read_ssd, write_ssd, write_ssv

_LOADED: dict[str, tuple] = {}
# what reading a damaged zip raises (an unknown compression method included)
ZIP_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError, ValueError)


def remove_extracted() -> None:
    """Remove the folders the archives of this process were unpacked into (called when a
    command ends; the FMUs loaded from them stay usable while the process lives)."""
    for _, _, folder in _LOADED.values():
        shutil.rmtree(folder, ignore_errors=True)
    _LOADED.clear()


def load_ssp(path: Path) -> System:
    """Parameters
    ----------
    path : Path
        An .ssp archive or a bare .ssd.

    Returns
    -------
    System
    """
    return load_ssp_with_fmus(path)[0]


def load_ssp_with_fmus(path: Path) -> tuple[System, dict[str, Path]]:
    """Read an .ssp (or a bare .ssd); return the system and the FMUs it ships.

    Parameters
    ----------
    path : Path

    Returns
    -------
    (System, dict of str to Path)
        The system, and source name -> FMU file (unpacked) for the FMUs in the archive.

    Raises
    ------
    InputError
        A missing or unreadable file.
    """
    path = Path(path)
    if not path.exists():
        raise InputError("system file not found", source=str(path))
    if path.suffix == ".ssd":
        system = read_ssd(path)
        fmus = {p.stem: p for p in (path.parent / "resources").glob("*.fmu")}
        return system, fmus
    key = str(path.resolve())
    if key in _LOADED:
        return _LOADED[key][0].copy(), dict(_LOADED[key][1])
    if not zipfile.is_zipfile(path):
        raise InputError("not an SSP archive (zip with SystemStructure.ssd)", source=str(path))
    tmp = Path(tempfile.mkdtemp(prefix="sfmi_ssp_"))
    try:
        with zipfile.ZipFile(path) as zf:
            if "SystemStructure.ssd" not in zf.namelist():
                raise InputError("SSP archive has no SystemStructure.ssd", source=str(path))
            zf.extractall(tmp)
    except ZIP_ERRORS as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise InputError(f"damaged SSP archive ({exc})", source=str(path)) from None
    try:
        system = read_ssd(tmp / "SystemStructure.ssd")
        fmus = {p.stem: p for p in (tmp / "resources").glob("*.fmu")}
        for el in system.elements.values():
            if el.source not in fmus:
                raise InputError(f"component '{el.name}' needs resources/{el.source}.fmu, which "
                                 f"the archive does not contain", source=str(path))
            _check_fmu_archive(fmus[el.source], path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _LOADED[key] = (system, fmus, tmp)
    return system.copy(), dict(fmus)


def _check_fmu_archive(fmu: Path, ssp: Path) -> None:
    """An FMU inside the archive that is no readable zip (truncated, emptied) is bad input."""
    try:
        with zipfile.ZipFile(fmu) as zf:
            bad = zf.testzip()
            if "modelDescription.xml" not in zf.namelist():
                raise InputError(f"resources/{fmu.name} has no modelDescription.xml", source=str(ssp))
    except ZIP_ERRORS + (OSError,) as exc:
        raise InputError(f"resources/{fmu.name} is damaged ({type(exc).__name__}: {exc})",
                         source=str(ssp)) from None
    if bad is not None:
        raise InputError(f"resources/{fmu.name} is damaged (bad CRC in {bad})", source=str(ssp))


def check_target(out: Path) -> Path:
    """The path an .ssp is to be written to, checked before any work (nothing is created).

    Parameters
    ----------
    out : Path

    Returns
    -------
    Path
    """
    import os
    out = Path(out)
    if out.suffix != ".ssp":
        raise InputError(f"output file must end in .ssp, got '{out.name}'")
    if out.is_dir():
        raise InputError(f"{out} is a folder; give the archive's file name")
    base = next(d for d in out.absolute().parents if d.exists())  # "/" exists
    if not base.is_dir():
        raise InputError(f"the folder of {out}: not a folder (a file of that name, or one on "
                         f"its path, exists)")
    if not os.access(base, os.W_OK | os.X_OK):
        raise InputError(f"the folder of {out}: cannot create the folder: {base} is not writable")
    return out


def write_ssp(system: System, parameters: dict[str, dict], fmu_paths: dict[str, Path], out: Path,
              connector_types=None) -> Path:
    """Write the whole system as one .ssp archive, atomically.

    Parameters
    ----------
    system : System
    parameters : dict of str to dict
        Parameter values per instance (the .ssv files).
    fmu_paths : dict of str to Path
        The FMU of each element source (put in resources/).
    out : Path
        The .ssp file.
    connector_types : callable, optional
        As for `system.write_ssd`.

    Returns
    -------
    Path
        The file written.
    """
    from ..files import make_folder
    out = check_target(out)
    make_folder(out.parent, f"the folder of {out}")
    with tempfile.TemporaryDirectory(prefix="sfmi_export_") as tmp:
        tmp = Path(tmp)
        (tmp / "resources").mkdir()
        write_ssd(system, tmp / "SystemStructure.ssd", connector_types)
        for name, el in system.elements.items():
            write_ssv(PARAMETER_SET, parameters.get(name, {}), tmp / "resources" / f"{name}.ssv")
        partial = out.with_name(f".{out.name}.{os.getpid()}.partial")
        try:
            with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
                zf.write(tmp / "SystemStructure.ssd", "SystemStructure.ssd")
                for name in system.elements:
                    zf.write(tmp / "resources" / f"{name}.ssv", f"resources/{name}.ssv")
                for source in sorted({el.source for el in system.elements.values()}):
                    zf.write(fmu_paths[source], f"resources/{source}.fmu")
            os.replace(partial, out)
        finally:
            partial.unlink(missing_ok=True)
    return out
