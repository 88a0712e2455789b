"""Fuzzing the loaders with hypothesis: random CSV contents (comfort.read_signal_csv,
road_csv.load_axle_csv), random --set overrides (scenario.prepare: parameters_for and the
components' own setup), random SSP edits (.ssd/.ssv XML mutations for system.read_ssd and
scenario.prepare, archive edits for sspfile.load_ssp_with_fmus). The outcome is always a
result or a clean InputError (a one-line StretcherError), never another exception; every
example has a deadline, so a hang fails too. No FMU is loaded here.
"""
import copy
import io
import itertools
import math
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orchestrator.cosim.scenario import Scenario, prepare
from orchestrator.cosim.ssp_archive import load_ssp_with_fmus
from orchestrator.cosim.system import SYSTEM_DIR, read_ssd
from stretcher_fmi.comfort import read_signal_csv
from stretcher_fmi.errors import InputError, StretcherError
from stretcher_fmi.road_csv import load_axle_csv

FUZZ = settings(max_examples=60, deadline=5000, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
_TMP = Path(tempfile.mkdtemp(prefix="sfmi_fuzz_"))
_COUNTER = itertools.count()


def fresh(suffix):
    """A new file name per example (some loaders cache by path)."""
    return _TMP / f"f{next(_COUNTER)}{suffix}"


def clean(fn):
    """Call fn(); a result or a clean one-line error is fine, anything else fails."""
    try:
        return fn()
    except StretcherError as exc:
        assert isinstance(exc, InputError), f"{type(exc).__name__}: {exc}"
        msg = exc.one_line()
        assert msg and "\n" not in msg and "Traceback" not in msg
        return exc


# ---- CSV contents ---------------------------------------------------------------------------
NUM = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64).map(repr),
                st.integers(-10 ** 6, 10 ** 6).map(str),
                st.sampled_from(["", " ", "nan", "inf", "-inf", "1e999", "0x10", "1,5", "abc",
                                 '"3"', "1e-320", "--1", "+.5", "١٢"]))
NAMES = st.sampled_from(["time", "t", "time_s", "seconds", "pelvis_az", "head_az", "deck_az",
                         "fl", "fr", "rl", "rr", "acc_fl [m/s2]", "z-rr", "x", "", "time", "fl"])
SEP = st.sampled_from([",", ";", "\t", " ", ", "])


@st.composite
def csv_text(draw):
    """A CSV file: a header of plausible and broken names, n rows of a uniform time column
    and sines, then up to four edits (a cell replaced, a row cut short or dropped, a time
    repeated), comments and blank lines. Few draws, so failures shrink quickly."""
    sep = draw(SEP)
    header = draw(st.lists(NAMES, min_size=1, max_size=6))
    n = draw(st.integers(0, 400))
    dt = draw(st.sampled_from([0.01, 0.001, 0.005, 1.0, 1e-9]))
    rows = [[f"{k * dt:.9g}" if h in ("time", "t", "time_s", "seconds")
             else f"{math.sin(0.1 * k + j):.6f}" for j, h in enumerate(header)] for k in range(n)]
    for _ in range(draw(st.integers(0, 4))):
        if not rows:
            break
        k = draw(st.integers(0, len(rows) - 1))
        op = draw(st.sampled_from(["cell", "short", "drop", "repeat"]))
        if op == "cell":
            if rows[k]:
                rows[k][draw(st.integers(0, len(rows[k]) - 1))] = draw(NUM)
        elif op == "short":
            rows[k] = rows[k][:-1]
        elif op == "drop":
            del rows[k]
        elif k:
            rows[k] = list(rows[k - 1])
    lines = [sep.join(header)] + [sep.join(r) for r in rows]
    if draw(st.booleans()):
        lines.insert(draw(st.integers(0, len(lines))), draw(st.sampled_from(["# comment", "", "   "])))
    return "\n".join(lines) + draw(st.sampled_from(["", "\n", "\r\n"]))


RAW = st.one_of(st.binary(max_size=400), st.text(max_size=400).map(str.encode))


@FUZZ
@given(text=csv_text(), raw=RAW, use_raw=st.booleans(),
       fs=st.one_of(st.none(), st.sampled_from([100.0, 1000.0, 0.0, -1.0, math.nan, math.inf, 1e-300])),
       f_low=st.sampled_from([0.5, 1.0, 10.0, 40.0]),
       columns=st.one_of(st.none(), st.lists(NAMES, max_size=3)))
def test_signal_csv_gives_a_table_or_a_clean_error(text, raw, use_raw, fs, f_low, columns):
    path = fresh(".csv")
    path.write_bytes(raw if use_raw else text.encode())
    out = clean(lambda: read_signal_csv(path, columns, fs=fs, f_low=f_low))
    if not isinstance(out, Exception):
        assert out.fs > 0 and math.isfinite(out.fs) and out.columns
        for values in out.columns.values():
            assert np.isfinite(values).all() and len(values) == out.n_samples


CHANNELS = ["pelvis_az", "head_az", "deck_az", "deck_ax", "seat_ay", "floor_az"]


