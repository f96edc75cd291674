"""Validity studies of the biaxial element test: sample size, loading rate, mesh and boundary.

A biaxial test on an FDEM assembly stands for the material only if its results do not depend on
the choices made to run it. Each study here varies one such choice along a *ladder* of values,
with everything else fixed, and runs every level on several replicate assemblies (seeds
``assembly.seed + r``):

``size``
    Unbreakable tests at one confining pressure on assemblies of about N = 50, 100, 200, 400
    grains. The grain count follows from the box and the gradation, so the box sides are scaled
    by ``sqrt(N / N_base)`` (N_base the base configuration's grain count) at a fixed gradation;
    without a gradation (equal-size grains) ``assembly.n_particles`` is set to N as well, so the
    grain size stays fixed either way.
``rate``
    The same specimen sheared at inertial numbers 4e-3, 1e-3 and 2.5e-4, breakable and
    unbreakable twin (for the breakable one also the broken-CIE fraction).
``mesh``
    The unbreakable twin meshed at 4, 6 and 8 elements per particle diameter.
``boundary``
    Rigid lateral walls against the flexible membrane (``biaxial.lateral: flexible``); the
    membrane's share of the axial force, ``|membrane_axial_force| / (sigma_1 W)`` averaged over
    the shear, is compared against 5 %.

A study is a :class:`StudySpec` (ladder, assembly kinds, sigma_3, replicates, base configuration
and overrides); :func:`study_runs` turns it into :class:`ValidityRun` records, each a
configuration override on the base configuration plus an assembly kind, a confining pressure and
a replicate. The commands (``python -m analysis validity plan|prepare|run|report``) build the
specimens with :mod:`fdem_core.assembly_pipeline`, shear them with
:func:`fdem_core.biaxial.run_biaxial` and write the statistics and verdicts per level to one
Markdown report, section by section (:func:`write_report_sections`).

Convergence verdict (angles in degrees): between the two levels nearest the converged end of the
ladder (the two largest sizes, the two lowest rates, the two finest meshes) the difference of the
means must be below ``max(2 deg, 2 SE_diff)``, ``SE_diff = sqrt(SE_a^2 + SE_b^2)``, and the
standard error ``SE = std / sqrt(n)`` of each must be at most 1 deg. Fewer than two replicates at
either level give no verdict.

Layout of a work folder (``--workdir``, default ``results/validity``)::

    <workdir>/<study>/plan.json                       the study's runs and settings
    <workdir>/<study>/specimens/<specimen>/*.nc       loose, compacted, breakable, unbreakable
    <workdir>/<study>/runs/<run_id>.nc                one biaxial run file per run
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import re
import shlex
import sys
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr
import yaml

from fdem_core.config import load_config
from fdem_core.generation import box_for_particle_count, expected_particle_count
from fdem_core.files import write_text_atomically

from .metrics import run_metrics

__all__ = ["ANGLE_QUANTITIES", "CONVERGENCE_MIN_TOLERANCE", "CONVERGENCE_MAX_SE",
           "MEMBRANE_SHARE_LIMIT", "STUDIES", "STUDY_NAMES", "StudySpec", "ValidityRun",
           "convergence_verdict", "level_statistics", "load_study_file", "membrane_share",
           "parse_override", "prepare_specimen", "reference_grains", "replace_sections",
           "run_config", "run_path", "run_quantities", "run_study", "size_overrides",
           "specimen_path", "study_section", "study_runs", "study_spec",
           "study_table", "write_plan", "write_report_sections", "write_study_report"]

STUDY_NAMES = ("size", "rate", "mesh", "boundary")
ASSEMBLY_KINDS = ("breakable", "unbreakable")
#: Quantities whose convergence is judged (degree).
ANGLE_QUANTITIES = ("peak_friction_angle", "residual_friction_angle", "max_dilatancy_angle")
#: Smallest tolerance on the difference of means of two levels (degree).
CONVERGENCE_MIN_TOLERANCE = 2.0
#: Largest standard error of a level's mean that still allows a verdict of convergence (degree).
CONVERGENCE_MAX_SE = 1.0
#: Default largest share of the axial force that the membrane may carry (1).
MEMBRANE_SHARE_LIMIT = 0.05
#: Default replicates per level and default confining pressure (Pa) of every study.
DEFAULT_REPLICATES = 3
DEFAULT_CONFINING_PRESSURE = 1.0e6


@dataclass(frozen=True)
class _Study:
    """What defines a study besides its ladder: heading, ladder parameter and direction."""

    title: str
    parameter: str        # name of the ladder value
    axis_label: str
    levels: tuple
    kinds: tuple
    converged_end: str | None  # "largest" or "smallest" ladder values are the reference
    log_axis: bool
    level_prefix: str


#: The four studies: report heading, ladder name and defaults, and which end of the ladder is
#: the reference for the convergence verdict.
STUDIES = {
    "size": _Study("Sample size", "grains", "number of grains N", (50, 100, 200, 400),
                   ("unbreakable",), "largest", True, "N"),
    "rate": _Study("Loading rate", "inertial_number", "inertial number I (1)",
                   (4.0e-3, 1.0e-3, 2.5e-4), ("unbreakable", "breakable"), "smallest", True,
                   "I"),
    "mesh": _Study("Mesh (unbreakable)", "elements_per_diameter",
                   "elements per particle diameter", (4, 6, 8), ("unbreakable",), "largest",
                   False, "epd"),
    "boundary": _Study("Flexible boundary", "lateral", "lateral boundary",
                       ("rigid", "flexible"), ("unbreakable",), None, False, ""),
}


@dataclass(frozen=True)
class StudySpec:
    """The settings of one validity study.

    Attributes
    ----------
    name : str
        One of :data:`STUDY_NAMES`.
    levels : tuple
        Ladder values: grain counts (size), inertial numbers (rate, 1), elements per diameter
        (mesh) or lateral boundaries ``'rigid'``/``'flexible'`` (boundary).
    kinds : tuple of str
        Assembly kinds sheared at every level (``'breakable'``, ``'unbreakable'``).
    confining_pressure : float
        sigma_3 of every run, Pa.
    replicates : int
        Replicate assemblies per level (seeds ``assembly.seed + r``).
    base_config : str or None
        YAML configuration the runs start from (None: the package defaults).
    overrides : dict
        Configuration overrides (dotted keys) applied to every run before the study's own.
    membrane_share_limit : float
        Boundary study: largest acceptable membrane share of the axial force, 1.
    """

    name: str
    levels: tuple
    kinds: tuple
    confining_pressure: float
    replicates: int
    base_config: str | None = None
    overrides: dict = field(default_factory=dict)
    membrane_share_limit: float = MEMBRANE_SHARE_LIMIT

    @property
    def study(self) -> _Study:
        return STUDIES[self.name]


@dataclass(frozen=True)
class ValidityRun:
    """One biaxial run of a study.

    Attributes
    ----------
    study : str
        Study name.
    level : float, int or str
        The ladder value of the run.
    kind : str
        ``'breakable'`` or ``'unbreakable'``.
    confining_pressure : float
        sigma_3, Pa.
    replicate : int
        Replicate index r (assembly seed ``assembly.seed + r``).
    specimen : str
        Id of the assembly the run shears; runs that differ only in their loading share it.
    overrides : dict
        The run's configuration overrides (dotted keys) on top of the study's base.
    """

    study: str
    level: float | int | str
    kind: str
    confining_pressure: float
    replicate: int
    specimen: str
    overrides: dict

    @property
    def run_id(self) -> str:
        """File stem of the run, e.g. ``'I0.001_breakable_r2'`` (unique within the study)."""
        return f"{_level_label(self.study, self.level)}_{self.kind}_r{self.replicate}"


def _level_label(study: str, level) -> str:
    prefix = STUDIES[study].level_prefix
    return f"{prefix}{level:g}" if isinstance(level, (int, float)) else f"{prefix}{level}"


# ------------------------------------------------------------------------------------------------
# Study specifications
# ------------------------------------------------------------------------------------------------


class _YamlLoader(yaml.SafeLoader):
    """Safe YAML loader that also reads ``1e6`` and ``2.5e-4`` as numbers (as configurations)."""


_YamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def load_study_file(path) -> dict:
    """Read a study file (YAML) and check its keys.

    The file may give, at the top level and per study under ``studies: {<name>: ...}``,
    ``base_config`` (path, relative to the study file's folder), ``overrides`` (mapping of
    configuration keys), ``replicates``, ``confining_pressure`` (Pa) and, per study only,
    ``levels``, ``kinds`` and (boundary) ``membrane_share_limit``. A study's own keys win over
    the top-level ones.

    Returns
    -------
    dict
        The parsed document (empty for an empty file).
    """
    with open(path, encoding="utf-8") as stream:
        document = yaml.load(stream, Loader=_YamlLoader) or {}
    if not isinstance(document, dict):
        raise ValueError(f"study file {path}: expected a mapping, got {type(document).__name__}")
    common = {"base_config", "overrides", "replicates", "confining_pressure"}
    unknown = set(document) - common - {"studies"}
    if unknown:
        raise ValueError(f"study file {path}: unknown key(s) {sorted(unknown)}; allowed: "
                         f"{sorted(common | {'studies'})}")
    studies = document.get("studies") or {}
    if not isinstance(studies, dict):
        raise ValueError(f"study file {path}: 'studies' must map study names to settings")
    for name, settings in studies.items():
        if name not in STUDY_NAMES:
            raise ValueError(f"study file {path}: studies.{name}: unknown study; allowed: "
                             f"{', '.join(STUDY_NAMES)}")
        allowed = common | {"levels", "kinds", "membrane_share_limit"}
        bad = set(settings or {}) - allowed
        if bad:
            raise ValueError(f"study file {path}: studies.{name}: unknown key(s) {sorted(bad)}; "
                             f"allowed: {sorted(allowed)}")
    return document


def _number(value, name: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number, got {value!r}") from None
    if not math.isfinite(number) or number <= 0:
        raise ValueError(f"{name}: expected a finite number > 0, got {value!r}")
    return number


def _levels(name: str, values) -> tuple:
    if isinstance(values, (str, bytes)) or not isinstance(values, Sequence) or not values:
        raise ValueError(f"levels: expected a non-empty list of ladder values for study "
                         f"{name!r}, got {values!r}")
    if name == "boundary":
        levels = tuple(str(value) for value in values)
        bad = [value for value in levels if value not in ("rigid", "flexible")]
        if bad:
            raise ValueError(f"levels: {bad} not allowed for study 'boundary'; allowed: rigid, "
                             f"flexible")
    elif name in ("size", "mesh"):
        levels = []
        for value in values:
            number = _number(value, "levels")
            if number != int(number) or number < 2:
                raise ValueError(f"levels: study {name!r} needs integers >= 2, got {value!r}")
            levels.append(int(number))
        levels = tuple(levels)
    else:
        levels = tuple(_number(value, "levels") for value in values)
    if len(set(levels)) != len(levels):
        raise ValueError(f"levels: duplicate ladder values in {list(levels)}")
    return levels


def study_spec(name: str, study_file=None, *, levels=None, kinds=None, confining_pressure=None,
               replicates=None, base_config=None, overrides=None,
               membrane_share_limit=None) -> StudySpec:
    """The settings of one study: keyword arguments, else the study file, else the defaults.

    Parameters
    ----------
    name : str
        One of :data:`STUDY_NAMES`.
    study_file : path, optional
        YAML study file (:func:`load_study_file`).
    levels, kinds, confining_pressure, replicates, base_config, overrides, membrane_share_limit
        As :class:`StudySpec` (confining pressure in Pa); None takes the study file's value or
        the default. ``overrides`` are added to (and win over) the study file's.

    Returns
    -------
    StudySpec

    Raises
    ------
    ValueError
        A setting out of range; the message names it.
    """
    if name not in STUDIES:
        raise ValueError(f"study: {name!r} is not a study; allowed: {', '.join(STUDY_NAMES)}")
    document = load_study_file(study_file) if study_file is not None else {}
    own = (document.get("studies") or {}).get(name) or {}

    def setting(key, given, default):
        if given is not None:
            return given
        return own.get(key, document.get(key, default))

    study = STUDIES[name]
    chosen_kinds = tuple(setting("kinds", kinds, study.kinds))
    bad = [kind for kind in chosen_kinds if kind not in ASSEMBLY_KINDS]
    if bad or not chosen_kinds:
        raise ValueError(f"kinds: {list(chosen_kinds)} not allowed; allowed: a non-empty list of "
                         f"{', '.join(ASSEMBLY_KINDS)}")
    count = setting("replicates", replicates, DEFAULT_REPLICATES)
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise ValueError(f"replicates: expected an integer >= 1, got {count!r}")
    merged = dict(document.get("overrides") or {})
    merged.update(own.get("overrides") or {})
    merged.update(overrides or {})
    limit = _number(setting("membrane_share_limit", membrane_share_limit, MEMBRANE_SHARE_LIMIT),
                    "membrane_share_limit")
    base = base_config
    if base is None:
        base = own.get("base_config", document.get("base_config"))
        if base is not None and not os.path.isabs(base):
            # A study file names its base configuration relative to itself.
            base = os.path.normpath(os.path.join(os.path.dirname(study_file), base))
    return StudySpec(
        name=name, levels=_levels(name, setting("levels", levels, study.levels)),
        kinds=chosen_kinds,
        confining_pressure=_number(setting("confining_pressure", confining_pressure,
                                           DEFAULT_CONFINING_PRESSURE), "confining_pressure"),
        replicates=int(count), base_config=None if base is None else str(base),
        overrides=merged, membrane_share_limit=limit)


def _base_config(spec: StudySpec) -> dict:
    return load_config(spec.base_config, overrides=spec.overrides)


def reference_grains(config: Mapping) -> int:
    """Grain count that the generator makes for ``config``'s box and gradation.

    Parameters
    ----------
    config : mapping
        A full configuration (``assembly`` section used).

    Returns
    -------
    int
        ``assembly.n_particles`` without a gradation; with one, the count of the stratified draw
        (the box's solid area over the gradation's mean grain area).
    """
    return expected_particle_count(config["assembly"])


def size_overrides(config: Mapping, grains: int) -> dict:
    """Overrides that give an assembly of about ``grains`` grains at ``config``'s gradation.

    With a gradation the box keeps its aspect ratio and is scaled to hold ``grains`` grains
    (:func:`fdem_core.generation.box_for_particle_count`); without one its sides are scaled by
    ``sqrt(grains / N_base)``, N_base = :func:`reference_grains`, and ``assembly.n_particles``
    is set to ``grains`` too (equal grains of the base size).

    Returns
    -------
    dict
        Dotted keys ``assembly.width``, ``assembly.height`` (m) and maybe
        ``assembly.n_particles``.
    """
    if isinstance(grains, bool) or int(grains) != grains or grains < 1:
        raise ValueError(f"grains: expected an integer >= 1, got {grains!r}")
    assembly = config["assembly"]
    if assembly.get("gradation") is not None:
        width, height = box_for_particle_count(assembly, int(grains))
    else:
        scale = math.sqrt(grains / reference_grains(config))
        width, height = assembly["width"] * scale, assembly["height"] * scale
    out = {"assembly.width": float(f"{width:.6g}"), "assembly.height": float(f"{height:.6g}")}
    if assembly.get("gradation") is None and assembly.get("n_particles") is not None:
        out["assembly.n_particles"] = int(grains)
    return out


def _level_overrides(spec: StudySpec, level, base: Mapping) -> dict:
    if spec.name == "size":
        return size_overrides(base, level)
    if spec.name == "rate":
        return {"biaxial.inertial_number": float(level)}
    if spec.name == "mesh":
        return {"assembly.elements_per_diameter": int(level)}
    return {"biaxial.lateral": str(level)}


def study_runs(spec: StudySpec) -> list[ValidityRun]:
    """Every run of a study: level by level, then kind, then replicate.

    Runs whose overrides touch only the loading (rate, boundary) share one specimen per
    replicate; a size or mesh level has its own specimens.
    """
    base = _base_config(spec) if spec.name == "size" else None
    runs = []
    for level in spec.levels:
        overrides = {"assembly.replicates": spec.replicates,
                     "biaxial.confining_pressures": [spec.confining_pressure],
                     **_level_overrides(spec, level, base)}
        for kind in spec.kinds:
            for replicate in range(spec.replicates):
                specimen = (f"{_level_label(spec.name, level)}_r{replicate}"
                            if spec.name in ("size", "mesh") else f"r{replicate}")
                runs.append(ValidityRun(spec.name, level, kind, spec.confining_pressure,
                                        replicate, specimen, dict(overrides)))
    return runs


def run_config(spec: StudySpec, run: ValidityRun) -> dict:
    """The validated configuration of one run: base file, study overrides, run overrides."""
    return load_config(spec.base_config, overrides={**spec.overrides, **run.overrides})


# ------------------------------------------------------------------------------------------------
# Running
# ------------------------------------------------------------------------------------------------


def _study_dir(workdir, name: str) -> Path:
    return Path(workdir) / name


def run_path(workdir, run: ValidityRun) -> Path:
    """The run file of ``run`` in ``workdir``."""
    return _study_dir(workdir, run.study) / "runs" / f"{run.run_id}.nc"


def specimen_path(workdir, study: str, specimen: str, kind: str) -> Path:
    """An assembly file (``kind`` loose, compacted, breakable or unbreakable) of a specimen."""
    return _study_dir(workdir, study) / "specimens" / specimen / f"{kind}.nc"


def write_plan(spec: StudySpec, workdir) -> Path:
    """Write ``<workdir>/<study>/plan.json``: the settings and runs the report reads.

    The file is rewritten (atomically) only when its content changes.
    """
    runs = study_runs(spec)
    for run in runs:
        run_config(spec, run)  # every run's configuration is valid before anything runs
    plan = {"spec": asdict(spec),
            "runs": [{**asdict(run), "run_id": run.run_id,
                      "path": str(run_path(workdir, run).relative_to(workdir))}
                     for run in runs]}
    text = json.dumps(plan, indent=1, sort_keys=True) + "\n"
    path = _study_dir(workdir, spec.name) / "plan.json"
    if not path.exists() or path.read_text("utf-8") != text:
        write_text_atomically(path, text)
    return path


def _read_plan(path: Path) -> tuple[StudySpec, list[ValidityRun]]:
    plan = json.loads(path.read_text("utf-8"))
    fields = dict(plan["spec"])
    fields["levels"], fields["kinds"] = tuple(fields["levels"]), tuple(fields["kinds"])
    spec = StudySpec(**fields)
    runs = [ValidityRun(**{key: value for key, value in run.items()
                           if key not in ("run_id", "path")}) for run in plan["runs"]]
    return spec, runs


def prepare_specimen(spec: StudySpec, specimen: str, workdir, printer=print) -> dict:
    """Assemble, compact and pair one specimen of a study (stages whose file exists are kept).

    Returns
    -------
    dict of str to pathlib.Path
        ``breakable`` and ``unbreakable`` assembly files.
    """
    from fdem_core.assembly_io import read_assembly, write_assembly
    from fdem_core.assembly_pipeline import assemble, compact, pair

    runs = [run for run in study_runs(spec) if run.specimen == specimen]
    if not runs:
        known = sorted({run.specimen for run in study_runs(spec)})
        raise ValueError(f"specimen: {specimen!r} is not a specimen of study {spec.name!r}; "
                         f"allowed: {', '.join(known)}")
    config = run_config(spec, runs[0])
    paths = {kind: specimen_path(workdir, spec.name, specimen, kind)
             for kind in ("loose", "compacted", "breakable", "unbreakable")}
    command = [sys.executable, "-m", "analysis", "validity", "prepare", "--study", spec.name,
               "--specimen", specimen]
    if not paths["breakable"].exists() or not paths["unbreakable"].exists():
        if not paths["compacted"].exists():
            if not paths["loose"].exists():
                loose = assemble(config, replicate=runs[0].replicate, printer=printer)
                write_assembly(paths["loose"], loose, config, command=command)
            compacted = compact(read_assembly(paths["loose"]), config, printer=printer)
            write_assembly(paths["compacted"], compacted, config, command=command)
        breakable, unbreakable = pair(read_assembly(paths["compacted"]))
        write_assembly(paths["breakable"], breakable, config, command=command)
        write_assembly(paths["unbreakable"], unbreakable, config, command=command)
    return {"breakable": paths["breakable"], "unbreakable": paths["unbreakable"]}


def _stored_config(path: Path) -> dict | None:
    with xr.open_dataset(path) as ds:
        text = ds.attrs.get("configuration")
    return yaml.safe_load(text) if isinstance(text, str) else None


def _differing_keys(a: Mapping, b: Mapping, prefix: str = "") -> list[str]:
    keys = []
    for key in sorted(set(a) | set(b)):
        name = f"{prefix}{key}"
        left, right = a.get(key), b.get(key)
        if isinstance(left, Mapping) and isinstance(right, Mapping):
            keys.extend(_differing_keys(left, right, name + "."))
        elif left != right:
            keys.append(name)
    return keys


def run_study(spec: StudySpec, workdir, run_ids=None, printer=print) -> list[tuple[str, str]]:
    """Run (or resume) the runs of a study, one after the other.

    A run whose run file exists is skipped (with a warning if its stored configuration differs
    from the planned one); a run killed half-way resumes from its checkpoint.

    Parameters
    ----------
    spec : StudySpec
    workdir : path
        Work folder (see the module docstring for its layout).
    run_ids : sequence of str, optional
        Only these runs (default: all).
    printer : callable or None
        Receives progress lines.

    Returns
    -------
    list of (run_id, status)
        ``status`` is ``'done'`` or ``'skipped'``.
    """
    from fdem_core.biaxial import run_biaxial

    write_plan(spec, workdir)
    runs = study_runs(spec)
    if run_ids is not None:
        known = {run.run_id: run for run in runs}
        unknown = [run_id for run_id in run_ids if run_id not in known]
        if unknown:
            raise ValueError(f"run: {unknown} not in study {spec.name!r}; allowed: "
                             f"{', '.join(known)}")
        runs = [known[run_id] for run_id in run_ids]
    say = printer or (lambda line: None)
    statuses = []
    for number, run in enumerate(runs, start=1):
        out = run_path(workdir, run)
        config = run_config(spec, run)
        if out.exists():
            stored = _stored_config(out)
            differ = _differing_keys(stored, config) if stored is not None else ["?"]
            if differ:
                say(f"warning: {out} exists but was run with other settings "
                    f"({', '.join(differ[:5])}); delete it to rerun")
            say(f"[{number}/{len(runs)}] {run.run_id}: {out} exists, skipped")
            statuses.append((run.run_id, "skipped"))
            continue
        say(f"[{number}/{len(runs)}] {run.run_id}: {spec.study.parameter} = {run.level}, "
            f"{run.kind}, sigma_3 = {run.confining_pressure:g} Pa, replicate {run.replicate}")
        assemblies = prepare_specimen(spec, run.specimen, workdir, printer=printer)
        out.parent.mkdir(parents=True, exist_ok=True)
        run_biaxial(assemblies[run.kind], run.confining_pressure, config, out,
                    command=[sys.executable, "-m", "analysis", "validity", "run", "--study",
                             spec.name, "--run", run.run_id], printer=printer)
        statuses.append((run.run_id, "done"))
    return statuses


# ------------------------------------------------------------------------------------------------
# Per-run quantities and statistics
# ------------------------------------------------------------------------------------------------


def _metrics(ds: xr.Dataset, analysis: Mapping) -> dict:
    """The per-run metrics of :mod:`analysis.metrics` (the one call of ``run_metrics``)."""
    records = {name: ds[name].values for name in
               ("axial_strain", "deviatoric_stress", "mobilized_friction_angle",
                "volumetric_strain", "void_ratio")}
    return run_metrics(records, analysis["residual_window"], analysis["dilatancy_window"],
                       peak_window=analysis["peak_window"],
                       residual_dilatancy_tolerance=analysis["residual_dilatancy_tolerance"])


def membrane_share(axial_strain, membrane_axial_force, sigma_1, volumetric_strain,
                   initial_height: float, initial_area: float) -> float:
    """Mean share of the axial force carried by the membrane over the shear.

    Parameters
    ----------
    axial_strain, membrane_axial_force, sigma_1, volumetric_strain : array, shape (n_record,)
        Run-file records: strains (1), the membrane's own axial force (N/m) and sigma_1 (Pa).
    initial_height, initial_area : float
        H0 (m) and A0 (m^2) at the start of shear.

    Returns
    -------
    float
        Mean over the records with axial strain > 0 of ``|F_m| / (sigma_1 W)``, W = A / H the
        mean width, A = A0 (1 - eps_v), H = H0 (1 - eps_a); NaN without such records.
    """
    strain = np.asarray(axial_strain, dtype=float)
    force = np.asarray(membrane_axial_force, dtype=float)
    sigma = np.asarray(sigma_1, dtype=float)
    volumetric = np.asarray(volumetric_strain, dtype=float)
    if not (strain.shape == force.shape == sigma.shape == volumetric.shape) or strain.ndim != 1:
        raise ValueError(f"membrane_axial_force, sigma_1, volumetric_strain: expected the shape "
                         f"of axial_strain {strain.shape}, got {force.shape}, {sigma.shape}, "
                         f"{volumetric.shape}")
    if not (initial_height > 0 and initial_area > 0):
        raise ValueError(f"initial_height, initial_area: expected > 0, got {initial_height}, "
                         f"{initial_area}")
    width = initial_area * (1.0 - volumetric) / (initial_height * (1.0 - strain))
    shearing = (strain > 0) & (sigma > 0)
    if not np.any(shearing):
        return math.nan
    return float(np.mean(np.abs(force[shearing]) / (sigma[shearing] * width[shearing])))


def run_quantities(path) -> dict:
    """The quantities the validity report tabulates for one run file.

    Returns
    -------
    dict
        The metrics of :func:`analysis.metrics.run_metrics` (windows from the run's own
        ``analysis`` configuration), ``grains`` (particle count), ``broken_cie_fraction``
        (final broken CIEs over CIEs, 1; NaN for an unbreakable run) and ``membrane_share``
        (:func:`membrane_share`; NaN for rigid lateral walls).
    """
    with xr.open_dataset(path) as ds:
        config = yaml.safe_load(ds.attrs["configuration"])
        out = _metrics(ds, config["analysis"])
        out["grains"] = int(ds["element_particle"].values.max()) + 1
        n_cie = ds.sizes.get("cie", 0)
        out["broken_cie_fraction"] = (float(ds["broken_cie"].values[-1]) / n_cie if n_cie
                                      else math.nan)
        if "membrane_axial_force" in ds:
            out["membrane_share"] = membrane_share(
                ds["axial_strain"].values, ds["membrane_axial_force"].values,
                ds["sigma_1"].values, ds["volumetric_strain"].values,
                float(ds.attrs["initial_height"]), float(ds.attrs["initial_area"]))
        else:
            out["membrane_share"] = math.nan
    return out


def study_table(workdir, name: str) -> tuple[StudySpec, pd.DataFrame] | None:
    """The study's plan and one row per finished run (None if the study has no plan).

    Returns
    -------
    (StudySpec, pandas.DataFrame) or None
        Columns ``run_id``, ``level``, ``kind``, ``replicate`` and :func:`run_quantities`.
    """
    plan = _study_dir(workdir, name) / "plan.json"
    if not plan.exists():
        return None
    spec, runs = _read_plan(plan)
    rows = []
    for run in runs:
        path = run_path(workdir, run)
        if path.exists():
            rows.append({"run_id": run.run_id, "level": run.level, "kind": run.kind,
                         "replicate": run.replicate, **run_quantities(path)})
    return spec, pd.DataFrame(rows)


def level_statistics(table: pd.DataFrame, quantities=ANGLE_QUANTITIES) -> pd.DataFrame:
    """Mean, sample standard deviation and standard error per (kind, level).

    Parameters
    ----------
    table : pandas.DataFrame
        One row per run with columns ``kind``, ``level`` and the quantities.
    quantities : sequence of str

    Returns
    -------
    pandas.DataFrame
        One row per (kind, level) in the table's order of levels, with ``n_replicates`` (runs)
        and per quantity ``<q>_mean``, ``<q>_std`` (ddof = 1, NaN for one value) and ``<q>_sem``
        (``std / sqrt(n)``, n the finite values). NaN values are left out.
    """
    missing = [name for name in ("kind", "level", *quantities) if name not in table.columns]
    if missing:
        raise ValueError(f"table: no column(s) {missing}")
    rows = []
    for (kind, level), group in table.groupby(["kind", "level"], sort=False):
        row = {"kind": kind, "level": level, "n_replicates": len(group)}
        for name in quantities:
            values = group[name].astype(float).dropna()
            std = float(values.std(ddof=1)) if len(values) > 1 else math.nan
            row[f"{name}_mean"] = float(values.mean()) if len(values) else math.nan
            row[f"{name}_std"] = std
            row[f"{name}_sem"] = std / math.sqrt(len(values)) if len(values) > 1 else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


def convergence_verdict(statistics: pd.DataFrame, quantity: str, converged_end: str) -> dict:
    """Whether ``quantity`` has converged at the reference end of the ladder.

    Parameters
    ----------
    statistics : pandas.DataFrame
        :func:`level_statistics` rows of one assembly kind.
    quantity : str
        A quantity in degrees (e.g. ``'peak_friction_angle'``).
    converged_end : {'largest', 'smallest'}
        Which ladder values are the reference: the two largest (size, mesh) or the two smallest
        (rate).

    Returns
    -------
    dict
        ``levels`` (the two compared, reference last), ``difference`` (|mean_a - mean_b|,
        degree), ``tolerance`` (``max(2, 2 sqrt(SE_a^2 + SE_b^2))``, degree), ``max_sem``
        (degree) and ``verdict``: ``'converged'``, ``'not converged'``, ``'too few
        replicates'`` (fewer than two finite values at a level) or ``'too few levels'``.
    """
    if converged_end not in ("largest", "smallest"):
        raise ValueError(f"converged_end: expected 'largest' or 'smallest', got "
                         f"{converged_end!r}")
    order = statistics.sort_values("level", ascending=(converged_end == "largest"))
    if len(order) < 2:
        return {"levels": tuple(order["level"]), "difference": math.nan,
                "tolerance": math.nan, "max_sem": math.nan, "verdict": "too few levels"}
    a, b = order.iloc[-2], order.iloc[-1]
    difference = abs(float(a[f"{quantity}_mean"]) - float(b[f"{quantity}_mean"]))
    sems = np.array([a[f"{quantity}_sem"], b[f"{quantity}_sem"]], dtype=float)
    result = {"levels": (a["level"], b["level"]), "difference": difference,
              "tolerance": math.nan, "max_sem": float(np.max(sems)), "verdict": ""}
    if not np.all(np.isfinite(sems)) or not math.isfinite(difference):
        result["verdict"] = "too few replicates"
        return result
    result["tolerance"] = max(CONVERGENCE_MIN_TOLERANCE, 2.0 * math.sqrt(np.sum(sems**2)))
    converged = difference < result["tolerance"] and result["max_sem"] <= CONVERGENCE_MAX_SE
    result["verdict"] = "converged" if converged else "not converged"
    return result


# ------------------------------------------------------------------------------------------------
# The Markdown report
# ------------------------------------------------------------------------------------------------

_HEADING = re.compile(r"^## (?!#)(.*\S)\s*$")


def _split_sections(text: str) -> tuple[str, list[tuple[str, str]]]:
    """Preamble and (heading, text including its heading line) of every ``## `` section."""
    preamble, sections = [], []
    fenced = False
    for line in text.splitlines(keepends=True):
        if line.lstrip().startswith("```"):
            fenced = not fenced
        match = None if fenced else _HEADING.match(line)
        if match:
            sections.append([match.group(1), [line]])
        elif sections:
            sections[-1][1].append(line)
        else:
            preamble.append(line)
    return "".join(preamble), [(heading, "".join(lines)) for heading, lines in sections]


