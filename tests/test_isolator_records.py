"""Named per-mount records and the one readable output law per isolator variant.

WireRope keeps an unrolled copy of ``IsolatorBase.output_map`` for speed; these tests hold it
bit-equal (float.hex, not approx) to the readable law, and hold every whole-record unpacking
in the isolators package to the records' field order.
"""
import ast
import random
from pathlib import Path

import pytest

from stretcher_fmi.isolators import IsolatorBase, WireRope
from stretcher_fmi.isolators.base import N, Mount
from stretcher_fmi.isolators.variants import _RopeConstants

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "stretcher_fmi" / "isolators"

# softening off / p = 2 (the square-root branch) / p = 3 (the power branch)
BACKBONES = {"linear": {"soft_ratio": 1.0}, "p2": {"soft_ratio": 0.5, "soft_p": 2.0},
             "p3": {"soft_ratio": 0.3, "soft_p": 3.0}}
FRAMES = {"identity": {}, "rotated": {"orient_roll": 20.0, "orient_pitch": -10.0,
                                      "orient_yaw": 35.0, "splay": 1}}
MOUNTS = {"all": {}, "mount 2 and 4 absent": {"mount2_active": 0, "mount4_active": 0}}


def _bits(values):
    return [v.hex() for v in values]


@pytest.mark.parametrize("bw", [0, 1], ids=["bw off", "bw on"])
@pytest.mark.parametrize("backbone", BACKBONES)
@pytest.mark.parametrize("frame", FRAMES)
@pytest.mark.parametrize("mounts", MOUNTS)
@pytest.mark.parametrize("limiter", [1, 0], ids=["limiter", "no limiter"])
def test_wire_rope_fast_path_is_bit_equal_to_the_readable_law(bw, backbone, frame, mounts,
                                                              limiter):
    iso = WireRope(bw_enabled=bw, limiter_enabled=limiter, **BACKBONES[backbone],
                   **FRAMES[frame], **MOUNTS[mounts])
    rng = random.Random(f"{bw}{backbone}{frame}{mounts}{limiter}")
    contacts = 0
    for _ in range(200):
        # ±40 mm relative travel against the 20 mm clearance: about half the mounts on a stop
        u = [rng.uniform(-0.02, 0.02) for _ in range(12 * N)]
        x = [rng.uniform(-0.01, 0.01) for _ in range(3 * N)]
        fast = iso.output_map(0.0, x, u)
        readable = IsolatorBase.output_map(iso, 0.0, x, u)
        assert _bits(fast) == _bits(readable), (u, x)
        contacts += sum(fast[-N:])
    assert (contacts > 0) == bool(limiter)  # the limiter branch was exercised


def test_wire_rope_readable_law_is_not_the_production_one():
    # the bit-equality above compares two different code paths, not one with itself
    assert WireRope.output_map is not IsolatorBase.output_map
    assert IsolatorBase._local_force is None and callable(WireRope._local_force)


def _unpackings(tree):
    """Every tuple target of an assignment or a for loop (flat tuples of names)."""
    for node in ast.walk(tree):
        targets = node.targets if isinstance(node, ast.Assign) else (
            [node.target] if isinstance(node, ast.For) else [])
        for t in targets:
            if isinstance(t, ast.Tuple) and all(isinstance(e, ast.Name) for e in t.elts):
                yield node.lineno, [e.id for e in t.elts]


@pytest.mark.parametrize("record", [Mount, _RopeConstants])
def test_whole_record_unpackings_follow_the_field_order(record):
    """A tuple target as long as a record is an unpacking of it: each name is the field's
    (or the field's with a leading underscore, unused), so that reordering the fields or an
    unpacking cannot shift values silently."""
    fields = list(record._fields)
    assert len({len(Mount._fields), len(_RopeConstants._fields)}) == 2  # lengths tell apart
    found = 0
    for path in sorted(PACKAGE.glob("*.py")):
        for line, names in _unpackings(ast.parse(path.read_text())):
            if len(names) != len(fields):
                continue
            found += 1
            wrong = [(n, f) for n, f in zip(names, fields) if n not in (f, "_" + f)]
            assert not wrong, f"{path.name}:{line} unpacks {record.__name__} as {wrong}"
    assert found >= 1


def test_mount_records_name_the_setup_values():
    iso = WireRope(orient_yaw=90.0, static_load3=300.0, mount2_active=0)
    by_j = {m.j: m for m in iso._mounts}
    assert sorted(by_j) == [0, 2, 3]  # the absent mount has no record
    m = by_j[2]
    assert (m.bi, m.ti, m.W, m.ident) == (12, 6 * N + 12, 300.0, False)
    # yaw 90°: R maps local x to global y
    assert [m.r00, m.r10, m.r20] == pytest.approx([0.0, 1.0, 0.0], abs=1e-15)
    # the spring carries the load: S(D_s) = +W along local z (force on the deck, upwards)
    assert m.gsz == pytest.approx(300.0, rel=1e-12) and m.Dsz < 0.0
    assert m.sgz == pytest.approx(m.Dsz) and m.sgz < 0.0  # sagging
    assert [m.sgx, m.sgy, m.sgz] == list(iso.static_deflection()[2])


def test_every_variant_reads_the_mount_by_name():
    """No integer index into a mount record: m[k] is the shift the records remove."""
    offenders = []
    for path in sorted(PACKAGE.glob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if (isinstance(node, ast.Subscript) and isinstance(node.value, ast.Name)
                    and node.value.id == "m" and isinstance(node.slice, ast.Constant)
                    and isinstance(node.slice.value, int)):
                offenders.append(f"{path.name}:{node.lineno}")
    assert offenders == []
