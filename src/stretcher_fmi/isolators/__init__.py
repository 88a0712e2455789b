"""Isolator variants between the vehicle floor and the stretcher deck (docs/design.md §5).

Every variant has the same ports (``ports.isolator_inputs()`` / ``isolator_outputs()``) and
the same common parameters (``base.common_params``); only the law along each mount's local z
axis and its extra parameters differ. Force laws live in ``elements`` (pure functions).
"""
from .active import ActiveSkyhook
from .adjustable import LevelledSemiActive, LevellingQZS
from .base import IsolatorBase, STATIC_LOAD
from .selflevelling import SelfLevelling
from .qzs import QuasiZeroStiffness
from .variants import Damped, SemiActive, TwoStage, WireRope

VARIANTS = {cls.NAME: cls for cls in
            (WireRope, Damped, TwoStage, SemiActive, QuasiZeroStiffness, SelfLevelling,
             LevellingQZS, LevelledSemiActive, ActiveSkyhook)}

__all__ = ["IsolatorBase", "STATIC_LOAD", "VARIANTS", "WireRope", "Damped", "TwoStage",
           "SemiActive", "QuasiZeroStiffness", "SelfLevelling", "LevellingQZS",
           "LevelledSemiActive", "ActiveSkyhook"]
