"""Port names of the component contract (docs/design.md §4), generated in one place.

Axes: x forward, y left, z up. Mount index i = 1..N_MOUNTS. Positions are displacements from
the static equilibrium configuration; velocities and accelerations are absolute.
"""
from __future__ import annotations

N_MOUNTS = 4
AXES = ("x", "y", "z")
WHEELS = ("fl", "fr", "rl", "rr")


def road_outputs() -> list[str]:
    """Road outputs: wheel displacements, then their rates.

    Returns
    -------
    list of str
        ``wheel_{fl,fr,rl,rr}_z``, then ``wheel_{…}_vz``.
    """
    return [f"wheel_{w}_z" for w in WHEELS] + [f"wheel_{w}_vz" for w in WHEELS]


def mount_motion(prefix: str, n: int = N_MOUNTS, accel: bool = False) -> list[str]:
    """Motion signal names per mount, in mount order: e.g. mount1_x, mount1_y, mount1_z,
    mount1_vx, ….

    Parameters
    ----------
    prefix : str
        Name stem (``mount``, ``base``, ``top``).
    n : int, optional
        Number of mounts (default N_MOUNTS).
    accel : bool, optional
        Also the accelerations ``{prefix}{i}_ax/ay/az`` (default False).

    Returns
    -------
    list of str
    """
    names = []
    for i in range(1, n + 1):
        names += [f"{prefix}{i}_{a}" for a in AXES]
        names += [f"{prefix}{i}_v{a}" for a in AXES]
        if accel:
            names += [f"{prefix}{i}_a{a}" for a in AXES]
    return names


def mount_forces(prefix: str = "force", n: int = N_MOUNTS) -> list[str]:
    """Force signal names per mount: ``force1_x .. force{n}_z`` (the isolator's outputs and
    the Occupant's inputs), ``deck_force1_x ..`` with prefix "deck_force" (the Vehicle's and
    the Rig's inputs: the same force on the deck, whose reaction the floor applies itself,
    so every connection of the chain is an identity).

    Parameters
    ----------
    prefix : str, optional
        Name stem (default ``force``).
    n : int, optional
        Number of mounts (default N_MOUNTS).

    Returns
    -------
    list of str
    """
    return [f"{prefix}{i}_{a}" for i in range(1, n + 1) for a in AXES]


def isolator_inputs(n: int = N_MOUNTS) -> list[str]:
    """Isolator inputs: floor-end motion ``base{i}_*``, then deck-end motion ``top{i}_*``.

    Parameters
    ----------
    n : int, optional
        Number of mounts (default N_MOUNTS).

    Returns
    -------
    list of str
    """
    return mount_motion("base", n) + mount_motion("top", n)


def isolator_outputs(n: int = N_MOUNTS) -> list[str]:
    """Isolator outputs: ``force{i}_x/y/z``, ``defl{i}_x/y/z``, ``limiter{i}_contact``.

    Parameters
    ----------
    n : int, optional
        Number of mounts (default N_MOUNTS).

    Returns
    -------
    list of str
    """
    names = mount_forces("force", n)
    names += [f"defl{i}_{a}" for i in range(1, n + 1) for a in AXES]
    names += [f"limiter{i}_contact" for i in range(1, n + 1)]
    return names
