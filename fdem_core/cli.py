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


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m fdem_core",
        description="2D FDEM laboratory for crushable granular materials.")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name, help_text, handler):
        sub = commands.add_parser(name, help=help_text, description=help_text)
        sub.add_argument("--config", metavar="FILE", help="YAML configuration (default: the "
                         "package defaults, see fdem_core/config_schema.yaml)")
        sub.add_argument("--out", metavar="FILE", help="where to write the result (JSON)")
        sub.set_defaults(handler=handler)
        return sub

    command("demo", "crush one breakable disc between rigid platens (config section "
            "'crushing') and print the force, breakage and energy ledger", _demo)
    bench = command("bench", "print bulk element-steps per second of a breakable disc packing "
                    "with contact active, on 1 and on all threads", _bench)
    bench.add_argument("--quads", type=int, default=10_000, help="number of quads (default "
                       "10000)")
    bench.add_argument("--steps", type=int, default=2000, help="timed steps (default 2000)")
    return parser


def main(argv=None) -> int:
    """Run the command line; returns the exit status."""
    from .config import ConfigError

    args = _parser().parse_args(argv)
    try:
        return args.handler(args)
    except (ConfigError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
