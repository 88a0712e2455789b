"""The layout version of the JSON files the commands write (summary.json, compare.json,
shock.json, rig.json, identify.json, optimize.json, study.json): each holds
``"schema_version": SCHEMA_VERSION`` first. It is raised when a key is removed, renamed or
changes its meaning or unit; new keys leave it unchanged. Shared by cosim, studies and cli,
like ``orchestrator.files``."""

SCHEMA_VERSION = 1


def versioned(obj: dict) -> dict:
    """`obj` with ``schema_version`` as its first key."""
    return {"schema_version": SCHEMA_VERSION, **{k: v for k, v in obj.items()
                                                  if k != "schema_version"}}