def replace_sections(text: str, sections: Mapping[str, str]) -> str:
    """``text`` with each ``## heading`` section replaced by (or appended as) the given body.

    Parameters
    ----------
    text : str
        A Markdown document (may be empty).
    sections : mapping of str to str
        Heading (without ``## ``) -> the section's body (text below the heading).

    Returns
    -------
    str
        Every other section, and the text before the first ``## `` heading, unchanged and in
        place; new sections are appended in the order given.
    """
    preamble, existing = _split_sections(text)

    def block(heading):
        return f"## {heading}\n\n{sections[heading].strip()}\n\n"

    done = set()
    parts = [preamble]
    for heading, section in existing:
        if heading in sections:
            parts.append(block(heading))
            done.add(heading)
        else:
            parts.append(section if section.endswith("\n\n") else section.rstrip("\n") + "\n\n")
    for heading in sections:
        if heading not in done:
            parts.append(block(heading))
    return "".join(parts).rstrip("\n") + "\n"


_PREAMBLE = """# Validity of the biaxial element test

Each section below is one validity study, written by `python -m analysis validity report`
from the run files of `python -m analysis validity run --study NAME` (or
`snakemake validity_NAME`); rerunning the report replaces only the sections of studies with
results and keeps every other section. Angles are in degrees; SE is the standard error of the
mean, std / sqrt(n). A ladder has converged where the means of its two reference levels differ
by less than max(2 deg, 2 SE of the difference) and each SE is at most 1 deg.

"""


