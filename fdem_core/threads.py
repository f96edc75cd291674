"""The ``solver.threads`` setting: how many Numba threads a command's time stepping uses."""

from __future__ import annotations

from contextlib import contextmanager

import numba

__all__ = ["configured_threads"]


@contextmanager
def configured_threads(config: dict):
    """Run the enclosed block on ``config['solver']['threads']`` Numba threads.

    ``None`` keeps Numba's setting (``NUMBA_NUM_THREADS``, else all cores); a count above the
    threads Numba was started with is capped there. The previous setting is restored on exit.
    Results do not depend on the count (the driver is deterministic); only the speed does.
    """
    threads = config["solver"].get("threads")
    saved = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(min(int(threads), numba.config.NUMBA_NUM_THREADS))
    try:
        yield
    finally:
        numba.set_num_threads(saved)
