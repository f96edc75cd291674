"""Restart checkpoints of a long run: the whole state, written atomically, checked on reading.

A checkpoint is a pickle of a plain dictionary holding the run's state (the
:class:`~fdem_core.simulation.Simulation` with every array, and the protocol's own records and
counters) together with a *fingerprint* of what defines the run (configuration, input file
contents, command arguments, software version). A run started again with the same command finds
its checkpoint, checks the fingerprint and continues from that state; since the state is
complete and the control schedule depends on the step number only, the continuation is bit for
bit the uninterrupted run.

Pickle is used because the state is large, made of NumPy arrays and plain objects, and only ever
read back by the same software version (the fingerprint says so); a checkpoint is not an archive
format — the run files are.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
from collections.abc import Mapping
from pathlib import Path

from .files import write_atomically
from .provenance import software_version

__all__ = ["CheckpointMismatch", "checkpoint_path", "file_digest", "fingerprint",
           "read_checkpoint", "write_checkpoint"]

_FORMAT = "fdem-checkpoint-1"


class CheckpointMismatch(RuntimeError):
    """A checkpoint exists for the output file but belongs to a different run."""


def checkpoint_path(out: str | os.PathLike) -> Path:
    """Where the checkpoint of the run writing ``out`` lives: ``out`` + ``.checkpoint``."""
    out = Path(out)
    return out.with_name(out.name + ".checkpoint")


def file_digest(path: str | os.PathLike) -> str:
    """SHA-256 of a file's bytes (hex)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def fingerprint(config: Mapping, **inputs) -> str:
    """A digest of everything that defines a run.

    Parameters
    ----------
    config : mapping
        The full configuration.
    **inputs
        Further defining values (JSON-serialisable): input file digests, command arguments.
    """
    text = json.dumps({"config": config, "inputs": inputs, "software": software_version()},
                      sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def write_checkpoint(path: str | os.PathLike, run_fingerprint: str, state: dict) -> Path:
    """Write ``state`` to ``path`` atomically (a killed writer leaves the previous checkpoint)."""
    payload = {"format": _FORMAT, "fingerprint": run_fingerprint, "state": state}

    def dump(temporary):
        with open(temporary, "wb") as handle:
            pickle.dump(payload, handle, protocol=pickle.HIGHEST_PROTOCOL)

    return write_atomically(path, dump)


def read_checkpoint(path: str | os.PathLike, run_fingerprint: str) -> dict | None:
    """The state saved at ``path``, or None when there is no checkpoint.

    Raises
    ------
    CheckpointMismatch
        If the checkpoint was written by a different run (other configuration, inputs or
        software version) or is not a checkpoint; the message says what to do.
    """
    path = Path(path)
    if not path.exists():
        return None
    try:
        with open(path, "rb") as handle:
            payload = pickle.load(handle)
    except Exception as error:  # a truncated or foreign file: say so, never guess
        raise CheckpointMismatch(f"{path} is not a readable checkpoint ({error}); remove it to "
                                 "start the run afresh") from error
    if not isinstance(payload, dict) or payload.get("format") != _FORMAT:
        raise CheckpointMismatch(f"{path} is not a checkpoint of this software; remove it to "
                                 "start the run afresh")
    if payload.get("fingerprint") != run_fingerprint:
        raise CheckpointMismatch(
            f"{path} belongs to a different run (configuration, input file, arguments or "
            "software version differ); remove it to start afresh, or rerun the command that "
            "wrote it")
    return payload["state"]
