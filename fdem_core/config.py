"""Run configuration: one YAML vocabulary for every command (DESIGN.md §8).

The vocabulary, its units, allowed ranges and defaults live in one place, the JSON Schema
``config_schema.yaml`` beside this module (draft 2020-12, written in YAML). This module reads a
user's YAML file, deep-merges it onto the schema defaults, validates the result and applies the
cross-field rules that JSON Schema cannot express. Every problem is reported as a
:class:`ConfigError` whose message names the dotted key (``biaxial.confining_pressures[1]``) and
what is allowed there.

The configuration is a plain nested ``dict`` of builtin types (str, float, int, list, None), so it
can be written back to YAML, stored in a netCDF attribute or passed to a worker process as is.
Numbers are normalised: every ``number`` key holds a ``float`` and every ``integer`` key an ``int``.

Examples
--------
>>> cfg = load_config(overrides={"biaxial.confining_pressures": [1e6]})
>>> cfg["biaxial"]["confining_pressures"]
[1000000.0]
>>> cfg["material"]["youngs_modulus"]
10000000000.0
"""

from __future__ import annotations

import copy
import difflib
import functools
import math
import numbers
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import jsonschema
import yaml

__all__ = [
    "ConfigError",
    "default_config",
    "describe_key",
    "dump_config",
    "load_config",
    "load_schema",
    "schema_path",
    "validate_config",
]

_SCHEMA_FILE = "config_schema.yaml"


class ConfigError(ValueError):
    """An invalid run configuration.

    Parameters
    ----------
    message : str
        Human-readable description; it names every offending dotted key.
    problems : list of tuple of (str, str), optional
        One ``(dotted_key, explanation)`` pair per problem found.

    Attributes
    ----------
    problems : list of tuple of (str, str)
        The individual problems, in a stable order.
    key : str or None
        Dotted key of the first problem, or None.
    """

    def __init__(self, message: str, problems: list[tuple[str, str]] | None = None):
        super().__init__(message)
        self.problems = list(problems or [])
        self.key = self.problems[0][0] if self.problems else None


# --------------------------------------------------------------------------------------------
# YAML
# --------------------------------------------------------------------------------------------


class _Loader(yaml.SafeLoader):
    """Safe YAML loader that also reads ``1e6`` and ``2.5e-3`` as floats.

    PyYAML implements YAML 1.1, whose float syntax needs a dot and a signed exponent, so
    ``confining_pressures: [5e5, 1e6]`` would otherwise arrive as strings. YAML 1.2 (and every
    physicist) reads them as numbers.
    """


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


class _Dumper(yaml.SafeDumper):
    """Block-style sections, flow-style lists of numbers (``[5.0e+5, 1.0e+6]``) on one line."""


def _represent_list(dumper: yaml.SafeDumper, data: list) -> yaml.Node:
    flat = all(not isinstance(item, (list, dict)) for item in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flat)


_Dumper.add_representer(list, _represent_list)


def _read_yaml(path: str | os.PathLike) -> Any:
    with open(path, encoding="utf-8") as stream:
        try:
            return yaml.load(stream, Loader=_Loader)
        except yaml.YAMLError as exc:
            raise ConfigError(f"{os.fspath(path)}: not valid YAML: {exc}") from exc


# --------------------------------------------------------------------------------------------
# Schema access
# --------------------------------------------------------------------------------------------


def schema_path() -> Path:
    """Path of the configuration schema shipped with the package.

    Returns
    -------
    pathlib.Path
        ``fdem_core/config_schema.yaml``: JSON Schema draft 2020-12 written in YAML, documenting
        every key (meaning, unit, allowed range, default).
    """
    return Path(__file__).with_name(_SCHEMA_FILE)


@functools.lru_cache(maxsize=1)
def _schema() -> dict:
    # Cached and never handed out directly: callers get deep copies, so nobody can alter the
    # defaults of later calls by mutating a returned object.
    schema = _read_yaml(schema_path())
    jsonschema.Draft202012Validator.check_schema(schema)
    return schema


def load_schema() -> dict:
    """The configuration schema as a dict (a fresh copy).

    Returns
    -------
    dict
        The parsed JSON Schema.
    """
    return copy.deepcopy(_schema())


