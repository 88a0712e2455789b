"""The chain's default experiment, written into every modelDescription (DefaultExperiment)
and into the .ssd (DefaultExperiment + the OSP step annotation), so another tool starts from
the step and the drive this project uses.

DEFAULT_STEP is the coarsest communication step keeping every variant's deck and pelvis
a_w,z within 1 % on both roads (SemiActive's switching skyhook binds: +0.22 % at 2 ms,
+1.6 % at 4 ms; the linear variants stay within 0.6 % up to 4 ms), every variant stable at
twice it (docs/design.md §7). DEFAULT_STOP is the default drive, 60 s.
"""
DEFAULT_START = 0.0
DEFAULT_STEP = 2e-3
DEFAULT_STOP = 60.0