@contextlib.contextmanager
def _locked(path: Path):
    """Hold an exclusive lock on ``path + '.lock'`` (report writers running side by side)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(path.name + ".lock"), "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def write_report_sections(path, sections: Mapping[str, str], preamble: str = _PREAMBLE) -> Path:
    """Replace (or add) sections of the Markdown file ``path``, keeping all the others.

    The file is read, edited with :func:`replace_sections` and written to a temporary name
    renamed over it, under a lock, so that two writers do not lose each other's sections.
    ``preamble`` starts a file that does not exist yet.
    """
    path = Path(path)
    with _locked(path):
        text = path.read_text("utf-8") if path.exists() else preamble
        write_text_atomically(path, replace_sections(text, sections))
    return path


def _format(value, digits: int = 2) -> str:
    return "–" if value is None or not np.isfinite(value) else f"{value:.{digits}f}"


_QUANTITY_SYMBOLS = {"peak_friction_angle": "φ_peak", "residual_friction_angle": "φ_res",
                     "max_dilatancy_angle": "ψ_max"}


def _level_text(spec: StudySpec, level) -> str:
    return f"{level:g}" if isinstance(level, float) else str(level)


def _statistics_table(spec: StudySpec, statistics: pd.DataFrame, table: pd.DataFrame) -> str:
    study = spec.study
    header = [study.axis_label.split(" (")[0], "assembly", "n"]
    extra = []
    if spec.name == "size":
        extra.append(("grains", "grains (mean)", 0))
    if "breakable" in spec.kinds:
        extra.append(("broken_cie_fraction", "broken CIE fraction (mean)", 3))
    if spec.name == "boundary":
        extra.append(("membrane_share", "membrane share (mean)", 3))
    header += [label for _, label, _ in extra]
    for name in ANGLE_QUANTITIES:
        symbol = _QUANTITY_SYMBOLS[name]
        header += [f"{symbol} mean", f"{symbol} std", f"{symbol} SE"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for _, row in statistics.iterrows():
        group = table[(table["kind"] == row["kind"]) & (table["level"] == row["level"])]
        cells = [_level_text(spec, row["level"]), row["kind"], str(int(row["n_replicates"]))]
        for name, _, digits in extra:
            cells.append(_format(float(group[name].astype(float).mean()), digits))
        for name in ANGLE_QUANTITIES:
            cells += [_format(row[f"{name}_{stat}"]) for stat in ("mean", "std", "sem")]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _verdict_table(spec: StudySpec, statistics: pd.DataFrame) -> str:
    lines = ["| assembly | quantity | levels compared | difference of means | tolerance | "
             "largest SE | verdict |", "|---|---|---|---|---|---|---|"]
    for kind in spec.kinds:
        rows = statistics[statistics["kind"] == kind]
        if rows.empty:
            continue
        for name in ANGLE_QUANTITIES:
            verdict = convergence_verdict(rows, name, spec.study.converged_end)
            levels = " vs ".join(_level_text(spec, level) for level in verdict["levels"])
            lines.append(f"| {kind} | {_QUANTITY_SYMBOLS[name]} | {levels} | "
                         f"{_format(verdict['difference'])} | {_format(verdict['tolerance'])} | "
                         f"{_format(verdict['max_sem'])} | {verdict['verdict']} |")
    return "\n".join(lines)


def _membrane_text(spec: StudySpec, table: pd.DataFrame) -> str:
    shares = table.loc[table["level"] == "flexible", "membrane_share"].astype(float).dropna()
    if shares.empty:
        return "No flexible-boundary run has finished: no membrane share yet."
    share = float(shares.mean())
    limit = spec.membrane_share_limit
    verdict = "below" if share < limit else "not below"
    return (f"Membrane share of the axial force, |membrane_axial_force| / (sigma_1 W) averaged "
            f"over the shear and the {len(shares)} flexible run(s): {100 * share:.2f} % "
            f"(largest {100 * float(shares.max()):.2f} %), {verdict} the {100 * limit:g} % limit: "
            f"the membrane correction is "
            f"{'negligible' if share < limit else 'not negligible and must be reported'}.")


def _figure(spec: StudySpec, statistics: pd.DataFrame, path: Path) -> Path:
    from .plotting import new_figure, save_figure_file

    figure, axes = new_figure(figsize=(10.0, 3.4), ncols=len(ANGLE_QUANTITIES))
    colours = {"breakable": "#d62728", "unbreakable": "#1f77b4"}
    categorical = spec.name == "boundary"
    for ax, name in zip(axes, ANGLE_QUANTITIES):
        for kind in spec.kinds:
            rows = statistics[statistics["kind"] == kind]
            if rows.empty:
                continue
            x = (np.array([spec.levels.index(level) for level in rows["level"]], dtype=float)
                 if categorical else rows["level"].astype(float).to_numpy())
            error = np.nan_to_num(rows[f"{name}_sem"].astype(float).to_numpy())
            ax.errorbar(x, rows[f"{name}_mean"].astype(float), yerr=error, marker="o",
                        capsize=3, color=colours[kind], label=kind)
        if categorical:
            ax.set_xticks(range(len(spec.levels)), list(spec.levels))
            ax.set_xlim(-0.5, len(spec.levels) - 0.5)
        elif spec.study.log_axis:
            ax.set_xscale("log")
        ax.set_xlabel(spec.study.axis_label)
        ax.set_ylabel(f"{_QUANTITY_SYMBOLS[name]} (degree)")
        ax.grid(True, alpha=0.3)
    axes[0].legend()
    figure.suptitle(f"{spec.study.title}: mean ± standard error over the replicates")
    return save_figure_file(figure, path, dpi=150)


def _command(spec: StudySpec) -> str:
    parts = ["python -m analysis validity run", f"--study {spec.name}"]
    if spec.base_config:
        parts.append(f"--config {shlex.quote(spec.base_config)}")
    parts.append("--levels " + " ".join(_level_text(spec, level) for level in spec.levels))
    parts.append(f"--sigma3 {spec.confining_pressure:g} --replicates {spec.replicates}")
    parts.append("--kinds " + " ".join(spec.kinds))
    for key, value in spec.overrides.items():
        parts.append("--set " + shlex.quote(f"{key}={json.dumps(value)}"))
    return " ".join(parts)


def study_section(spec: StudySpec, table: pd.DataFrame, figure_path: Path, figure_link: str,
                  workdir="WORKDIR", out="REPORT") -> str:
    """The Markdown body of one study's section (figure written to ``figure_path``).

    Parameters
    ----------
    spec : StudySpec
    table : pandas.DataFrame
        One row per finished run (:func:`study_table`).
    figure_path : path
        Where the study's PNG figure is written.
    figure_link : str
        The figure's link in the Markdown (relative to the report).
    workdir, out : str
        Work folder and report named in the section's rerun commands.
    """
    study = spec.study
    planned = len(study_runs(spec))
    name = study.axis_label.split(" (")[0]
    lines = [f"{name[0].upper()}{name[1:]} ladder "
             f"{', '.join(_level_text(spec, level) for level in spec.levels)}; "
             f"{', '.join(spec.kinds)} assemblies at sigma_3 = {spec.confining_pressure:g} Pa, "
             f"{spec.replicates} replicate(s) per level; base configuration "
             f"`{spec.base_config or 'package defaults'}`"
             + (f" with overrides `{json.dumps(spec.overrides)}`" if spec.overrides else "")
             + f". {len(table)} of {planned} runs finished.", "",
             f"Rerun: `{_command(spec)} --workdir {workdir}`, then "
             f"`python -m analysis validity report --workdir {workdir} --out {out}`.", ""]
    if table.empty:
        lines.append("No run has finished yet.")
        return "\n".join(lines)
    statistics = level_statistics(table)
    # Kind by kind, each in ladder order.
    order = [(spec.kinds.index(kind), spec.levels.index(level))
             for kind, level in zip(statistics["kind"], statistics["level"])]
    statistics = statistics.iloc[sorted(range(len(order)), key=order.__getitem__)]
    lines += [_statistics_table(spec, statistics, table), ""]
    if study.converged_end is not None:
        end = "two largest" if study.converged_end == "largest" else "two smallest"
        lines += [f"Convergence between the {end} ladder values (reference last), in degrees:",
                  "", _verdict_table(spec, statistics), ""]
    if spec.name == "boundary":
        lines += [_membrane_text(spec, table), ""]
    _figure(spec, statistics, figure_path)
    lines.append(f"![{study.title}: friction and dilatancy angles against "
                 f"{study.axis_label}]({figure_link})")
    return "\n".join(lines)


def write_study_report(workdir, out, studies=STUDY_NAMES, printer=print) -> list[str]:
    """Write the sections of every study in ``studies`` that has a plan in ``workdir``.

    Figures go to ``<out without .md>/<study>.png`` (``reports/validity/size.png`` for
    ``reports/validity.md``), linked relative to ``out``; other sections of ``out`` are kept.

    Returns
    -------
    list of str
        The studies written.
    """
    out = Path(out)
    figures = out.with_suffix("")
    sections, written = {}, []
    for name in studies:
        if name not in STUDIES:
            raise ValueError(f"study: {name!r} is not a study; allowed: {', '.join(STUDY_NAMES)}")
        found = study_table(workdir, name)
        if found is None:
            continue
        spec, table = found
        if table.empty:
            if printer is not None:
                printer(f"{name}: no finished run in {workdir}, section left as it was")
            continue
        figure = figures / f"{name}.png"
        sections[STUDIES[name].title] = study_section(
            spec, table, figure, f"{figures.name}/{figure.name}", workdir=str(workdir),
            out=str(out))
        written.append(name)
        if printer is not None:
            printer(f"{name}: {len(table)} run(s) -> section '## {STUDIES[name].title}', "
                    f"{figure}")
    if sections:
        write_report_sections(out, sections)
    return written


def parse_override(text: str) -> tuple[str, object]:
    """``'biaxial.final_axial_strain=0.004'`` -> ``('biaxial.final_axial_strain', 0.004)``.

    The value is read as YAML (numbers, lists ``[0.0]``, ``null``, strings).
    """
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise ValueError(f"--set: expected KEY=VALUE, got {text!r}")
    return key.strip(), yaml.load(value, Loader=_YamlLoader)
