"""Command line: ``python -m fdem_core COMMAND --config FILE --out FILE``.

Every command reads one YAML configuration (``--config``, optional: package defaults otherwise)
and writes its result to ``--out`` (written to a temporary name and renamed when complete).
"""

from __future__ import annotations

import argparse
import json
import sys

from .files import write_text_atomically

__all__ = ["main"]


def _config(args):
    from .config import load_config

    return load_config(args.config)


def _demo(args) -> int:
    from .demo import crush_disc

    result = crush_disc(_config(args))
    if args.out:
        plain = {key: (value.tolist() if hasattr(value, "tolist") else value)
                 for key, value in result.items()}
        write_text_atomically(args.out, json.dumps(plain, indent=1))
    return 0


def _bench(args) -> int:
    from .bench import main as bench_main

    results = bench_main(n_quads=args.quads, steps=args.steps)
    if args.out:
        write_text_atomically(args.out, json.dumps(results, indent=1))
    return 0


def _assemble(args) -> int:
    from .assembly_io import write_assembly
    from .assembly_pipeline import assemble

    config = _config(args)
    loose = assemble(config, replicate=args.replicate, printer=print)
    write_assembly(args.out, loose, config, command=sys.argv)
    print(f"wrote {args.out}")
    return 0


def _compact(args) -> int:
    from .assembly_io import read_assembly, write_assembly
    from .assembly_pipeline import compact

    config = _config(args)
    compacted = compact(read_assembly(args.assembly), config, printer=print)
    write_assembly(args.out, compacted, config, command=sys.argv)
    print(f"wrote {args.out}")
    return 0


def _pair(args) -> int:
    from .assembly_io import read_assembly, write_assembly
    from .assembly_pipeline import pair

    config = _config(args)
    breakable, unbreakable = pair(read_assembly(args.assembly))
    write_assembly(args.out, breakable, config, command=sys.argv)
    write_assembly(args.out_unbreakable, unbreakable, config, command=sys.argv)
    print(f"wrote {args.out} ({breakable.mesh.n_cie} CIEs) and {args.out_unbreakable}")
    return 0


def _crush(args) -> int:
    from .assembly_io import read_assembly
    from .crushing import crushing_dataset, crushing_particle, run_crushing
    from .run_file import write_run

    config = _config(args)
    assembly = read_assembly(args.assembly) if args.assembly is not None else None
    particle = crushing_particle(config, assembly, args.particle)
    result = run_crushing(config, particle, printer=print)
    write_run(args.out, crushing_dataset(result, config, command=sys.argv))
    print(f"wrote {args.out}")
    return 0


def _biaxial(args) -> int:
    from .biaxial import run_biaxial

    config = _config(args)
    run_biaxial(args.assembly, args.confining_pressure, config, args.out, command=sys.argv)
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m fdem_core",
        description="2D FDEM laboratory for crushable granular materials.")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name, help_text, handler):
        sub = commands.add_parser(name, help=help_text, description=help_text)
        sub.add_argument("--config", metavar="FILE", help="YAML configuration (default: the "
                         "package defaults, see fdem_core/config_schema.yaml)")
        sub.add_argument("--out", metavar="FILE", help="where to write the result")
        sub.set_defaults(handler=handler)
        return sub

    assemble = command("assemble", "generate and mesh a loose Voronoi assembly (config "
                       "section 'assembly'); --out: assembly netCDF", _assemble)
    assemble.add_argument("--replicate", type=int, default=0,
                          help="replicate index r, seed = assembly.seed + r (default 0)")
    compact = command("compact", "compact a loose assembly between four servo walls and "
                      "unload it to the seating pressure; --out: assembly netCDF", _compact)
    compact.add_argument("--assembly", metavar="FILE", required=True,
                         help="loose assembly (from 'assemble')")
    pair = command("pair", "write the breakable (--out) and unbreakable (--out-unbreakable) "
                   "twins of a compacted assembly", _pair)
    pair.add_argument("--assembly", metavar="FILE", required=True,
                      help="compacted assembly (from 'compact')")
    pair.add_argument("--out-unbreakable", metavar="FILE", required=True,
                      help="where to write the unbreakable twin")
    crush = command("crush", "single-particle crushing test: one breakable particle (config "
                    "section 'crushing') between rigid platens; --out: run netCDF",
                    _crush)
    crush.add_argument("--assembly", metavar="FILE", help="assembly file to take the "
                       "particle from (crushing.shape: assembly_particle)")
    crush.add_argument("--particle", metavar="N", type=int, help="index of the particle in "
                       "--assembly (default: the one whose centroid is nearest the box centre)")
    biaxial = command("biaxial", "consolidate an assembly to the confining pressure and shear "
                      "it between rigid platens (config sections 'biaxial', 'solver'); --out: "
                      "run netCDF, resumed from its checkpoint if one exists", _biaxial)
    biaxial.add_argument("--assembly", metavar="FILE", required=True,
                         help="breakable or unbreakable assembly (from 'pair')")
    biaxial.add_argument("--confining-pressure", metavar="PA", type=float, required=True,
                         help="confining pressure sigma_3 (Pa)")
    command("demo", "crush one breakable disc between rigid platens (config section "
            "'crushing') and print the force, breakage and energy ledger", _demo)
    bench = command("bench", "print bulk element-steps per second of a breakable disc packing "
                    "with contact active, on 1 and on all threads", _bench)
    bench.add_argument("--quads", type=int, default=10_000, help="number of quads (default "
                       "10000)")
    bench.add_argument("--steps", type=int, default=2000, help="timed steps (default 2000)")
    return parser


# Commands whose result is a file: --out is required for them.
_WRITES_A_FILE = ("assemble", "compact", "pair", "biaxial", "crush")


def main(argv=None) -> int:
    """Run the command line; returns the exit status."""
    from .config import ConfigError

    parser = _parser()
    args = parser.parse_args(argv)
    if args.command in _WRITES_A_FILE and not args.out:
        parser.error(f"{args.command}: --out FILE is required")
    try:
        return args.handler(args)
    except (ConfigError, FileNotFoundError, ValueError, RuntimeError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
