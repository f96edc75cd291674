"""The biaxial (plane-strain) test of one assembly at one confining pressure (DESIGN §1 step 5, §4).

1. *Consolidation*: the four rigid walls are servo-controlled to the confining pressure σ3 (each
   to σ3 times its current length), with Cundall's local damping as in any preparation, until
   every wall carries σ3 within 1 % with the assembly at rest (kinetic energy below 1e-4 of the
   stored elastic energy).
2. *Shear*, with the configured damping: the bottom platen stands, the top platen moves down at
   the speed that the inertial number sets, ``I = (strain rate) d50 sqrt(rho / σ3)``, to
   ``final_axial_strain``, while each lateral wall is pushed by σ3 times the current height
   as a rigid wall with mass (:meth:`~fdem_core.simulation.Simulation.set_wall_pressure`), so
   it carries σ3 on average however fast the sample dilates. The platen speed starts at 0 and
   ramps up linearly to its full value over ``biaxial.ramp_axial_strain`` of axial strain (in
   steps of :data:`_CONTROL_EVERY` shear steps, see :meth:`BiaxialTest.platen_speed_at`), so
   that the platen does not strike the consolidated sample with a velocity jump. Strains are
   measured from the start of shear (H0, A0); ``sigma_3`` is the lateral walls' mean force
   over each record interval over the current height, ``sigma_1`` the platens' mean force over
   the record interval (their impulse change, :attr:`Simulation.wall_impulse`) over the
   current width; the first record, at the start of shear, has no interval and takes the
   forces of that step.

With ``biaxial.lateral: flexible`` the lateral walls are replaced by the membrane of
:mod:`fdem_core.membrane` (a band on each side, loaded by σ3 normal to each outer segment, its
ends following the platens vertically and sliding freely along them):

* *Consolidation*: the membrane's pressure is ramped up to σ3 over the first
  :data:`_MEMBRANE_RAMP_STEPS` steps; the bottom platen stands and the top one is
  servo-controlled until the mean of both platens' loads on the sample is σ3 W (two servo
  platens would let the sample, held by the membrane's friction, drift vertically).
* *Shear*: as above, the membrane's follower load refreshed every control step.
* ``sigma_3``: the mean, over each record interval, of the horizontal force the particles exert
  on both bands, over the platen gap H (exact from the bands' momentum balance, like the pressure
  walls' mean).
* ``sigma_1``: the platens' loads on the sample over the mean width A / H: each platen wall's
  contact force (its mean over the record interval, from the wall's impulse) plus the vertical
  force of the particles on the membrane's end nodes at that platen (at the record step: no
  impulse of it is accumulated; the corner particles press into the platen by the penalty overlap
  and rest partly on them). The membrane's *own* axial force -- the support reactions of its end
  nodes less those particle forces, a tension of a few per cent of σ3 W from the band pressed into
  the voids between the boundary grains -- is left out, as a laboratory membrane correction does,
  and recorded as ``membrane_axial_force`` (its load cell reading is ``sigma_1 W +
  membrane_axial_force``).
* Area A (volumetric strain, void ratio): enclosed by the bands' inner faces and the platen
  lines. Solid area, coordination number, fragments, snapshots (nodes, elements, contacts) are
  the particles' only; a contact with a band is stored from the particle's side with the band as
  boundary ``-1 - LEFT`` / ``-1 - RIGHT``, the ids of the rigid lateral walls.
* Energy: the work of σ3 on the bands is external work (applied loads) and their strain energy
  is part of ``strain_energy`` (also recorded alone as ``membrane_strain_energy``), so the
  ledger's balance includes the membrane.

At the end of the run the records past the platen's ramp are checked against the quasi-static
criterion of :func:`quasi_static` (``biaxial.quasi_static_kinetic_ratio`` and
``biaxial.quasi_static_unbalanced_ratio``); the result goes to the run file's attributes and a
run that fails it is reported by a warning line.

Records every ``solver.record_every`` steps of shear (DESIGN §5 names), snapshots at
``biaxial.snapshot_axial_strains`` and at the peak deviatoric stress, a checkpoint every
``solver.checkpoint_every`` steps, health checks (non-finite state, energy-balance error, runaway
kinetic energy) and a progress line. The run file is written only when the run is complete.

Control actions (servo targets, records, snapshots, checkpoints) happen at step numbers that
depend only on the step count, never on wall-clock time, so a run resumed from a checkpoint
repeats the uninterrupted run bit for bit.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .assembly_io import AssemblyData, read_assembly
from .checkpoint import (checkpoint_path, file_digest, fingerprint, read_checkpoint,
                         write_checkpoint)
from .compaction import BOTTOM, LEFT, RIGHT, TOP, add_box_walls, solid_area, walls_box
from .config import ConfigError
from .membrane import Membrane, add_membranes
from .parameters import parameters_from_config
from .run_file import (Snapshot, breakage_and_energy, run_dataset, stored_energy,
                       take_snapshot, write_run)
from .simulation import Simulation, SimulationError
from .solver import _first_non_finite
from .threads import configured_threads

__all__ = ["BiaxialTest", "RunHealthError", "run_biaxial", "axial_strain_rate", "quasi_static"]

# Servo targets are refreshed every this many steps (and at every record).
_CONTROL_EVERY = 100
# Cundall's local damping coefficient during consolidation.
_CONSOLIDATION_DAMPING = 0.7
# Consolidation is done when every wall is this close to sigma_3 ...
_CONSOLIDATION_TOLERANCE = 0.01
# ... with the kinetic energy below this fraction of the stored elastic energy.
_REST_KINETIC_RATIO = 1e-4
# Health limits, beyond which the run is stopped: the energy-balance error and the kinetic
# energy as fractions of the largest external work. (Kinetic over *stored* energy is no runaway
# test: at E / sigma_3 ~ 1e4 the affine motion of a sample sheared at I = 5e-3 alone carries
# about as much kinetic energy as the elastic energy stored; it is recorded as
# kinetic_energy_ratio.)
_ENERGY_ERROR_LIMIT = 0.05
_KINETIC_RUNAWAY_FRACTION = 0.5
# The health checks start after this many records of shear (before that the external work and
# the stored energy of the shear phase are round-off sized).
_HEALTH_RECORDS_GRACE = 5
_RECORD_NAMES = (
    "step", "time", "axial_strain", "volumetric_strain", "sigma_1", "sigma_3",
    "deviatoric_stress", "mean_stress", "mobilized_friction_angle", "void_ratio",
    "coordination_number", "broken_cie", "broken_cie_tensile", "broken_cie_shear",
    "n_fragments", "external_work", "strain_energy", "cohesive_energy", "contact_energy",
    "fracture_energy", "friction_energy", "damping_energy", "kinetic_energy",
    "energy_balance_error", "kinetic_energy_ratio", "unbalanced_force_ratio")
# Further records of a run with the membrane.
_MEMBRANE_RECORD_NAMES = ("membrane_axial_force", "membrane_strain_energy")
# The membrane's pressure is ramped up over this many steps of consolidation.
_MEMBRANE_RAMP_STEPS = 5000


class RunHealthError(RuntimeError):
    """A run stopped because its state became unphysical; the message says where and why."""


def axial_strain_rate(inertial_number: float, d50: float, density: float,
                      confining_pressure: float) -> float:
    """Axial strain rate (1/s) of inertial number ``I = rate * d50 * sqrt(rho / σ3)``."""
    return inertial_number / (d50 * math.sqrt(density / confining_pressure))


def quasi_static(records, ramp_axial_strain: float, kinetic_ratio_limit: float,
                 unbalanced_ratio_limit: float) -> dict:
    """Whether a shear phase was quasi-static: the criterion of the biaxial run files.

    The medians of ``kinetic_energy_ratio`` (kinetic over stored elastic energy) and of
    ``unbalanced_force_ratio`` (mean out-of-balance nodal force over mean contact normal force)
    over the records past the platen's ramp (axial strain >= ``ramp_axial_strain``, the first
    record, at the start of shear, left out) must both be below their limits. Medians, so that
    a few records caught in a stick-slip event do not decide it.

    Parameters
    ----------
    records : mapping of str to array, shape (n_record,)
        ``axial_strain``, ``kinetic_energy_ratio`` and ``unbalanced_force_ratio`` (all 1).
    ramp_axial_strain : float
        Axial strain (1) over which the platen speed ramps up (``biaxial.ramp_axial_strain``).
    kinetic_ratio_limit, unbalanced_ratio_limit : float
        ``biaxial.quasi_static_kinetic_ratio`` and ``biaxial.quasi_static_unbalanced_ratio``
        (1), > 0.

    Returns
    -------
    dict
        ``quasi_static`` (int, 1 or 0), ``median_kinetic_energy_ratio`` and
        ``median_unbalanced_force_ratio`` (float, 1; NaN and ``quasi_static`` 0 where no
        record lies past the ramp).
    """
    for name, limit in (("kinetic_ratio_limit", kinetic_ratio_limit),
                        ("unbalanced_ratio_limit", unbalanced_ratio_limit)):
        if not (isinstance(limit, (int, float)) and limit > 0 and math.isfinite(limit)):
            raise ValueError(f"{name} must be a finite ratio > 0, got {limit!r}")
    if not (math.isfinite(ramp_axial_strain) and ramp_axial_strain >= 0):
        raise ValueError(f"ramp_axial_strain must be >= 0, got {ramp_axial_strain!r}")
    strain = np.asarray(records["axial_strain"], dtype=float)
    kinetic = np.asarray(records["kinetic_energy_ratio"], dtype=float)
    unbalanced = np.asarray(records["unbalanced_force_ratio"], dtype=float)
    if not strain.shape == kinetic.shape == unbalanced.shape or strain.ndim != 1:
        raise ValueError(f"records: axial_strain, kinetic_energy_ratio and "
                         f"unbalanced_force_ratio must be 1-D series of one length, got "
                         f"{strain.shape}, {kinetic.shape}, {unbalanced.shape}")
    past = (np.arange(strain.size) > 0) & (strain >= ramp_axial_strain)
    if not past.any():
        return {"quasi_static": 0, "median_kinetic_energy_ratio": math.nan,
                "median_unbalanced_force_ratio": math.nan}
    median_kinetic = float(np.median(kinetic[past]))
    median_unbalanced = float(np.median(unbalanced[past]))
    return {"quasi_static": int(median_kinetic < kinetic_ratio_limit
                                and median_unbalanced < unbalanced_ratio_limit),
            "median_kinetic_energy_ratio": median_kinetic,
            "median_unbalanced_force_ratio": median_unbalanced}


@dataclass
class BiaxialTest:
    """The state of one biaxial run: the simulation and the protocol's records and counters.

    Everything a resumed run needs is here (it is what a checkpoint pickles).
    """

    sim: Simulation
    assembly: AssemblyData
    confining_pressure: float
    final_axial_strain: float
    strain_rate: float
    snapshot_strains: list
    record_every: int
    checkpoint_every: int
    gain: float
    speed_cap: float
    phase: str = "consolidate"
    shear_start: int = -1
    height0: float = 0.0
    area0: float = 0.0
    platen_speed: float = 0.0
    total_steps: int = 0
    consolidation_steps: int = 0
    records: dict = field(default_factory=lambda: {name: [] for name in _RECORD_NAMES})
    snapshots: list = field(default_factory=list)
    peak: Snapshot | None = None
    peak_q: float = -math.inf
    max_external_work: float = 0.0
    wall_mass: float = 1.0
    last_record_step: int = 0
    last_record_speed: list = field(default_factory=lambda: [0.0, 0.0])
    # The platen's speed ramp (biaxial.ramp_axial_strain) and its length in control blocks of
    # _CONTROL_EVERY shear steps, set at the start of shear (0: full speed from the start).
    ramp_strain: float = 0.0
    ramp_blocks: int = 0
    # Compressive normal impulse (N s/m) of the particles on the bottom and top platen at the
    # previous record (for the interval mean of sigma_1).
    last_record_platen_impulse: list = field(default_factory=lambda: [0.0, 0.0])
    # Flexible lateral boundary (``biaxial.lateral: flexible``): the membrane bands, appended to
    # the particles as bodies n_particles and n_particles + 1, and the x momentum and applied
    # x impulse of each band at the previous record (for the interval mean of sigma_3).
    membrane: Membrane | None = None
    n_particle_nodes: int = 0
    n_particle_elements: int = 0
    last_record_momentum: list = field(default_factory=lambda: [0.0, 0.0])
    last_record_impulse: list = field(default_factory=lambda: [0.0, 0.0])

    @property
    def flexible(self) -> bool:
        """Whether the lateral boundary is the membrane."""
        return self.membrane is not None

    # ---------------------------------------------------------------- geometry and forces
    def box(self) -> np.ndarray:
        """``(x_min, y_min, x_max, y_max)`` of the walls (m).

        With the membrane, x_min and x_max bound a rectangle of the enclosed area: the mean
        width ``A / H`` centred on the mean of both inner faces.
        """
        if not self.flexible:
            return walls_box(self.sim)
        p = self.sim.wall_point
        bottom, top = p[BOTTOM, 1], p[TOP, 1]
        width = self.enclosed_area() / (top - bottom)
        centre = float(self.sim.position[self.membrane.inner_nodes, 0].mean())
        return np.array([centre - 0.5 * width, bottom, centre + 0.5 * width, top])

    def enclosed_area(self) -> float:
        """Area A (m^2 per m) enclosed by the lateral boundary and the platens."""
        p = self.sim.wall_point
        if not self.flexible:
            b = walls_box(self.sim)
            return float((b[2] - b[0]) * (b[3] - b[1]))
        return self.membrane.enclosed_area(self.sim.position, p[BOTTOM, 1], p[TOP, 1])

    def platen_force(self, wall) -> float:
        """Compressive axial force (N/m) platen ``wall`` (BOTTOM or TOP) exerts on the sample.

        The wall's contact force; with the membrane, plus the vertical force of the particles
        pressing on the bands' end nodes there (the corner particles press into the platen by
        the penalty overlap and rest partly on the end nodes, which stay on the platen line).
        This is the platen's load cell reading less the membrane's own axial force (see
        :meth:`membrane_axial_force`): the membrane correction of a laboratory test.
        """
        force = self.sim.wall_normal_force(wall)
        if self.flexible:
            platen = "bottom" if wall == BOTTOM else "top"
            sign = -1.0 if wall == BOTTOM else 1.0
            # (a band node pressing on the wall adds to the wall's force what it takes from
            # the node's: both cancel, as the membrane's own load should)
            force += sign * float(self.sim.contact_force[self.membrane.end_nodes(platen),
                                                         1].sum())
        return force

    def membrane_axial_force(self) -> float:
        """Compressive axial force (N/m) of the membrane itself at the platens (mean of both).

        The force its end nodes carry into the platens' supports
        (:meth:`fdem_core.membrane.Membrane.axial_force`) less what the particles press onto
        those nodes: the tension (negative) or compression of the bands. 0 for rigid walls.
        """
        if not self.flexible:
            return 0.0
        own = []
        for wall, platen in ((BOTTOM, "bottom"), (TOP, "top")):
            carried = self.membrane.axial_force(self.sim, platen)
            own.append(carried - (self.platen_force(wall) - self.sim.wall_normal_force(wall)))
        return 0.5 * (own[0] + own[1])

    def _platen_impulse(self):
        """Compressive normal impulse (N s/m) of the particles on the bottom and top platen."""
        impulse = self.sim.wall_impulse
        return [float(-impulse[w] @ self.sim.wall_normal[w]) for w in (BOTTOM, TOP)]

    def platen_force_average(self):
        """Mean compressive axial force (N/m) of each platen on the sample since the record.

        The change of the platen wall's normal impulse (:attr:`Simulation.wall_impulse`, the
        trapezoidal sum of its force over every step) over the time since the previous record:
        the exact interval mean, as the lateral walls' :meth:`lateral_force_average` is. With
        the membrane, the particles' vertical force on the bands' end nodes at that platen is
        added as its value at the current step (see :meth:`platen_force`; no impulse of it is
        accumulated). With no interval (the record at the start of shear), the forces now.

        Returns
        -------
        list of float
            [bottom, top] (N/m).
        """
        sim = self.sim
        interval = (sim.step - self.last_record_step) * sim.dt
        if interval <= 0:
            return [self.platen_force(BOTTOM), self.platen_force(TOP)]
        impulse = self._platen_impulse()
        out = []
        for i, wall in enumerate((BOTTOM, TOP)):
            mean = (impulse[i] - self.last_record_platen_impulse[i]) / interval
            if self.flexible:
                mean += self.platen_force(wall) - sim.wall_normal_force(wall)
            out.append(mean)
        return out

    def stresses(self):
        """sigma_1 (platen forces over the mean width A / H) and sigma_3 (instantaneous).

        Rigid boundary: sigma_3 is the lateral walls' force over the height. Membrane: the
        horizontal force the sample exerts on the bands, over the height.
        """
        if not self.flexible:
            b = self.box()
            width, height = b[2] - b[0], b[3] - b[1]
            force = [self.sim.wall_normal_force(w) for w in range(4)]
            sigma_1 = 0.5 * (force[BOTTOM] + force[TOP]) / width
            sigma_3 = 0.5 * (force[LEFT] + force[RIGHT]) / height
            return sigma_1, sigma_3, force, width, height
        height = self.sim.wall_point[TOP, 1] - self.sim.wall_point[BOTTOM, 1]
        width = self.enclosed_area() / height
        lateral = self.membrane_lateral_force()
        force = [self.platen_force(BOTTOM), self.platen_force(TOP), lateral[0], lateral[1]]
        sigma_1 = 0.5 * (force[BOTTOM] + force[TOP]) / width
        sigma_3 = 0.5 * (force[LEFT] + force[RIGHT]) / height
        return sigma_1, sigma_3, force, width, height

    def _lengths(self):
        b = self.box()
        return {BOTTOM: b[2] - b[0], TOP: b[2] - b[0], LEFT: b[3] - b[1], RIGHT: b[3] - b[1]}

    # ---------------------------------------------------------------- the membrane's sigma_3
    def _band_momentum(self):
        """x momentum (kg m/s per m) of the left and the right band, from v_{n+1/2}."""
        sim = self.sim
        out = []
        for side in (0, 1):
            nodes = np.concatenate([self.membrane.inner_nodes[side],
                                    self.membrane.outer_nodes[side]])
            out.append(float(np.sum(sim.mass[nodes] * sim.velocity[nodes, 0])))
        return out

    def membrane_lateral_force(self):
        """Compressive horizontal force (N/m) the sample exerts on each band now (left, right).

        Minus the x component of the contact forces on the band's nodes (particles pressing
        on the band, and band nodes pressing on particle faces), towards the outside positive.
        """
        contact = self.sim.contact_force
        return [float(-sign * contact[np.concatenate([self.membrane.inner_nodes[side],
                                                      self.membrane.outer_nodes[side]]),
                                      0].sum())
                for side, sign in ((0, 1.0), (1, -1.0))]

    def membrane_lateral_force_average(self):
        """Mean compressive horizontal force (N/m) of the sample on each band since the record.

        The x momentum balance of a band (internal forces cancel; its ends are free along the
        platens): ``P_end - P_start = I_applied + sum(F_contact dt)``, with ``I_applied`` the
        impulse of sigma_3 on its outer face (:attr:`Membrane.applied_impulse`). So the
        interval mean of the contact force is exact without sampling it every step, as for the
        pressure walls of the rigid boundary.
        """
        sim = self.sim
        interval = (sim.step - self.last_record_step) * sim.dt
        if interval <= 0:
            return self.membrane_lateral_force()
        momentum = self._band_momentum()
        impulse = self.membrane.impulse_until(sim)
        out = []
        for side, sign in ((0, 1.0), (1, -1.0)):
            contact_impulse = (momentum[side] - self.last_record_momentum[side]
                               - (impulse[side] - self.last_record_impulse[side]))
            out.append(-sign * contact_impulse / interval)
        return out

    def _servo(self, walls):
        """Servo-control ``walls`` (proportional law) to sigma_3 times their length."""
        lengths = self._lengths()
        for w in walls:
            target = self.confining_pressure * lengths[w]
            if self.flexible:
                # Only the top platen is servo-controlled (see consolidate), to bring the mean
                # of both platens' loads on the sample to sigma_3 W. The servo acts on the
                # wall's own contact force; the sample also rests on the membrane's end nodes
                # there (platen_force), so the wall is to carry the rest.
                target = (2.0 * target - self.platen_force(BOTTOM)
                          - (self.platen_force(w) - self.sim.wall_normal_force(w)))
            # (set_wall_servo caps the gain for the wall's current contacts)
            self.sim.set_wall_servo(w, target, self.gain, self.speed_cap)

    def _press(self, walls):
        """Load ``walls`` by sigma_3 times their length as rigid walls of mass ``wall_mass``.

        A proportional servo lags by (needed speed) / gain, and its gain is bounded by the
        contact stiffness; at the shear rates used the lag would be tens of per cent of sigma_3
        in a dilating sample. A wall pushed by the confining force itself has no lag: on average
        it carries exactly that force (the rigid analogue of a pressurised membrane).
        """
        lengths = self._lengths()
        for w in walls:
            # the speed bound is only a safeguard here
            self.sim.set_wall_pressure(w, self.confining_pressure * lengths[w], self.wall_mass,
                                       10.0 * self.speed_cap)

    def _confine(self, consolidating=False):
        """Hold sigma_3 on the lateral boundary: the pressure walls, or the membrane's load.

        In consolidation the membrane's pressure is ramped up over
        :data:`_MEMBRANE_RAMP_STEPS` steps: applied at once, it throws the (mass-scaled, heavy)
        band into the voids between the grains.
        """
        if not self.flexible:
            if not consolidating:
                self._press((LEFT, RIGHT))
            return
        ramp = min(1.0, self.sim.step / _MEMBRANE_RAMP_STEPS) if consolidating else 1.0
        self.membrane.update(self.sim, self.confining_pressure * ramp)

    def _wall_speed(self, w) -> float:
        return float(self.sim.wall_velocity[w] @ self.sim.wall_normal[w])

    def lateral_force_average(self):
        """Mean normal force (N/m) on each lateral wall since the previous record.

        For a wall of mass M pushed by F_target, the momentum balance of the explicit update
        gives ``sum(F_carried dt) = F_target T - M (v_end - v_start)`` over an interval T
        (exactly, but for the update of F_target with the height every control step): the
        interval mean of the carried force, without sampling it every step.
        """
        sim = self.sim
        interval = (sim.step - self.last_record_step) * sim.dt
        out = []
        for i, w in enumerate((LEFT, RIGHT)):
            if interval <= 0 or sim.wall_mode[w] != 2:
                out.append(sim.wall_normal_force(w))
                continue
            change = self._wall_speed(w) - self.last_record_speed[i]
            out.append(float(sim.wall_target_force[w]) - self.wall_mass * change / interval)
        return out

    def kinetic_ratio(self) -> float:
        ledger = self.sim.energy()
        stored = stored_energy(ledger)
        return ledger["kinetic_energy"] / stored if stored > 0 else math.inf

    # ---------------------------------------------------------------- phases
    def consolidate(self, max_steps: int, report=None):
        """Servo the walls to sigma_3 until the assembly is at rest under it.

        Rigid boundary: all four walls. Membrane: the top platen (the bottom one stands), with
        the membrane's pressure ramped up to sigma_3.
        """
        # Preparation, as in compaction: Cundall's local damping brings the particles to rest
        # under sigma_3 (stiffness-proportional damping leaves rigid rattling undamped); the
        # shear runs with the configured damping. Its dissipation is in the ledger either way.
        self.sim.local_damping = _CONSOLIDATION_DAMPING
        # With the membrane the bottom platen stands and the top one is servo-controlled: the
        # membrane holds the sample by friction and carries the platens' ends, so two force-
        # controlled platens would leave the sample's vertical position free (it drifts at
        # the speed that balances both servos' errors).
        walls = (TOP,) if self.flexible else (BOTTOM, TOP, LEFT, RIGHT)
        if self.flexible:
            self.sim.set_wall_velocity(BOTTOM, (0.0, 0.0))
        while self.phase == "consolidate":
            self._servo(walls)
            self._confine(consolidating=True)
            self.sim.run(_CONTROL_EVERY)
            sigma_1, _, force, width, height = self.stresses()
            lengths = (width, width, height, height)
            if self.flexible:
                # The membrane loads the sample by sigma_3 itself; sigma_1 is the mean of the
                # platens' loads on the sample.
                errors = [abs(sigma_1 / self.confining_pressure - 1.0)]
            else:
                errors = [abs(f / (self.confining_pressure * length) - 1.0)
                          for f, length in zip(force, lengths)]
            ramped = not self.flexible or self.sim.step >= _MEMBRANE_RAMP_STEPS
            if ramped and max(errors) < _CONSOLIDATION_TOLERANCE and self.kinetic_ratio() < \
                    _REST_KINETIC_RATIO:
                self._start_shear()
                return
            if self.sim.step > max_steps:
                raise RuntimeError(f"consolidation to {self.confining_pressure:g} Pa did not "
                                   f"settle within {max_steps} steps (largest wall error "
                                   f"{100 * max(errors):.1f} %)")
            if report is not None:
                report(f"consolidating: wall stress error {100 * max(errors):.1f} %, "
                       f"step {self.sim.step}")

    def _start_shear(self):
        sim = self.sim
        sim.local_damping = (sim.solver.damping_coefficient
                             if sim.solver.damping_kind == "local" else 0.0)
        b = self.box()
        self.consolidation_steps = self.sim.step
        self.shear_start = self.sim.step
        self.height0 = b[3] - b[1]
        self.area0 = self.enclosed_area()
        self.platen_speed = self.strain_rate * self.height0
        # The ramp's displacement, v dt (blocks x _CONTROL_EVERY) / 2, is ramp_strain H0.
        self.ramp_blocks = int(round(2.0 * self.ramp_strain * self.height0
                                     / (self.platen_speed * sim.dt * _CONTROL_EVERY)))
        # Rounded like the snapshot steps, so the last snapshot falls on the last step.
        self.total_steps = max(1, self.shear_step_of_strain(self.final_axial_strain))
        self.sim.set_wall_velocity(BOTTOM, (0.0, 0.0))
        self.sim.set_wall_velocity(TOP, (0.0, -self.platen_speed_at(0)))
        self._confine()
        self.last_record_step = sim.step
        self.last_record_platen_impulse = self._platen_impulse()
        if self.flexible:
            self.last_record_momentum = self._band_momentum()
            self.last_record_impulse = self.membrane.impulse_until(sim)
        self.phase = "shear"
        self._record()
        self._snapshots_due(0)

    def platen_speed_at(self, k: int) -> float:
        """Speed (m/s) of the top platen in shear step ``k`` (moving from step k to k + 1).

        During the ramp, the first :attr:`ramp_blocks` blocks of :data:`_CONTROL_EVERY` steps,
        block ``j`` moves at ``v (j + 1/2) / ramp_blocks`` (the linear ramp from 0 to the full
        speed ``v`` = :attr:`platen_speed` sampled at the middle of each block); after it at
        ``v``. A function of the step count alone, so a resumed run moves the same way.
        """
        block = k // _CONTROL_EVERY
        if block >= self.ramp_blocks:
            return self.platen_speed
        return self.platen_speed * (block + 0.5) / self.ramp_blocks

    def platen_displacement(self, k: int) -> float:
        """Closing (m) of the platen gap after ``k`` shear steps at :meth:`platen_speed_at`.

        ``v dt (k - K / 2)`` past the ramp of ``K = ramp_blocks x _CONTROL_EVERY`` steps (it
        lags the full-speed motion by half the ramp), and inside it the sum over the ramp's
        blocks, ``v dt (c j^2 / 2 + r (j + 1/2)) / ramp_blocks`` in step ``r`` of block ``j``
        (``c`` = :data:`_CONTROL_EVERY`).
        """
        c, n = _CONTROL_EVERY, self.ramp_blocks
        speed_step = self.platen_speed * self.sim.dt
        if k >= n * c:
            return (k - 0.5 * n * c) * self.platen_speed * self.sim.dt
        block, r = divmod(k, c)
        return speed_step * (0.5 * c * block * block + r * (block + 0.5)) / n

    def shear_step_of_strain(self, strain: float) -> int:
        """Shear step at which the platen has closed ``strain * H0`` (the nearest one).

        The inverse of :meth:`platen_displacement`.
        """
        steps = strain * self.height0 / (self.platen_speed * self.sim.dt)
        c, n = _CONTROL_EVERY, self.ramp_blocks
        if steps >= 0.5 * n * c:
            return int(round(steps + 0.5 * n * c))
        # inside the ramp: the block j with c j^2 / (2 n) <= steps, then the step in it
        block = min(n - 1, int(math.sqrt(max(0.0, 2.0 * n * steps / c))))
        while block + 1 < n and 0.5 * c * (block + 1) ** 2 / n <= steps:
            block += 1
        while block > 0 and 0.5 * c * block * block / n > steps:
            block -= 1
        within = (steps - 0.5 * c * block * block / n) * n / (block + 0.5)
        return int(c * block + round(within))

    def next_event(self, k: int) -> int:
        """The next shear step after ``k`` at which the protocol acts."""
        candidates = [self.total_steps, (k // _CONTROL_EVERY + 1) * _CONTROL_EVERY,
                      (k // self.record_every + 1) * self.record_every]
        if self.checkpoint_every:
            candidates.append((k // self.checkpoint_every + 1) * self.checkpoint_every)
        candidates += [s for s in map(self.shear_step_of_strain, self.snapshot_strains) if s > k]
        return min(c for c in candidates if c > k)

    def shear_step(self) -> int:
        return self.sim.step - self.shear_start

    def advance(self):
        """Run to the next event and act on it; returns what happened at it."""
        k = self.shear_step()
        target = self.next_event(k)
        self.sim.run(target - k)
        done = {"record": target % self.record_every == 0 or target == self.total_steps,
                "checkpoint": bool(self.checkpoint_every) and target % self.checkpoint_every == 0,
                "finished": target >= self.total_steps}
        if target <= self.ramp_blocks * _CONTROL_EVERY:
            # (before the membrane's update, which makes its ends follow the platen's speed)
            self.sim.set_wall_velocity(TOP, (0.0, -self.platen_speed_at(target)))
        self._confine()
        if done["record"]:
            self._record()
        self._snapshots_due(target)
        return done

    # ---------------------------------------------------------------- measurements
    def _snapshots_due(self, k):
        strain = self.platen_displacement(k) / self.height0
        for s in self.snapshot_strains:
            if self.shear_step_of_strain(s) == k:
                self.snapshots.append(self._snapshot(strain))

    def _snapshot(self, strain, is_peak=False) -> Snapshot:
        """A snapshot of the particles; the membrane bands enter only as contact partners.

        With the membrane, the node and element arrays are cut to the particles', and a
        contact with a band is stored from the particle's side with the band as boundary
        ``-1 - LEFT`` or ``-1 - RIGHT`` (the ids of the rigid lateral walls), its normal
        pointing from the band into the particle; band contacts with the platens are left out.
        """
        snap = take_snapshot(self.sim, strain, is_peak=is_peak)
        if not self.flexible:
            return snap
        n_particles = self.assembly.n_particles
        snap.node_position = snap.node_position[:self.n_particle_nodes]
        snap.element_stress = snap.element_stress[:self.n_particle_elements]
        snap.fragment_id = snap.fragment_id[:self.n_particle_elements]
        c = {key: np.asarray(value).copy() for key, value in snap.contacts.items()}
        a, b = c["body_a"], c["body_b"]
        left, right = (int(body) for body in self.membrane.body)

        def boundary(body):
            return np.where(body == left, -1 - LEFT, np.where(body == right, -1 - RIGHT, body))

        slave_band = a >= n_particles
        keep = (a < n_particles) | ((b >= 0) & (b < n_particles))
        # a band node on a particle face: the particle is the master; swap the roles
        for key in ("nx", "ny"):
            c[key][slave_band] = -c[key][slave_band]
        c["body_a"] = np.where(slave_band, b, a)
        c["body_b"] = boundary(np.where(slave_band, a, b))
        snap.contacts = {key: value[keep] for key, value in c.items()}
        return snap

    def _record(self):
        sim = self.sim
        _, _, _, width, height = self.stresses()
        # sigma_1: the platens' mean force over the record interval, from their impulse (the
        # force of a platen at one step is as noisy as a lateral wall's).
        sigma_1 = 0.5 * sum(self.platen_force_average()) / width
        self.last_record_platen_impulse = self._platen_impulse()
        # sigma_3: the exact mean over the record interval of the lateral boundary's force
        # (the instantaneous force of a wall or band rattled by a few particles is noisy).
        if self.flexible:
            sigma_3 = 0.5 * sum(self.membrane_lateral_force_average()) / height
            self.last_record_momentum = self._band_momentum()
            self.last_record_impulse = self.membrane.impulse_until(sim)
            area = self.enclosed_area()
        else:
            sigma_3 = 0.5 * sum(self.lateral_force_average()) / height
            self.last_record_speed = [self._wall_speed(LEFT), self._wall_speed(RIGHT)]
            area = width * height
        self.last_record_step = sim.step
        # Particle-level quantities leave the membrane out (its bodies, nodes and elements
        # follow the particles' in the mesh).
        n_particles = self.assembly.n_particles
        n_elements = self.n_particle_elements or sim.mesh.n_elements
        n_nodes = self.n_particle_nodes or sim.mesh.n_nodes
        solid = solid_area(sim.position, sim.mesh.element_nodes[:n_elements])
        values, ledger = breakage_and_energy(sim)
        if self.flexible:
            values["n_fragments"] = int(sim.fragment_id()[:n_elements].max() + 1)
        stored = stored_energy(ledger)
        contacts = sim.contacts()
        particle_pairs = ((contacts["body_b"] >= 0) & (contacts["body_b"] < n_particles)
                          & (contacts["body_a"] < n_particles)
                          & (contacts["body_a"] != contacts["body_b"]))
        pairs = np.unique(np.sort(np.stack([contacts["body_a"][particle_pairs],
                                            contacts["body_b"][particle_pairs]], axis=1),
                                  axis=1), axis=0)
        free = ~sim.fixed.any(axis=1)
        free[n_nodes:] = False
        unbalanced = np.linalg.norm(sim.mass[free, None] * (sim.velocity[free]
                                                            - sim.velocity_previous[free]),
                                    axis=1) / sim.dt
        mean_contact = float(np.mean(np.abs(contacts["normal_force"]))) if len(
            contacts["normal_force"]) else 0.0
        q = sigma_1 - sigma_3
        values.update({
            "step": sim.step, "time": sim.time,
            "axial_strain": (self.height0 - height) / self.height0,
            "volumetric_strain": (self.area0 - area) / self.area0,
            "sigma_1": sigma_1, "sigma_3": sigma_3, "deviatoric_stress": q,
            "mean_stress": 0.5 * (sigma_1 + sigma_3),
            "mobilized_friction_angle": math.degrees(math.asin(
                max(-1.0, min(1.0, q / (sigma_1 + sigma_3))))) if sigma_1 + sigma_3 > 0
            else 0.0,
            "void_ratio": (area - solid) / solid,
            "coordination_number": 2.0 * len(pairs) / n_particles,
            "kinetic_energy_ratio": ledger["kinetic_energy"] / stored if stored > 0 else 0.0,
            "unbalanced_force_ratio": (float(np.mean(unbalanced)) / mean_contact
                                       if mean_contact > 0 else 0.0),
        })
        names = _RECORD_NAMES
        if self.flexible:
            m = sim.mesh.n_elements
            values["membrane_axial_force"] = self.membrane_axial_force()
            values["membrane_strain_energy"] = float(
                sim.element_strain_energy[n_elements:m].sum())
            names = names + _MEMBRANE_RECORD_NAMES
        for name in names:
            self.records[name].append(values[name])
        if q > self.peak_q:
            self.peak_q = q
            self.peak = self._snapshot(values["axial_strain"], is_peak=True)
        self._check_health(values, stored)

    def _check_health(self, values, stored):
        step = values["step"]
        self.max_external_work = max(self.max_external_work, abs(values["external_work"]))
        error = values["energy_balance_error"]
        if (len(self.records["step"]) > _HEALTH_RECORDS_GRACE
                and abs(error) > _ENERGY_ERROR_LIMIT * self.max_external_work):
            raise RunHealthError(
                f"energy balance error {error:.4g} J/m at step {step} (axial strain "
                f"{values['axial_strain']:.4f}) is {100 * abs(error) / self.max_external_work:.1f}"
                f" % of the largest external work (limit {100 * _ENERGY_ERROR_LIMIT:.0f} %): "
                "the time step, penalties or loading rate are not adequate")
        if (len(self.records["step"]) > _HEALTH_RECORDS_GRACE
                and values["kinetic_energy"] > _KINETIC_RUNAWAY_FRACTION * self.max_external_work):
            speed = np.linalg.norm(self.sim.velocity, axis=1)
            node = int(np.argmax(speed))
            raise RunHealthError(
                f"runaway kinetic energy at step {step} (axial strain "
                f"{values['axial_strain']:.4f}): {values['kinetic_energy']:.4g} J/m is more than "
                f"{100 * _KINETIC_RUNAWAY_FRACTION:.0f} % of the external work "
                f"{self.max_external_work:.4g} J/m; fastest node {node} (particle "
                f"{int(self.sim.node_body[node])}) at {speed[node]:.3g} m/s, position "
                f"{self.sim.position[node].round(6).tolist()} m")

    def all_snapshots(self) -> list:
        """Scheduled snapshots and the peak one, ordered by axial strain."""
        found = list(self.snapshots)
        if self.peak is not None:
            found.append(self.peak)
        return sorted(found, key=lambda s: (s.axial_strain, s.is_peak))


def _check_inputs(assembly: AssemblyData, confining_pressure: float, config: dict):
    if assembly.kind not in ("breakable", "unbreakable"):
        raise ValueError(f"the biaxial test needs a breakable or unbreakable assembly (from "
                         f"'pair'), got a {assembly.kind!r} one")
    if not (isinstance(confining_pressure, (int, float)) and math.isfinite(confining_pressure)
            and confining_pressure > 0):
        raise ValueError(f"--confining-pressure must be a finite pressure > 0 Pa, got "
                         f"{confining_pressure!r}")
    seating = config["assembly"]["seating_pressure"]
    if seating > 0.01 * confining_pressure:
        raise ConfigError(
            f"assembly.seating_pressure = {seating:g} Pa must be <= 1 % of the confining "
            f"pressure {confining_pressure:g} Pa (DESIGN §4)",
            [("assembly.seating_pressure", f"must be <= {0.01 * confining_pressure:g}")])
    biaxial = config["biaxial"]
    final = biaxial["final_axial_strain"]
    ramp = biaxial["ramp_axial_strain"]
    if not ramp < final:
        raise ConfigError(f"biaxial.ramp_axial_strain = {ramp} must be < "
                          f"biaxial.final_axial_strain = {final}",
                          [("biaxial.ramp_axial_strain", f"must be < {final}")])
    for i, s in enumerate(biaxial["snapshot_axial_strains"]):
        if not 0 <= s <= final:
            key = f"biaxial.snapshot_axial_strains[{i}]"
            raise ConfigError(f"{key} = {s} must be in [0, biaxial.final_axial_strain = "
                              f"{final}]", [(key, f"must be in [0, {final}]")])


def _element_areas(mesh) -> np.ndarray:
    """Area (m^2) of each element of ``mesh`` in its reference configuration (shoelace)."""
    x = mesh.reference_position[mesh.element_nodes, 0]
    y = mesh.reference_position[mesh.element_nodes, 1]
    return 0.5 * np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1)


def _new_test(assembly: AssemblyData, confining_pressure: float, config: dict) -> BiaxialTest:
    material, cohesive, contact, solver = parameters_from_config(config)
    biaxial = config["biaxial"]
    box = assembly.box
    membrane = None
    if biaxial["lateral"] == "flexible":
        # Bands of the particles' element size (the median of sqrt(element area)).
        element_size = float(np.median(np.sqrt(np.abs(_element_areas(assembly.mesh)))))
        mesh, membrane = add_membranes(assembly.mesh, box, element_size, material,
                                       confining_pressure=confining_pressure)
        sim = Simulation(mesh, material, cohesive, contact, solver,
                         body_material=membrane.body_material())
        # Only the platens are walls (indices BOTTOM and TOP); the bands take the place of
        # the lateral walls.
        for point, normal in (((0.0, box[1]), (0.0, 1.0)), ((0.0, box[3]), (0.0, -1.0))):
            sim.add_wall(point, normal, friction=contact.wall_friction)
        membrane.attach(sim, BOTTOM, TOP)
    else:
        sim = Simulation(assembly.mesh, material, cohesive, contact, solver)
        add_box_walls(sim, box, friction=contact.wall_friction)
    d50 = float(np.median(assembly.particle_diameter))
    rate = axial_strain_rate(biaxial["inertial_number"], d50, material.density,
                             confining_pressure)
    height = box[3] - box[1]
    # Servo: gain * k * dt small against the sample stiffness (~E per unit length) and the
    # contact dashpots; set_wall_servo caps it at each control step for the wall's current
    # contacts (stable_servo_gain): with the small time step of a breakable assembly, g c
    # alone can make the wall ring.
    gain = 0.01 / (material.youngs_modulus * sim.dt)
    records = {name: [] for name in _RECORD_NAMES
               + (_MEMBRANE_RECORD_NAMES if membrane is not None else ())}
    return BiaxialTest(
        membrane=membrane, n_particle_nodes=assembly.mesh.n_nodes,
        n_particle_elements=assembly.mesh.n_elements, records=records,
        sim=sim, assembly=assembly, confining_pressure=float(confining_pressure),
        final_axial_strain=biaxial["final_axial_strain"], strain_rate=rate,
        ramp_strain=float(biaxial["ramp_axial_strain"]),
        snapshot_strains=sorted(set(biaxial["snapshot_axial_strains"])),
        record_every=config["solver"]["record_every"],
        checkpoint_every=config["solver"]["checkpoint_every"], gain=gain,
        # Consolidation (with local damping) may run at I = 1e-2 or ten times the shear rate.
        speed_cap=max(10.0 * rate, axial_strain_rate(1e-2, d50, material.density,
                                                     confining_pressure)) * height,
        # The mass of a row of nodes along the wall: if every one of them touched it, the wall
        # on their contact springs would ring no faster than a node does (which the time step
        # resolves), and it is light enough to follow the rattling of the particles against it,
        # so its force averages to sigma_3 H over a record interval.
        wall_mass=height / float(np.mean(sim.node_size)) * float(np.mean(sim.mass)))


def _progress_printer(printer, every=10.0):
    last = [time.perf_counter()]

    def report(line, force=False):
        if printer is not None and (force or time.perf_counter() - last[0] >= every):
            last[0] = time.perf_counter()
            printer(line)
    return report


def _run_phases(test, run_id, checkpoint, label, report, start, steps_at_start,
                max_consolidation_steps):
    """Consolidate (unless resumed past it) and shear to the end, checkpointing on the way."""
    sim = test.sim
    try:
        if test.phase == "consolidate":
            test.consolidate(max_consolidation_steps,
                             report=lambda line: report(f"{label}: {line}"))
            report(f"{label}: consolidated in {test.consolidation_steps} steps; shearing at "
                   f"{test.platen_speed:.4g} m/s for {test.total_steps} steps", force=True)
        while True:
            done = test.advance()
            if done["checkpoint"] and not done["finished"]:
                write_checkpoint(checkpoint, run_id, {"test": test})
            if done["finished"]:
                break
            elapsed = time.perf_counter() - start
            rate = (sim.step - steps_at_start) / max(elapsed, 1e-9)
            left = (test.total_steps - test.shear_step()) / max(rate, 1e-9)
            report(f"{label}: axial strain {test.records['axial_strain'][-1]:.4f} of "
                   f"{test.final_axial_strain}, q = {test.records['deviatoric_stress'][-1]:.4g} "
                   f"Pa, {rate:,.0f} steps/s, about {left / 60:.1f} min left")
    except SimulationError as error:
        bad = _first_non_finite(sim.position)
        where = (f"; first non-finite node {bad} of particle {int(sim.node_body[bad])}"
                 if bad >= 0 else "")
        raise RunHealthError(f"{label}: {error}{where}; the last checkpoint is kept") from error
    except RunHealthError as error:
        raise RunHealthError(f"{label}: {error}; the last checkpoint is kept") from error


def run_biaxial(assembly_path: str | os.PathLike, confining_pressure: float, config: dict,
                out: str | os.PathLike, command=None, printer=print,
                max_consolidation_steps: int = 5_000_000) -> dict:
    """Run the biaxial test of one assembly file at one confining pressure; write the run file.

    Parameters
    ----------
    assembly_path : path
        A breakable or unbreakable assembly (``python -m fdem_core pair``).
    confining_pressure : float
        sigma_3 (Pa).
    config : dict
        Full configuration (``biaxial``, ``solver``, materials).
    out : path
        Run file to write (netCDF); its checkpoint is ``out + '.checkpoint'``.
    command : sequence of str, optional
        For the file's ``history``.
    printer : callable or None
        Receives progress lines.

    Returns
    -------
    dict
        ``peak_deviatoric_stress`` (Pa, the largest record), ``axial_strain_at_peak``,
        ``broken_cie``, ``steps``, ``seconds``, ``resumed`` (bool), and the quasi-static check
        of :func:`quasi_static` (also in the run file's attributes): ``quasi_static`` (1 or 0),
        ``median_kinetic_energy_ratio``, ``median_unbalanced_force_ratio``.

    Raises
    ------
    ValueError, ConfigError
        Bad input, before anything runs.
    RunHealthError
        The run became unphysical; the last checkpoint is kept.
    """
    out = Path(out)
    assembly = read_assembly(assembly_path)
    _check_inputs(assembly, confining_pressure, config)
    run_id = fingerprint(config, assembly=file_digest(assembly_path),
                         confining_pressure=float(confining_pressure))
    checkpoint = checkpoint_path(out)
    state = read_checkpoint(checkpoint, run_id)
    resumed = state is not None
    test = state["test"] if resumed else _new_test(assembly, confining_pressure, config)
    report = _progress_printer(printer)
    sim = test.sim
    label = f"biaxial {assembly.kind} at {confining_pressure:g} Pa"
    if resumed:
        report(f"{label}: resuming from {checkpoint} at step {sim.step}", force=True)
    else:
        report(f"{label}: {assembly.mesh.n_elements} quads, {assembly.mesh.n_cie} CIEs, "
               f"dt = {sim.dt:.3e} s", force=True)
    start = time.perf_counter()
    steps_at_start = sim.step
    with configured_threads(config):
        _run_phases(test, run_id, checkpoint, label, report, start, steps_at_start,
                    max_consolidation_steps)

    records = test.records
    q = np.asarray(records["deviatoric_stress"])
    peak = int(np.argmax(q))
    biaxial = config["biaxial"]
    steady = quasi_static(records, test.ramp_strain, biaxial["quasi_static_kinetic_ratio"],
                          biaxial["quasi_static_unbalanced_ratio"])
    attrs = {
        "confining_pressure": float(confining_pressure),
        "lateral_boundary": config["biaxial"]["lateral"],
        "inertial_number": float(config["biaxial"]["inertial_number"]),
        "axial_strain_rate": float(test.strain_rate),
        "platen_speed": float(test.platen_speed),
        "initial_height": float(test.height0),
        "initial_area": float(test.area0),
        "time_step": float(sim.dt),
        "consolidation_steps": int(test.consolidation_steps),
        "damping_kind": sim.solver.damping_kind,
        "ramp_axial_strain": float(test.ramp_strain),
        **steady,
        "quasi_static_note": (
            "quasi_static is 1 where the medians over the records past the platen's ramp of "
            "kinetic_energy_ratio and unbalanced_force_ratio are below "
            "biaxial.quasi_static_kinetic_ratio and biaxial.quasi_static_unbalanced_ratio"),
    }
    if test.flexible:
        attrs.update({
            "membrane_youngs_modulus": float(test.membrane.material.youngs_modulus),
            "membrane_poisson_ratio": float(test.membrane.material.poisson_ratio),
            "membrane_density": float(test.membrane.material.density),
            "membrane_thickness": float(test.membrane.thickness),
            "membrane_segment_length": float(test.membrane.segment_length),
            "membrane_note": ("sigma_1 includes the membrane's axial force at the platens "
                              "(membrane_axial_force); sigma_3 is the mean horizontal force "
                              "of the sample on the membrane over the height"),
        })
    title = (f"biaxial test of the {assembly.kind} assembly (seed {assembly.seed}, replicate "
             f"{assembly.replicate}) at sigma_3 = {confining_pressure:g} Pa")
    dataset = run_dataset(assembly, records, test.all_snapshots(), config, title,
                          command=command, attrs=attrs)
    write_run(out, dataset)
    if checkpoint.exists():
        checkpoint.unlink()
    seconds = time.perf_counter() - start
    summary = {"peak_deviatoric_stress": float(q[peak]),
               "axial_strain_at_peak": float(records["axial_strain"][peak]),
               "broken_cie": int(records["broken_cie"][-1]), "steps": int(sim.step),
               "seconds": seconds, "resumed": resumed, **steady}
    if not steady["quasi_static"]:
        report(f"WARNING: {label} was not quasi-static: median kinetic/stored energy ratio "
               f"{steady['median_kinetic_energy_ratio']:.3g} (limit "
               f"{biaxial['quasi_static_kinetic_ratio']:g}), median unbalanced-force ratio "
               f"{steady['median_unbalanced_force_ratio']:.3g} (limit "
               f"{biaxial['quasi_static_unbalanced_ratio']:g}) past the platen's ramp; filter "
               "it out by the run file's quasi_static attribute or summary.csv", force=True)
    report(f"{label}: peak q = {q[peak]:.4g} Pa at axial strain "
           f"{summary['axial_strain_at_peak']:.4f}, {summary['broken_cie']} broken CIEs; "
           f"{sim.step} steps in {seconds:.1f} s; wrote {out}", force=True)
    return summary

