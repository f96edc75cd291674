"""Where Numba keeps the compiled kernels of this package.

Numba's on-disk cache invalidates a function when its own source file changes, but not when a
kernel it calls (in another module) changes, so a cached time-step driver could silently keep an
old cohesive law or contact kernel after an update. Keying the cache folder by a hash of all of
the package's sources makes any change to any kernel start from a clean cache.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def _source_hash() -> str:
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def configure_numba_cache() -> None:
    """Point Numba's cache at a folder keyed by the package's source hash.

    A user-set ``NUMBA_CACHE_DIR`` is respected (with the hash appended as a sub-folder).
    """
    import numba

    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.join(Path.home(), ".cache")), "fdem_core")
    folder = os.path.join(base, "numba-" + _source_hash())
    numba.config.CACHE_DIR = folder
