"""Provenance of output files: software version, command history and CF global attributes.

Every netCDF file the package writes carries the same global attributes (CONVENTIONS.md, "Data"):
``Conventions``, ``title``, ``source`` (package version and git commit), ``history`` (when and by
which command the file was made), ``software_version`` and the full run ``configuration`` as
YAML text, so a result can be traced back to the code and inputs that produced it.
"""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
from collections.abc import Mapping, Sequence
from datetime import datetime, timezone
from pathlib import Path

__all__ = ["cf_global_attributes", "git_revision", "history_line", "software_version"]

PACKAGE_NAME = "fdem-lab"
CF_CONVENTIONS = "CF-1.10"


def _git(*args: str) -> str | None:
    """Output of ``git ARGS`` run in the package's folder, or None if git fails or is missing."""
    try:
        completed = subprocess.run(
            ["git", *args], cwd=Path(__file__).resolve().parent, capture_output=True, text=True,
            timeout=10, check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    if completed.returncode != 0:
        return None
    return completed.stdout.strip()


def git_revision() -> str:
    """Short commit hash of the checkout the package runs from.

    Returns
    -------
    str
        ``"<short hash>"``, with ``"-dirty"`` appended when tracked files differ from that commit
        (untracked files do not count, as with ``git describe --dirty``), or ``"unknown"`` when
        the package does not run from a git checkout (an installed wheel, no git on the PATH).
    """
    commit = _git("rev-parse", "--short", "HEAD")
    if not commit:
        return "unknown"
    changes = _git("status", "--porcelain", "--untracked-files=no")
    if changes is None:
        return commit
    return commit + ("-dirty" if changes else "")


def software_version() -> str:
    """Name, version and git commit of the running package.

    Returns
    -------
    str
        ``"fdem-lab 0.1.0 (git 1a2b3c4)"``, ``"fdem-lab 0.1.0 (git 1a2b3c4-dirty)"`` or
        ``"fdem-lab 0.1.0 (git unknown)"`` outside a git checkout.
    """
    # Imported here, not at module level, so this module can be imported while the package's
    # __init__ is still running (it defines __version__ after its own imports).
    from . import __version__

    return f"{PACKAGE_NAME} {__version__} (git {git_revision()})"


def _command_text(argv: Sequence[str]) -> str:
    """Shell-quoted command line; ``.../pkg/__main__.py`` is shown as ``python -m pkg``."""
    words = [str(word) for word in argv]
    if words and os.path.basename(words[0]) == "__main__.py":
        package = os.path.basename(os.path.dirname(os.path.abspath(words[0])))
        words = ["python", "-m", package, *words[1:]]
    return shlex.join(words)


def history_line(argv: Sequence[str] | str | None = None) -> str:
    """One line of a CF ``history`` attribute: UTC time stamp and command line.

    Parameters
    ----------
    argv : sequence of str, or str, optional
        The command's arguments (program name first), or an already formatted command line.
        Default: ``sys.argv`` of the running process.

    Returns
    -------
    str
        ``"2025-01-31T12:00:00Z python -m fdem_core pair --config run.yaml --out a.nc"``.
    """
    if argv is None:
        argv = sys.argv if sys.argv and sys.argv[0] else ["python"]
    command = argv if isinstance(argv, str) else _command_text(argv)
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    return f"{stamp} {command}"


def cf_global_attributes(title: str, config: Mapping | None,
                         command: Sequence[str] | str | None = None) -> dict:
    """The CF global attributes every output file of the package carries.

    Parameters
    ----------
    title : str
        Short description of the file's content.
    config : mapping or None
        The full run configuration (from :func:`fdem_core.config.load_config`); stored as YAML
        text that ``load_config`` reads back unchanged. None: no ``configuration`` attribute.
    command : sequence of str, or str, optional
        The command that made the file (see :func:`history_line`); default ``sys.argv``.

    Returns
    -------
    dict of str
        ``Conventions``, ``title``, ``source``, ``history``, ``software_version`` and, when
        `config` is given, ``configuration``.
    """
    if not isinstance(title, str) or not title:
        raise ValueError(f"title must be a non-empty string, got {title!r}")
    version = software_version()
    attributes = {
        "Conventions": CF_CONVENTIONS,
        "title": title,
        "source": version,
        "history": history_line(command),
        "software_version": version,
    }
    if config is not None:
        if not isinstance(config, Mapping):
            raise TypeError(f"config must be a mapping or None, got {type(config).__name__}")
        from .config import dump_config

        attributes["configuration"] = dump_config(config)
    return attributes
