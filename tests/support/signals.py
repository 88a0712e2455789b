"""Signal dispositions for a CLI process a test signals."""
from __future__ import annotations

import signal

STOP = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def default_stop_signals() -> None:
    """In the child before exec: SIGINT, SIGTERM and SIGHUP back to their defaults. A suite
    started as a shell's background job ('&') inherits SIGINT ignored, one under nohup SIGHUP
    ignored, and the command then never sees the signal a test sends it."""
    for sig in STOP:
        signal.signal(sig, signal.SIG_DFL)
