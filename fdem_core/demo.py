"""A demonstration of the core: one breakable disc crushed between two rigid platens.

This is what ``make run`` shows until the biaxial workflow lands: a real run of the solver
(bulk quads, CIEs on every internal edge, platen contact, fracture) with the parameters of the
``crushing`` section of the configuration, reported as platen force against displacement, the
breakage and the energy ledger. The protocol is :mod:`fdem_core.crushing` (the ``crush``
command, which also writes the run file); the demo always crushes a disc and writes nothing.
"""

from __future__ import annotations

import copy

from .crushing import crushing_particle, run_crushing

__all__ = ["crush_disc"]


def crush_disc(config: dict, n_records: int = 50, printer=print) -> dict:
    """Crush one breakable disc between rigid platens and report what happened.

    The protocol of :func:`fdem_core.crushing.run_crushing` with ``crushing.shape = disc``:
    the top platen moves down at ``v = I sqrt(T / rho)`` (the inertial number ``I`` of
    ``crushing.inertial_number`` with the CIE tensile strength ``T`` as stress scale) until
    ``crushing.final_displacement``; the bottom platen is fixed; both carry the particle
    friction ``contact.friction`` so the disc cannot roll out.

    Parameters
    ----------
    config : dict
        A complete configuration (``fdem_core.config.load_config``).
    n_records : int
        Number of records over the run (about).
    printer : callable
        Where progress lines (every 2 s) and the summary go.

    Returns
    -------
    dict
        ``platen_displacement`` (m), ``platen_force`` (N/m), ``broken_cie`` arrays over records,
        ``peak_force`` (N/m), ``crushing_strength`` (Pa, peak force over the diameter),
        ``n_fragments``, ``energy`` (the final ledger, J/m), ``steps``, ``seconds``,
        ``broken_tensile`` and ``broken_shear``.
    """
    config = copy.deepcopy(config)
    config["crushing"]["shape"] = "disc"
    result = run_crushing(config, crushing_particle(config), printer=printer,
                          progress_every=2.0, n_records=n_records)
    records = result.records
    return {
        "platen_displacement": records["platen_displacement"],
        "platen_force": records["platen_force"], "broken_cie": records["broken_cie"],
        "peak_force": result.peak_force, "crushing_strength": result.crushing_strength,
        "n_fragments": result.n_fragments, "energy": result.energy, "steps": result.steps,
        "seconds": result.seconds, "broken_tensile": result.broken_cie_tensile,
        "broken_shear": result.broken_cie_shear,
    }
