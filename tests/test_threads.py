"""solver.threads: the commands step on the configured number of Numba threads."""

import numba

from fdem_core.config import load_config
from fdem_core.threads import configured_threads


def test_configured_threads_sets_and_restores_the_count():
    before = numba.get_num_threads()
    with configured_threads(load_config(overrides={"solver": {"threads": 1}})):
        assert numba.get_num_threads() == 1
    assert numba.get_num_threads() == before
    with configured_threads(load_config(overrides={"solver": {"threads": 10_000}})):
        assert numba.get_num_threads() == numba.config.NUMBA_NUM_THREADS
    with configured_threads(load_config()):
        assert numba.get_num_threads() == before
