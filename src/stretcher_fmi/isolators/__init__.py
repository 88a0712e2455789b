"""Isolator variants between the vehicle floor and the stretcher deck (docs/design.md §5).

Every variant has the same ports (``ports.isolator_inputs()`` / ``isolator_outputs()``) and
the same common parameters (``base.common_params``); only the law along each mount's local z
axis and its extra parameters differ. Force laws live in ``elements`` (pure functions).

``REGISTRY`` is the one list of the variants: model identifier -> the module of this package
that defines the physics class of that name, in the order the command line lists them.
Everything else reads it (``VARIANT_NAMES``, ``VARIANTS``, the command line's choices, the
parameter checks, the monolithic reference); a new variant is one line here, its module and
its FMU folder ``fmus/isolator_<identifier in lower case>/`` (docs/adding-a-variant.md).

The classes are imported when first asked for, so the names alone (``VARIANT_NAMES``) cost no
numpy: the command line's help lists them without loading any physics.
"""
from importlib import import_module

REGISTRY = {
    "WireRope": "variants",
    "Damped": "variants",
    "TwoStage": "variants",
    "SemiActive": "variants",
    "QuasiZeroStiffness": "qzs",
    "SelfLevelling": "selflevelling",
    "LevellingQZS": "adjustable",
    "LevelledSemiActive": "adjustable",
    "ActiveSkyhook": "active",
}
VARIANT_NAMES = tuple(REGISTRY)

# names of the package that live in a module of their own (besides the variant classes)
_ELSEWHERE = {"IsolatorBase": "base", "STATIC_LOAD": "base"}


def _variants() -> dict:
    return {name: getattr(import_module(f".{module}", __name__), name)
            for name, module in REGISTRY.items()}


def __getattr__(name: str):
    """``VARIANTS`` (model identifier -> class, in REGISTRY's order), a variant class, or a
    name of ``base``, imported on first use."""
    if name == "VARIANTS":
        value = _variants()
    elif name in REGISTRY:
        value = getattr(import_module(f".{REGISTRY[name]}", __name__), name)
    elif name in _ELSEWHERE:
        value = getattr(import_module(f".{_ELSEWHERE[name]}", __name__), name)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


__all__ = ["REGISTRY", "VARIANT_NAMES", "VARIANTS", "IsolatorBase", "STATIC_LOAD", *REGISTRY]
