"""stretcher-fmi physics: road, vehicle, isolators, occupant, comfort — plain Python, no FMI.

Kept import-light on purpose: FMUs import submodules of this package inside any host, so
nothing here may pull in scipy or matplotlib at import time.
"""
__version__ = "0.1.0"
