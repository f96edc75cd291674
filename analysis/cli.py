"""Command line of the analysis package: ``python -m analysis COMMAND ...``.

Commands read netCDF files written by ``fdem_core`` and write figures or tables; each one is
usable by hand and from the Snakefile.
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["main"]


def _assembly_figures(args) -> int:
    from .assembly_figures import write_assembly_figures

    written = write_assembly_figures(args.assembly, args.out, breakable_path=args.breakable,
                                     dpi=args.dpi)
    for path in written:
        print(path)
    return 0


def _combine(args) -> int:
    from fdem_core.config import load_config

    from .combine import combine_runs, write_combined

    dataset, table = combine_runs(args.runs, load_config(args.config), command=sys.argv)
    for path in write_combined(dataset, table, args.out, args.summary):
        print(f"wrote {path}")
    print(f"{len(table)} runs: assemblies {dataset.assembly.values.tolist()}, confining "
          f"pressures {dataset.confining_pressure.values.tolist()} Pa, replicates "
          f"{dataset.replicate.values.tolist()}")
    return 0


def _figures(args) -> int:
    from .figures import MANIFEST_NAME, write_all_figures

    figures = write_all_figures(args.combined, args.runs, args.out, args.config)
    for figure in figures:
        for path in figure.paths:
            print(path)
    print(f"{len(figures)} figures, listed in {args.out}/{MANIFEST_NAME}")
    return 0


def _vtk(args) -> int:
    from .vtk_export import write_run_vtk

    for run in args.runs:
        for path in write_run_vtk(run, args.out):
            print(path)
    return 0


def _report(args) -> int:
    from .report import write_report

    path = write_report(args.out, manifest_path=args.figures, summary_path=args.summary,
                        combined_path=args.combined, config_path=args.config,
                        command=args.command_line)
    print(f"wrote {path}")
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m analysis",
        description="Analysis and figures of fdem_core results (netCDF files).")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    figures = commands.add_parser(
        "assembly-figures",
        help="figures of an assembly: its quad mesh (Fig. 1) and CIE insertion (Fig. 2)",
        description="Draw the assembly with its mesh (assembly_mesh.png/.svg) and one particle "
                    "of the breakable assembly exploded to show its cohesive elements "
                    "(cie_insertion.png/.svg).")
    figures.add_argument("--assembly", required=True, metavar="FILE",
                         help="assembly netCDF file (any kind)")
    figures.add_argument("--breakable", metavar="FILE",
                         help="breakable assembly file for the CIE figure (default: the "
                              "assembly itself if breakable, else its breakable twin)")
    figures.add_argument("--out", required=True, metavar="DIR", help="output folder")
    figures.add_argument("--dpi", type=int, default=200, help="PNG resolution (default 200)")
    figures.set_defaults(handler=_assembly_figures)

    combine = commands.add_parser(
        "combine",
        help="combine biaxial run files into one dataset (results/biaxial.nc) and a summary "
             "table (results/summary.csv)",
        description="Interpolate every run onto a common axial-strain grid, stack the runs "
                    "along assembly, confining_pressure and replicate, and add the per-run "
                    "summary variables (peak and residual strength, dilatancy, breakage).")
    combine.add_argument("runs", nargs="+", metavar="RUN", help="biaxial run files")
    combine.add_argument("--config", metavar="FILE", help="YAML configuration (sections "
                         "biaxial and analysis; default: the package defaults)")
    combine.add_argument("--out", required=True, metavar="FILE", help="combined netCDF file")
    combine.add_argument("--summary", metavar="FILE", help="summary CSV, one row per run")
    combine.set_defaults(handler=_combine)

    all_figures = commands.add_parser(
        "figures",
        help="every figure of the report (PNG and SVG) and their manifest (manifest.json)",
        description="Run every figure writer of analysis.figures.FIGURE_WRITERS on the combined "
                    "dataset and the run files; write the figures, manifest.json (stem, "
                    "caption and files of each) and captions/<stem>.rst into the output "
                    "folder.")
    all_figures.add_argument("runs", nargs="*", metavar="RUN", help="biaxial run files")
    all_figures.add_argument("--combined", metavar="FILE",
                             help="combined dataset (results/biaxial.nc)")
    all_figures.add_argument("--config", metavar="FILE", help="YAML configuration (default: "
                             "the package defaults)")
    all_figures.add_argument("--out", required=True, metavar="DIR", help="figures folder")
    all_figures.set_defaults(handler=_figures)

    vtk = commands.add_parser(
        "vtk",
        help="export the snapshots of run files to VTK (.vtu and .pvd) for ParaView",
        description="Write each snapshot of each run file as <run>_elements_<k>.vtu (quads "
                    "with element_stress, particle_id, fragment_id) and, for breakable runs, "
                    "<run>_cies_<k>.vtu (CIEs as line cells with cie_damage), with the time "
                    "series <run>_elements.pvd and <run>_cies.pvd (open these in ParaView).")
    vtk.add_argument("runs", nargs="+", metavar="RUN", help="run files")
    vtk.add_argument("--out", required=True, metavar="DIR", help="output folder")
    vtk.set_defaults(handler=_vtk)

    report = commands.add_parser(
        "report",
        help="the self-contained HTML report (figures embedded, summary table, "
             "configuration, provenance)",
        description="Write one HTML file with every figure of the manifest embedded as a data "
                    "URI, a table of contents linking each, the summary table, the "
                    "configuration and the provenance; it loads nothing from elsewhere.")
    report.add_argument("--figures", metavar="FILE",
                        help="figure manifest (results/figures/manifest.json)")
    report.add_argument("--summary", metavar="FILE", help="summary CSV (results/summary.csv)")
    report.add_argument("--combined", metavar="FILE",
                        help="combined dataset (units of the summary, provenance of the data)")
    report.add_argument("--config", metavar="FILE",
                        help="configuration YAML shown in the report (results/config.yaml)")
    report.add_argument("--out", required=True, metavar="FILE",
                        help="HTML file (reports/report.html)")
    report.set_defaults(handler=_report)
    return parser


def main(argv=None) -> int:
    """Run one command; returns the exit status (1 with a one-line message on bad input)."""
    args = _parser().parse_args(argv)
    # The command line for provenance: the process's, or the one `argv` stands for.
    args.command_line = sys.argv if argv is None else ["python", "-m", "analysis", *argv]
    try:
        return args.handler(args)
    except (ValueError, FileNotFoundError, OSError) as exc:
        print(f"python -m analysis {args.command}: error: {exc}", file=sys.stderr)
        return 1
