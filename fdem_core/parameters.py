"""Physical and numerical parameters, named as in the configuration (DESIGN §8), SI units.

Each dataclass validates itself on construction and raises ``ValueError`` naming the
configuration key (``section.key``) and the allowed range. Defaults are the project's own
(DESIGN §9), chosen empirically; see ``fdem_core/config_schema.yaml`` for the documentation of
every key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

__all__ = ["Material", "CohesiveParameters", "ContactParameters", "SolverParameters",
           "parameters_from_config"]


def _positive(section, name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{section}.{name} must be a positive number, got {value!r}")


def _in_range(section, name, value, low, high, closed_high=True):
    ok = isinstance(value, (int, float)) and math.isfinite(value) and value >= low
    ok = ok and (value <= high if closed_high else value < high)
    if not ok:
        bracket = "]" if closed_high else ")"
        raise ValueError(f"{section}.{name} must be in [{low}, {high}{bracket}, got {value!r}")


@dataclass(frozen=True)
class Material:
    """Bulk material of the particles (isotropic linear elastic, St Venant–Kirchhoff).

    Attributes
    ----------
    density : float
        Mass density (kg/m^3).
    youngs_modulus : float
        Young's modulus E (Pa).
    poisson_ratio : float
        Poisson's ratio, in (-1, 0.5).
    """

    density: float = 2650.0
    youngs_modulus: float = 10e9
    poisson_ratio: float = 0.2

    def __post_init__(self):
        _positive("material", "density", self.density)
        _positive("material", "youngs_modulus", self.youngs_modulus)
        if not (-1.0 < self.poisson_ratio < 0.5):
            raise ValueError(
                f"material.poisson_ratio must be in (-1, 0.5), got {self.poisson_ratio!r}")

    @property
    def shear_modulus(self) -> float:
        """G = E / (2 (1 + nu)) (Pa)."""
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def lame_lambda(self) -> float:
        """Lamé's first parameter (Pa), plane strain."""
        nu = self.poisson_ratio
        return self.youngs_modulus * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))

    @property
    def p_wave_modulus(self) -> float:
        """lambda + 2 mu (Pa): the plane-strain constrained modulus."""
        return self.lame_lambda + 2.0 * self.shear_modulus

    @property
    def p_wave_speed(self) -> float:
        """Dilatational wave speed c_d = sqrt((lambda + 2 mu) / rho) (m/s)."""
        return math.sqrt(self.p_wave_modulus / self.density)


@dataclass(frozen=True)
class CohesiveParameters:
    """Cohesive interface elements: strength, fracture energy and penalty (DESIGN §3).

    Attributes
    ----------
    tensile_strength : float
        Tension cut-off T (Pa).
    cohesion : float
        Mohr–Coulomb cohesion c (Pa).
    friction_angle : float
        Mohr–Coulomb friction angle phi_c (degrees), in [0, 90).
    fracture_energy_mode_1, fracture_energy_mode_2 : float
        GI, GII (J/m^2).
    penalty_factor : float
        beta: kn0 = beta E / h, ks0 = beta G / h.
    mixed_mode_law : {'bk', 'power'}
        Benzeggagh–Kenane or power law for Gc(B).
    mixed_mode_exponent : float
        eta of the mixed-mode law.
    release_fraction : float
        A failed CIE whose faces slide or open by more than this fraction of its length hands
        over to ordinary contact.
    """

    tensile_strength: float = 5e6
    cohesion: float = 15e6
    friction_angle: float = 30.0
    fracture_energy_mode_1: float = 20.0
    fracture_energy_mode_2: float = 100.0
    penalty_factor: float = 20.0
    mixed_mode_law: str = "bk"
    mixed_mode_exponent: float = 2.0
    release_fraction: float = 0.5

    def __post_init__(self):
        for name in ("tensile_strength", "cohesion", "fracture_energy_mode_1",
                     "fracture_energy_mode_2", "penalty_factor", "mixed_mode_exponent",
                     "release_fraction"):
            _positive("cohesive", name, getattr(self, name))
        _in_range("cohesive", "friction_angle", self.friction_angle, 0.0, 90.0,
                  closed_high=False)
        if self.mixed_mode_law not in ("bk", "power"):
            raise ValueError(
                f"cohesive.mixed_mode.law must be 'bk' or 'power', got {self.mixed_mode_law!r}")
        tan_phi = math.tan(math.radians(self.friction_angle))
        if tan_phi > 0 and self.tensile_strength >= self.cohesion / tan_phi:
            raise ValueError(
                "cohesive.tensile_strength must be below cohesion / tan(friction_angle) = "
                f"{self.cohesion / tan_phi:.6g} Pa (the tension cut-off must cut the "
                f"Mohr–Coulomb envelope), got {self.tensile_strength:.6g} Pa")