def _types(schema: Mapping) -> list[str]:
    kind = schema.get("type", [])
    return [kind] if isinstance(kind, str) else list(kind)


def _defaults(schema: Mapping) -> Any:
    """Default value of a schema node: its ``default``, else the defaults of its properties."""
    if "default" in schema:
        return copy.deepcopy(schema["default"])
    if "properties" in schema:
        return {key: _defaults(sub) for key, sub in schema["properties"].items()}
    raise KeyError("schema node without a default")  # the schema test guards against this


def _format_key(path: list) -> str:
    text = ""
    for part in path:
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            text += ("." if text else "") + str(part)
    return text or "<top level>"


def _parse_key(dotted: str) -> list:
    """``'biaxial.confining_pressures[1]'`` -> ``['biaxial', 'confining_pressures', 1]``."""
    path: list = []
    for part in dotted.split("."):
        match = re.fullmatch(r"([^\[\]]+)((?:\[\d+\])*)", part)
        if match is None:
            raise ConfigError(f"malformed configuration key {dotted!r}", [(dotted, "malformed")])
        path.append(match.group(1))
        path.extend(int(index) for index in re.findall(r"\[(\d+)\]", match.group(2)))
    return path


def _node_chain(path: list) -> list[Mapping]:
    """Schema nodes from the root down to ``path``; raises ConfigError on an unknown key."""
    node: Mapping = _schema()
    chain = [node]
    for depth, part in enumerate(path):
        if isinstance(part, int):
            if "items" not in node:
                key = _format_key(path[: depth + 1])
                raise ConfigError(f"{key}: {_format_key(path[:depth])} is not a list", [(key, "")])
            node = node["items"]
        else:
            properties = node.get("properties", {})
            if part not in properties:
                key = _format_key(path[: depth + 1])
                hint = _unknown_key_hint(part, properties, path[:depth])
                raise ConfigError(f"unknown key {key!r}{hint}", [(key, "unknown key")])
            node = properties[part]
        chain.append(node)
    return chain


def _description(chain: list[Mapping]) -> str:
    # List items carry no description of their own; the list's description covers them.
    for node in reversed(chain):
        if "description" in node:
            return " ".join(str(node["description"]).split())
    return ""


