"""Writing result files safely: to a temporary name beside the target, renamed when complete.

A killed job then leaves no half-written file that looks finished. The temporary file is created
by the writer itself (not ``tempfile.mkstemp``), so the result gets the usual permissions.
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path

__all__ = ["write_atomically", "write_text_atomically"]


def write_atomically(path, write) -> Path:
    """Call ``write(temporary_path)`` and rename the result to ``path``.

    Parameters
    ----------
    path : str or os.PathLike
        The final file; its folder is created if needed.
    write : callable
        Writes the complete file at the temporary path it is given.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    temporary = target.with_name(f".{target.name}.{uuid.uuid4().hex[:16]}.tmp")
    try:
        write(temporary)
        os.replace(temporary, target)
    except BaseException:
        if os.path.exists(temporary):
            os.unlink(temporary)
        raise
    return target


def write_text_atomically(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; see :func:`write_atomically`."""
    return write_atomically(path, lambda temporary: Path(temporary).write_text(text, "utf-8"))
