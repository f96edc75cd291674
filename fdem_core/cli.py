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
    from .bench import (CASES, DEFAULT_ELEMENT_STEPS, DEFAULT_MIN_CHUNK_STEPS,
                        DEFAULT_MIN_SECONDS, DEFAULT_SIZES)
    from .bench import main as bench_main

    sizes = args.sizes or ([400] if args.quick else list(DEFAULT_SIZES))
    element_steps = args.element_steps or (2e5 if args.quick else DEFAULT_ELEMENT_STEPS)
    min_seconds = args.min_seconds
    if min_seconds is None:
        min_seconds = 0.0 if args.quick else DEFAULT_MIN_SECONDS
    if min_seconds < 0:
        raise ValueError(f"--min-seconds must be >= 0, got {min_seconds}")
    min_chunk_steps = args.min_chunk_steps
    if min_chunk_steps is None:
        min_chunk_steps = 0 if args.quick else DEFAULT_MIN_CHUNK_STEPS
    if min_chunk_steps < 0:
        raise ValueError(f"--min-chunk-steps must be >= 0, got {min_chunk_steps}")
    results = bench_main(sizes=sizes, cases=args.cases or list(CASES), threads=args.threads,
                         element_steps=element_steps, akantu=not args.no_akantu,
                         profile=not args.no_profile, report=args.report,
                         command=" ".join(["python -m fdem_core"] + sys.argv[1:]),
                         min_seconds=min_seconds, min_chunk_steps=min_chunk_steps)
    if args.out:
        write_text_atomically(args.out, json.dumps(results, indent=1, default=str))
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
    bench = command("bench", "throughput benchmark (issue 5): bulk element-steps per second of "
                    "an unbreakable mesh, a breakable mesh without contact and a breakable "
                    "biaxial assembly with contact and fracture, at several sizes and thread "
                    "counts; Akantu on the same mesh when installed; compile time, memory, a "
                    "profile of the biaxial step and the issue's targets; --out: the figures "
                    "as JSON", _bench)
    bench.add_argument("--sizes", type=int, nargs="+", metavar="N", help="approximate quad "
                       "counts (default 1000 10000 100000; --quick: 400)")
    bench.add_argument("--cases", nargs="+", choices=("unbreakable", "breakable", "biaxial"),
                       help="cases to run (default all)")
    bench.add_argument("--threads", type=int, nargs="+", default=[1, 2], metavar="T",
                       help="Numba thread counts (default 1 2)")
    bench.add_argument("--element-steps", type=float, metavar="N", help="bulk element-steps "
                       "per timed run, steps = N / quads (default 4e6: a few seconds; "
                       "--quick: 2e5)")
    bench.add_argument("--min-seconds", type=float, metavar="S", help="shortest timed run on "
                       "the fewest threads (s): cheap cases get more steps than --element-steps "
                       "gives (default 2; --quick: 0, off)")
    bench.add_argument("--min-chunk-steps", type=int, metavar="N", help="fewest steps per "
                       "run() call of a timed run, where the sizes and thread counts take turns "
                       "(default 50; --quick: 0, off)")
    bench.add_argument("--quick", action="store_true", help="smallest size and few steps: a "
                       "check that everything runs, not a measurement")
    bench.add_argument("--no-akantu", action="store_true", help="skip the Akantu comparison")
    bench.add_argument("--no-profile", action="store_true", help="skip the biaxial profile")
    bench.add_argument("--report", metavar="FILE", help="write the Markdown report (e.g. "
                       "reports/benchmark.md)")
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