def _fmt(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    return repr(value)


_TYPE_WORDS = {
    "number": "number",
    "integer": "integer",
    "string": "string",
    "array": "list",
    "object": "mapping",
    "null": "null",
    "boolean": "true/false",
}


def _limits(schema: Mapping) -> str:
    """Allowed values of a schema node in words, e.g. ``'number > 0 and <= 1'``."""
    if "enum" in schema:
        return "one of " + ", ".join(_fmt(value) for value in schema["enum"])
    types = _types(schema)
    words = []
    for kind in types:
        if kind == "null":
            continue
        text = _TYPE_WORDS[kind]
        bounds = []
        for keyword, symbol in (
            ("minimum", ">="),
            ("exclusiveMinimum", ">"),
            ("maximum", "<="),
            ("exclusiveMaximum", "<"),
        ):
            if keyword in schema and kind in ("number", "integer"):
                bounds.append(f"{symbol} {_fmt(schema[keyword])}")
        if bounds:
            text += " " + " and ".join(bounds)
        if kind == "array":
            if "items" in schema:
                text += f" of ({_limits(schema['items'])})"
            if "minItems" in schema:
                count = schema["minItems"]
                text += f", at least {count} item" + ("s" if count != 1 else "")
            if schema.get("uniqueItems"):
                text += ", no duplicates"
        if kind == "object" and "properties" in schema:
            text += " with keys " + ", ".join(schema["properties"])
        words.append(text)
    if "null" in types:
        words.append("null")
    return " or ".join(words) if words else "anything"


def _unknown_key_hint(name: Any, properties: Mapping, parent: list) -> str:
    close = difflib.get_close_matches(str(name), list(properties), n=1)
    hint = f"; did you mean {_format_key([*parent, close[0]])!r}?" if close else ""
    where = f"in {_format_key(parent)!r}" if parent else "at the top level"
    return f"{hint} (allowed keys {where}: {', '.join(properties)})"


def describe_key(dotted: str) -> str:
    """Documentation of one configuration key, from the schema.

    Parameters
    ----------
    dotted : str
        Dotted key, e.g. ``'cohesive.tensile_strength'``, ``'solver.damping'`` or
        ``'biaxial.confining_pressures[0]'``.

    Returns
    -------
    str
        Several lines: the key, its description (meaning, unit, range), the allowed values, the
        default and, for a section, its keys.

    Raises
    ------
    ConfigError
        If `dotted` is not a key of the vocabulary (the message suggests close matches).
    """
    if not isinstance(dotted, str):
        raise TypeError(f"dotted must be a str, got {type(dotted).__name__}")
    path = _parse_key(dotted)
    chain = _node_chain(path)
    node = chain[-1]
    lines = [_format_key(path), "  " + _description(chain), "  allowed: " + _limits(node)]
    try:
        lines.append("  default: " + _fmt(_defaults(node)))
    except KeyError:
        pass  # list items have no default of their own
    if "properties" in node:
        lines.append("  keys: " + ", ".join(node["properties"]))
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# Merging
# --------------------------------------------------------------------------------------------


def _expand_dotted(overrides: Mapping) -> dict:
    """Turn ``{'a.b': 1}`` into ``{'a': {'b': 1}}`` (nested mappings are kept as they are)."""
    nested: dict = {}
    for key, value in overrides.items():
        parts = str(key).split(".") if isinstance(key, str) else [key]
        target = nested
        for part in parts[:-1]:
            existing = target.get(part)
            if not isinstance(existing, dict):
                existing = target[part] = {}
            target = existing
        leaf = parts[-1]
        if isinstance(value, Mapping) and isinstance(target.get(leaf), dict):
            target[leaf] = _merge(target[leaf], value, {})
        else:
            target[leaf] = copy.deepcopy(value)
    return nested


def _merge(base: Any, update: Any, schema: Mapping) -> Any:
    """Deep-merge `update` onto `base`: mappings key by key, everything else (lists) replaced."""
    properties = schema.get("properties")
    if update is None and properties is not None and "null" not in _types(schema):
        # `material:` with nothing under it (all keys commented out) means "keep the defaults".
        return copy.deepcopy(base)
    if not isinstance(update, Mapping):
        return copy.deepcopy(update)
    if not isinstance(base, Mapping):
        # An optional object whose default is null (assembly.gradation): a given mapping starts
        # from the defaults of the object's own keys.
        base = {key: _defaults(sub) for key, sub in (properties or {}).items()}
    merged = copy.deepcopy(dict(base))
    for key, value in update.items():
        sub = (properties or {}).get(key, {})
        merged[key] = _merge(merged.get(key), value, sub)
    return merged


# --------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------


def _schema_problems(config: Any) -> list[tuple[str, str]]:
    validator = jsonschema.Draft202012Validator(_schema())
    problems: list[tuple[str, str]] = []
    for error in validator.iter_errors(config):
        path = list(error.absolute_path)
        key = _format_key(path)
        kind = error.validator
        if kind == "additionalProperties":
            properties = error.schema.get("properties", {})
            for name in error.instance:
                if name not in properties:
                    unknown = _format_key([*path, name])
                    hint = _unknown_key_hint(name, properties, path)
                    problems.append((unknown, f"unknown key{hint}"))
            continue
        if kind == "required":
            for name in error.validator_value:
                if name not in error.instance:
                    missing = _format_key([*path, name])
                    problems.append((missing, "missing (required key without a value)"))
            continue
        if kind == "type":
            found = "null" if error.instance is None else type(error.instance).__name__
            what = f"expected {_limits(error.schema)}, got {found} {error.instance!r}"
        elif kind == "enum":
            what = f"{error.instance!r} is not allowed; allowed: {_limits(error.schema)}"
        elif kind in ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum"):
            what = f"{_fmt(error.instance)} is out of range; allowed: {_limits(error.schema)}"
        elif kind == "minItems":
            what = (
                f"has {len(error.instance)} item(s), needs at least {error.validator_value}; "
                f"allowed: {_limits(error.schema)}"
            )
        elif kind == "uniqueItems":
            what = f"contains duplicates; allowed: {_limits(error.schema)}"
        else:
            what = f"{error.message}; allowed: {_limits(error.schema)}"
        try:
            description = _description(_node_chain(path))
        except ConfigError:
            description = ""
        if description:
            what += f". Key documentation: {description}"
        problems.append((key, what))
    # jsonschema reports in schema order; sorting by key gives a stable, readable message.
    unique = dict.fromkeys(problems)
    return sorted(unique, key=lambda problem: problem[0])


def _normalise(value: Any, schema: Mapping, path: list, problems: list) -> Any:
    """Builtin float/int by schema type; NaN and infinity refused (they pass every bound)."""
    types = _types(schema)
    if isinstance(value, dict):
        properties = schema.get("properties", {})
        return {
            key: _normalise(item, properties.get(key, {}), [*path, key], problems)
            for key, item in value.items()
        }
    if isinstance(value, list):
        items = schema.get("items", {})
        return [_normalise(item, items, [*path, i], problems) for i, item in enumerate(value)]
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return value
    if not math.isfinite(value):
        problems.append((_format_key(path), f"{value!r} is not allowed: must be a finite number"))
        return value
    if "integer" in types:
        return int(value)
    if "number" in types:
        return float(value)
    return value


def _check(problems: list, key: str, condition: bool, message: str) -> None:
    if not condition:
        problems.append((key, message))


def _cross_field_problems(cfg: dict) -> list[tuple[str, str]]:
    """Rules between keys that JSON Schema cannot express; `cfg` is schema-valid."""
    problems: list[tuple[str, str]] = []

    cohesive = cfg["cohesive"]
    if cohesive["friction_angle"] > 0.0:
        # The tension cut-off must lie inside the Mohr-Coulomb envelope, else the envelope's
        # apex (tn = c / tan(phi), ts = 0) is reached before the cut-off and T means nothing.
        limit = cohesive["cohesion"] / math.tan(math.radians(cohesive["friction_angle"]))
        _check(
            problems,
            "cohesive.tensile_strength",
            cohesive["tensile_strength"] < limit,
            f"{_fmt(cohesive['tensile_strength'])} Pa is not allowed: it must be below "
            f"cohesive.cohesion / tan(cohesive.friction_angle) = "
            f"{_fmt(cohesive['cohesion'])} / tan({_fmt(cohesive['friction_angle'])} deg) = "
            f"{limit:.6g} Pa",
        )

    assembly, biaxial = cfg["assembly"], cfg["biaxial"]
    lowest = min(biaxial["confining_pressures"])
    _check(
        problems,
        "assembly.seating_pressure",
        assembly["seating_pressure"] <= 0.01 * lowest,
        f"{_fmt(assembly['seating_pressure'])} Pa is not allowed: it must be <= 0.01 x the lowest "
        f"biaxial.confining_pressures ({_fmt(lowest)} Pa), i.e. <= {0.01 * lowest:.6g} Pa",
    )
    _check(
        problems,
        "assembly.compaction_pressure",
        assembly["compaction_pressure"] > assembly["seating_pressure"],
        f"{_fmt(assembly['compaction_pressure'])} Pa is not allowed: it must exceed "
        f"assembly.seating_pressure ({_fmt(assembly['seating_pressure'])} Pa)",
    )

    gradation = assembly["gradation"]
    if gradation is not None:
        _check(
            problems,
            "assembly.gradation.d_min",
            gradation["d_min"] < gradation["d_max"],
            f"{_fmt(gradation['d_min'])} m is not allowed: it must be below "
            f"assembly.gradation.d_max ({_fmt(gradation['d_max'])} m)",
        )
        if gradation["curve"] == "table":
            sizes, passing = gradation["sizes"], gradation["passing"]
            _check(
                problems,
                "assembly.gradation.sizes",
                sizes is not None and len(sizes) >= 2,
                "curve 'table' needs at least 2 sieve sizes",
            )
            _check(
                problems,
                "assembly.gradation.passing",
                passing is not None and sizes is not None and len(passing) == len(sizes),
                "curve 'table' needs one passing fraction per entry of assembly.gradation.sizes",
            )
            if sizes is not None and passing is not None and len(sizes) == len(passing) >= 2:
                for i in range(1, len(sizes)):
                    _check(
                        problems,
                        f"assembly.gradation.sizes[{i}]",
                        sizes[i] > sizes[i - 1],
                        f"{_fmt(sizes[i])} m is not allowed: sizes must be strictly increasing",
                    )
                    _check(
                        problems,
                        f"assembly.gradation.passing[{i}]",
                        passing[i] >= passing[i - 1],
                        f"{_fmt(passing[i])} is not allowed: passing must be non-decreasing",
                    )
                _check(
                    problems,
                    "assembly.gradation.sizes",
                    gradation["d_min"] <= sizes[0] and sizes[-1] <= gradation["d_max"],
                    f"sizes must lie within [assembly.gradation.d_min, assembly.gradation.d_max]"
                    f" = [{_fmt(gradation['d_min'])}, {_fmt(gradation['d_max'])}] m",
                )
                _check(
                    problems,
                    f"assembly.gradation.passing[{len(passing) - 1}]",
                    passing[-1] == 1.0,
                    f"{_fmt(passing[-1])} is not allowed: the last passing fraction must be 1",
                )

    if not any(key.startswith("assembly.gradation") for key, _ in problems):
        # The grain count (from the box and the gradation, or n_particles equal grains) and its
        # agreement with a given n_particles: refused here, before any step of a workflow.
        # (Imported here: the generator itself raises ConfigError from this module.)
        from .generation import expected_particle_count

        try:
            expected_particle_count(assembly)
        except ConfigError as error:
            problems.extend(error.problems or [("assembly", str(error))])

    final = biaxial["final_axial_strain"]
    snapshots = biaxial["snapshot_axial_strains"]
    for i, strain in enumerate(snapshots):
        key = f"biaxial.snapshot_axial_strains[{i}]"
        _check(
            problems,
            key,
            strain <= final,
            f"{_fmt(strain)} is not allowed: it must be <= biaxial.final_axial_strain "
            f"({_fmt(final)})",
        )
        if i > 0:
            _check(
                problems,
                key,
                strain > snapshots[i - 1],
                f"{_fmt(strain)} is not allowed: snapshot strains must be strictly increasing",
            )

    for name in ("residual_window", "dilatancy_window", "axial_strain_step"):
        window = cfg["analysis"][name]
        _check(
            problems,
            f"analysis.{name}",
            window <= final,
            f"{_fmt(window)} is not allowed: it must be <= biaxial.final_axial_strain "
            f"({_fmt(final)})",
        )
    sieves = cfg["analysis"]["sieves"]
    for i in range(1, len(sieves)):
        _check(
            problems,
            f"analysis.sieves[{i}]",
            sieves[i] > sieves[i - 1],
            f"{_fmt(sieves[i])} m is not allowed: sieve sizes must be strictly increasing",
        )

    crushing = cfg["crushing"]
    _check(
        problems,
        "crushing.final_displacement",
        crushing["final_displacement"] < crushing["diameter"],
        f"{_fmt(crushing['final_displacement'])} m is not allowed: it must be below "
        f"crushing.diameter ({_fmt(crushing['diameter'])} m)",
    )

    damping = cfg["solver"]["damping"]
    if damping["kind"] == "local":
        _check(
            problems,
            "solver.damping.coefficient",
            damping["coefficient"] < 1.0,
            f"{_fmt(damping['coefficient'])} is not allowed: Cundall's alpha (kind 'local') "
            f"must be < 1",
        )
    return problems


def _raise(problems: list[tuple[str, str]]) -> None:
    count = len(problems)
    header = f"invalid configuration ({count} problem{'s' if count != 1 else ''}):"
    lines = [header] + [f"  - {key}: {what}" for key, what in problems]
    raise ConfigError("\n".join(lines), problems)


def validate_config(config: Mapping) -> dict:
    """Validate a complete configuration and return its normalised copy.

    No defaults are filled in here (see :func:`load_config`); use this on a configuration that
    was stored whole, e.g. read back from a run file.

    Parameters
    ----------
    config : mapping
        Every section and key of the vocabulary.

    Returns
    -------
    dict
        A deep copy with ``number`` keys as float and ``integer`` keys as int.

    Raises
    ------
    ConfigError
        Listing every problem, each with its dotted key and what is allowed.
    """
    if not isinstance(config, Mapping):
        raise ConfigError(
            f"the configuration must be a mapping of sections, got {type(config).__name__}",
            [("<top level>", "not a mapping")],
        )
    config = _builtin(config)
    problems = _schema_problems(config)
    if problems:
        _raise(problems)
    problems = []
    normalised = _normalise(config, _schema(), [], problems)
    if problems:
        _raise(problems)
    problems = _cross_field_problems(normalised)
    if problems:
        _raise(problems)
    return normalised


def default_config() -> dict:
    """The full configuration with every key at its schema default.

    Returns
    -------
    dict
        A fresh nested dict; changing it does not affect later calls.
    """
    return validate_config(_defaults(_schema()))


def load_config(path: str | os.PathLike | None = None, overrides: Mapping | None = None) -> dict:
    """Read a YAML configuration, fill in the defaults and validate it.

    Parameters
    ----------
    path : str or path-like, optional
        YAML file with any subset of the vocabulary (an empty file is allowed). None: defaults
        only.
    overrides : mapping, optional
        Applied after the file, with the same deep-merge rule. Keys may be nested mappings or
        dotted keys, e.g. ``{"biaxial.confining_pressures": [1e6]}``.

    Returns
    -------
    dict
        The complete, validated configuration (see :func:`validate_config`).

    Raises
    ------
    ConfigError
        If the file is not valid YAML or not a mapping, or the merged configuration breaks a
        rule; the message names every offending dotted key and what is allowed.
    FileNotFoundError
        If `path` does not exist.

    Notes
    -----
    Deep merge: mappings merge key by key, so an untouched key keeps its default; any other
    value (a number, a string, a whole list) replaces the default.
    """
    schema = _schema()
    merged = _defaults(schema)
    if path is not None:
        document = _read_yaml(path)
        if document is None:
            document = {}
        if not isinstance(document, Mapping):
            raise ConfigError(
                f"{os.fspath(path)}: the configuration must be a mapping of sections "
                f"({', '.join(schema['properties'])}), got {type(document).__name__}",
                [("<top level>", "not a mapping")],
            )
        merged = _merge(merged, document, schema)
    if overrides is not None:
        if not isinstance(overrides, Mapping):
            raise TypeError(f"overrides must be a mapping, got {type(overrides).__name__}")
        merged = _merge(merged, _expand_dotted(overrides), schema)
    return validate_config(merged)


def dump_config(config: Mapping, path: str | os.PathLike | None = None) -> str:
    """Write a configuration as YAML text that :func:`load_config` reads back unchanged.

    Parameters
    ----------
    config : mapping
        A configuration, usually from :func:`load_config`.
    path : str or path-like, optional
        If given, the text is also written there (through a temporary file renamed when
        complete, so a killed process leaves no half-written file).

    Returns
    -------
    str
        The YAML text.
    """
    text = yaml.dump(_plain(config), Dumper=_Dumper, sort_keys=False, allow_unicode=True, width=100)
    if path is not None:
        from .files import write_text_atomically

        write_text_atomically(path, text)
    return text


def _builtin(value: Any) -> Any:
    """Deep copy with builtin types: tuples and NumPy arrays become lists, NumPy scalars numbers.

    Overrides built in code (``np.geomspace(...)`` for a pressure grid) then validate and dump
    like values read from YAML.
    """
    if isinstance(value, Mapping):
        return {key: _builtin(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_builtin(item) for item in value]
    if not isinstance(value, (str, bytes)) and hasattr(value, "tolist") and hasattr(value, "dtype"):
        return _builtin(value.tolist())  # NumPy array or scalar, without importing NumPy
    return copy.deepcopy(value)


def _plain(value: Any) -> Any:
    """Builtin containers only, so safe_dump accepts mappings that are not dicts."""
    if isinstance(value, Mapping):
        return {str(key): _plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    return value