@dataclass(frozen=True)
class ContactParameters:
    """Penalty contact between surfaces and with rigid walls (DESIGN §3).

    Attributes
    ----------
    normal_penalty_factor, tangential_penalty_factor : float
        alpha_n, alpha_t: kn = alpha_n E / h, kt = alpha_t E / h per unit contact length (Pa/m).
    friction : float
        Coulomb coefficient mu between particles and fragments (also failed CIEs).
    wall_friction : float
        Coulomb coefficient against rigid walls (default for walls without their own).
    damping_ratio : float
        Normal dashpot as a fraction of critical damping, in [0, 1].
    """

    normal_penalty_factor: float = 2.0
    tangential_penalty_factor: float = 1.0
    friction: float = 0.5
    wall_friction: float = 0.0
    damping_ratio: float = 0.2

    def __post_init__(self):
        _positive("contact", "normal_penalty_factor", self.normal_penalty_factor)
        _positive("contact", "tangential_penalty_factor", self.tangential_penalty_factor)
        _in_range("contact", "friction", self.friction, 0.0, 10.0)
        _in_range("contact", "wall_friction", self.wall_friction, 0.0, 10.0)
        _in_range("contact", "damping_ratio", self.damping_ratio, 0.0, 1.0)


@dataclass(frozen=True)
class SolverParameters:
    """Explicit integration and damping.

    Attributes
    ----------
    safety_factor : float
        Fraction of the stable time step used, in (0, 1].
    damping_kind : {'stiffness', 'local', 'none'}
        'stiffness': stiffness-proportional damping of bulk and CIE deformation rates (rigid motion
        is not resisted); 'local': Cundall's local non-viscous damping; 'none'.
    damping_coefficient : float
        'stiffness': damping ratio at the highest element frequency; 'local': Cundall's alpha.
    hourglass_coefficient : float
        Hourglass stiffness relative to the fully integrated element's hourglass energy.
    verlet_margin : float
        Contact search margin, as a fraction of the smallest element size.
    """

    safety_factor: float = 0.8
    damping_kind: str = "stiffness"
    damping_coefficient: float = 0.05
    hourglass_coefficient: float = 2.0 / 3.0
    verlet_margin: float = 0.2

    def __post_init__(self):
        _in_range("solver", "safety_factor", self.safety_factor, 1e-6, 1.0)
        if self.damping_kind not in ("stiffness", "local", "none"):
            raise ValueError("solver.damping.kind must be 'stiffness', 'local' or 'none', "
                             f"got {self.damping_kind!r}")
        _in_range("solver", "damping.coefficient", self.damping_coefficient, 0.0, 1.0)
        _in_range("solver", "hourglass_coefficient", self.hourglass_coefficient, 0.0, 10.0)
        _in_range("solver", "verlet_margin", self.verlet_margin, 1e-3, 1.0)


def _pick(cls, section: dict, renames=None):
    renames = renames or {}
    names = {f.name for f in fields(cls)}
    kwargs = {}
    for key, value in section.items():
        name = renames.get(key, key)
        if name in names:
            kwargs[name] = value
    return cls(**kwargs)


def parameters_from_config(config: dict):
    """Build the parameter objects from a (validated) configuration dictionary.

    Returns
    -------
    tuple
        ``(Material, CohesiveParameters, ContactParameters, SolverParameters)``.
    """
    cohesive = dict(config.get("cohesive", {}))
    mixed = cohesive.pop("mixed_mode", {}) or {}
    if "law" in mixed:
        cohesive["mixed_mode_law"] = mixed["law"]
    if "exponent" in mixed:
        cohesive["mixed_mode_exponent"] = mixed["exponent"]
    solver = dict(config.get("solver", {}))
    damping = solver.pop("damping", {}) or {}
    if "kind" in damping:
        solver["damping_kind"] = damping["kind"]
    if "coefficient" in damping:
        solver["damping_coefficient"] = damping["coefficient"]
    return (_pick(Material, config.get("material", {})),
            _pick(CohesiveParameters, cohesive),
            _pick(ContactParameters, config.get("contact", {})),
            _pick(SolverParameters, solver))