@settings(max_examples=40, deadline=5000, derandomize=True, database=None)
@given(names=st.lists(st.sampled_from(CHANNELS), min_size=1, max_size=4, unique=True),
       sep=st.sampled_from([",", ";", "\t"]), dt=st.sampled_from([0.01, 0.005, 0.002]),
       values=st.lists(st.floats(-50, 50, allow_nan=False, width=32), min_size=8, max_size=8),
       comment=st.booleans(), ending=st.sampled_from(["\n", "\r\n"]))
def test_a_well_formed_signal_csv_is_read_as_written(names, sep, dt, values, comment, ending):
    """The other side of the fuzzing above: a valid file is accepted, not refused, and its
    sample rate and values come back as written."""
    n = int(round(12.0 / dt))  # 12 s: long enough for the 1 Hz band asked for
    k = np.arange(n)
    cols = {name: values[j % 8] * np.sin(0.01 * (j + 1) * k) + values[(j + 3) % 8]
            for j, name in enumerate(names)}
    lines = (["# measured on the test track"] if comment else []) + [sep.join(["time", *names])]
    lines += [sep.join([f"{kk * dt:.6f}", *(repr(float(cols[nm][kk])) for nm in names)]) for kk in k]
    path = fresh(".csv")
    path.write_text(ending.join(lines) + ending)
    out = read_signal_csv(path, None, f_low=1.0)
    assert out.fs == pytest.approx(1.0 / dt, rel=1e-9)
    assert list(out.columns) == names and out.n_samples == n
    for name in names:
        np.testing.assert_allclose(out.columns[name], cols[name], rtol=0, atol=1e-12)


@FUZZ
@given(text=csv_text(), raw=RAW, use_raw=st.booleans(),
       kind=st.sampled_from(["acceleration", "displacement", "velocity"]),
       highpass=st.sampled_from([0.3, 5.0, 0.0, -1.0, math.nan, math.inf, 1e-300]))
def test_axle_csv_gives_a_record_or_a_clean_error(text, raw, use_raw, kind, highpass):
    path = fresh(".csv")
    path.write_bytes(raw if use_raw else text.encode())
    out = clean(lambda: load_axle_csv(path, kind, highpass))
    if not isinstance(out, Exception):
        assert out.z.shape[0] == 4 and out.z.shape == out.vz.shape and out.dt > 0
        assert np.isfinite(out.z).all() and np.isfinite(out.vz).all()


# ---- --set overrides --------------------------------------------------------------------------
def _known_names():
    from orchestrator.cosim.components import physics_class
    from orchestrator.cosim.system import default_system
    system = default_system()
    return {inst: [s.name for s in physics_class(el.source).parameter_specs()]
            for inst, el in system.elements.items()}


KNOWN = _known_names()
KEYS = st.one_of(
    st.sampled_from([f"{i}.{p}" for i, ps in KNOWN.items() for p in ps]),
    st.builds(lambda i, p: f"{i}.{p}", st.sampled_from(list(KNOWN) + ["Trolley", "", "road"]),
              st.text(max_size=12)),
    st.text(max_size=20))
VALUES = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                   st.floats(-1e9, 1e9).map(str), st.integers(-10, 10 ** 7).map(str),
                   st.sampled_from(["", "heavy", "1e400", "-0", "0", "1", "3", "nan", "2.5",
                                    "csv:/nonexistent.csv", "/tmp", "  7  "]))


@FUZZ
@given(overrides=st.dictionaries(KEYS, VALUES, max_size=6),
       isolator=st.sampled_from(["WireRope", "Damped", "TwoStage", "SemiActive",
                                 "QuasiZeroStiffness", "SelfLevelling", "LevellingQZS",
                                 "LevelledSemiActive"]),
       road=st.sampled_from(["gravel", "flat", "bump", "B", "H"]))
def test_random_overrides_give_parameters_or_a_clean_error(overrides, isolator, road):
    sc = Scenario(isolator=isolator, road=road, duration=2.0, overrides=overrides)
    out = clean(lambda: prepare(sc))
    if not isinstance(out, Exception):
        system, params = out
        for inst, values in params.items():
            for name, value in values.items():
                assert not isinstance(value, float) or math.isfinite(value), (inst, name)


# ---- SSP edits --------------------------------------------------------------------------------
def _tags(root):
    return sorted({el.tag for el in root.iter()})


