"""Studies built on the engine: the shaker rig and its transmissibility analysis, bump/pit
shock, GA / NSGA-II optimisation and the design evaluation it calls, the linearised screens,
GA identification of suspension parameters, the thesis's sequence of studies and its report,
the design study's figures (``design_figures``; plot conventions in ``figstyle``, which the
CLI's plots share) and scale-out of sweeps over processes or Dask. Each returns plain data
(dicts, arrays, files written through ``orchestrator.files``); printing and argument parsing
belong to the CLI. May import ``orchestrator.cosim``, ``orchestrator.files`` and
``stretcher_fmi``, never ``orchestrator.cli``.
"""
