"""stretcher-fmi orchestrator: the fmpy co-simulation master, the SSP system, studies, CLI."""