@st.composite
def xml_mutations(draw, text):
    """Apply 1-3 random edits to an XML text: delete or rename an attribute, set it to
    another attribute's value, swap an element's name with another's, delete or duplicate
    an element, truncate the document."""
    root = ET.fromstring(text)
    for _ in range(draw(st.integers(1, 3))):
        elements = list(root.iter())
        el = elements[draw(st.integers(0, len(elements) - 1))]
        op = draw(st.sampled_from(["del_attr", "rename_attr", "reuse_value", "swap_tag",
                                   "del_el", "dup_el", "text_value", "truncate", "source"]))
        if op == "source":  # a file reference (FMU or parameter set) pointing elsewhere
            refs = [e for e in elements if "source" in e.attrib]
            if refs:
                el = refs[draw(st.integers(0, len(refs) - 1))]
                el.attrib["source"] = draw(st.sampled_from(
                    ["resources", "..", "/", "resources/Road.fmu", "resources/Vehicle.ssv",
                     "resources/missing.ssv", "", "stretcher.ssd", "resources/Damped.fmu"]))
            continue
        attrs = sorted(el.attrib)
        if op in ("del_attr", "rename_attr", "reuse_value", "text_value") and attrs:
            name = draw(st.sampled_from(attrs))
            if op == "del_attr":
                del el.attrib[name]
            elif op == "rename_attr":
                el.attrib[draw(st.sampled_from(["nam", "Name", "source", "value", "factor", "x"]))] = el.attrib.pop(name)
            elif op == "reuse_value":
                pool = sorted({v for e in elements for v in e.attrib.values()})
                el.attrib[name] = draw(st.sampled_from(pool))
            else:
                el.attrib[name] = draw(st.sampled_from(["", "nan", "-inf", "1e999", "0", "-1", "x.fmu",
                                                        "resources/Missing.fmu", "../..", "resources"]))
        elif op == "swap_tag":
            el.tag = draw(st.sampled_from(_tags(root)))
        elif op in ("del_el", "dup_el"):
            parents = {c: p for p in root.iter() for c in p}
            if el in parents:
                parent = parents[el]
                if op == "del_el":
                    parent.remove(el)
                else:
                    parent.insert(list(parent).index(el), copy.deepcopy(el))
        elif op == "truncate":
            cut = ET.tostring(root, encoding="unicode")
            return cut[: draw(st.integers(0, len(cut)))]
    return ET.tostring(root, encoding="unicode")


SSD_TEXT = (SYSTEM_DIR / "stretcher.ssd").read_text()
SSV_TEXTS = {p.name: p.read_text() for p in (SYSTEM_DIR / "resources").glob("*.ssv")}


def _system_dir(ssd_text, ssv_name=None, ssv_text=None):
    d = fresh("")
    (d / "resources").mkdir(parents=True)
    (d / "stretcher.ssd").write_text(ssd_text)
    for name, text in SSV_TEXTS.items():
        (d / "resources" / name).write_text(ssv_text if name == ssv_name else text)
    return d / "stretcher.ssd"


@FUZZ
@given(data=st.data())
def test_mutated_ssd_gives_a_system_or_a_clean_error(data):
    ssd = _system_dir(data.draw(xml_mutations(SSD_TEXT)))
    out = clean(lambda: read_ssd(ssd))
    if not isinstance(out, Exception):
        clean(lambda: prepare(Scenario(isolator=None, duration=2.0, system_file=str(ssd))))


@FUZZ
@given(data=st.data(), name=st.sampled_from(sorted(SSV_TEXTS)))
def test_mutated_ssv_gives_parameters_or_a_clean_error(data, name):
    ssd = _system_dir(SSD_TEXT, name, data.draw(xml_mutations(SSV_TEXTS[name])))
    clean(lambda: prepare(Scenario(isolator=None, duration=2.0, system_file=str(ssd))))


def _base_archive(cache={}):
    """A small .ssp: the shipped .ssd and .ssv files and stand-in (empty) FMU members; the
    loader only checks that the FMUs are there."""
    if "blob" not in cache:
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as zf:
            zf.writestr("SystemStructure.ssd", SSD_TEXT)
            for name, text in SSV_TEXTS.items():
                zf.writestr(f"resources/{name}", text)
            for source in ("Road", "Vehicle", "WireRope", "Occupant"):
                zf.writestr(f"resources/{source}.fmu", b"PK\x05\x06" + bytes(18))
        cache["blob"] = buf.getvalue()
    return cache["blob"]


@settings(FUZZ, max_examples=40)
@given(data=st.data())
def test_edited_archive_gives_a_system_or_a_clean_error(data):
    src = zipfile.ZipFile(io.BytesIO(_base_archive()))
    names = src.namelist()
    drop = set(data.draw(st.lists(st.sampled_from(names), max_size=2)))
    path = fresh(".ssp")
    with zipfile.ZipFile(path, "w") as zf:
        for name in names:
            if name in drop:
                continue
            blob = src.read(name)
            if name.endswith((".ssd", ".ssv")) and data.draw(st.integers(0, 3)) == 0:
                blob = data.draw(xml_mutations(blob.decode())).encode()
            zf.writestr(data.draw(st.sampled_from([name, name, name.upper(), "x/" + name])), blob)
    if data.draw(st.integers(0, 5)) == 0:  # a damaged archive
        raw = bytearray(path.read_bytes())
        raw[data.draw(st.integers(0, len(raw) - 1))] ^= 0xFF
        path.write_bytes(bytes(raw))
    out = clean(lambda: load_ssp_with_fmus(path))
    if not isinstance(out, Exception):
        system, fmus = out
        assert {el.source for el in system.elements.values()} <= set(fmus)


def teardown_module(module):
    shutil.rmtree(_TMP, ignore_errors=True)
