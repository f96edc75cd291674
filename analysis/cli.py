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


def _validity_spec(args):
    from .validity import parse_override, study_spec

    overrides = dict(parse_override(text) for text in args.set or [])
    return study_spec(args.study, study_file=args.study_file, levels=args.levels,
                      kinds=args.kinds, confining_pressure=args.sigma3,
                      replicates=args.replicates, base_config=args.config,
                      overrides=overrides or None)


def _validity_plan(args) -> int:
    from .validity import study_runs, write_plan

    spec = _validity_spec(args)
    path = write_plan(spec, args.workdir)
    runs = study_runs(spec)
    print(f"wrote {path}: {len(runs)} runs on {len({run.specimen for run in runs})} specimens")
    for run in runs:
        print(f"  {run.run_id}  (specimen {run.specimen})")
    return 0


def _validity_prepare(args) -> int:
    from .validity import prepare_specimen, write_plan

    spec = _validity_spec(args)
    write_plan(spec, args.workdir)
    for kind, path in prepare_specimen(spec, args.specimen, args.workdir).items():
        print(f"{kind}: {path}")
    return 0


def _validity_run(args) -> int:
    from .validity import run_study

    statuses = run_study(_validity_spec(args), args.workdir, run_ids=args.run)
    done = sum(status == "done" for _, status in statuses)
    print(f"study {args.study}: {done} run(s) done, {len(statuses) - done} skipped "
          f"(run file present)")
    return 0


def _validity_report(args) -> int:
    from .validity import STUDY_NAMES, write_study_report

    written = write_study_report(args.workdir, args.out, studies=args.study or STUDY_NAMES)
    if not written:
        print(f"no study in {args.workdir} has a plan (run 'validity run' first); "
              f"{args.out} left as it was")
        return 1
    print(f"wrote {args.out}: {', '.join(written)}")
    return 0


def _validity_parser(commands) -> None:
    from .validity import STUDY_NAMES

    validity = commands.add_parser(
        "validity",
        help="validity studies of the biaxial test (sample size, loading rate, mesh, "
             "boundary): run them and write reports/validity.md",
        description="Run a validity study (a ladder of one setting, everything else fixed, "
                    "several replicates per level) and write its section of the Markdown "
                    "report: mean, standard deviation and standard error of the peak and "
                    "residual friction angles and the largest dilatancy angle per level, with a "
                    "convergence verdict. Studies: size (grain count via the box size), rate "
                    "(inertial number), mesh (elements per diameter), boundary (rigid walls "
                    "against the flexible membrane).")
    actions = validity.add_subparsers(dest="validity_command", metavar="ACTION", required=True)

    def study_options(parser):
        parser.add_argument("--study", required=True, choices=STUDY_NAMES)
        parser.add_argument("--study-file", metavar="FILE",
                            help="YAML study file (config/validity.yaml): base configuration, "
                                 "overrides, ladders, sigma_3, replicates; flags win over it")
        parser.add_argument("--config", metavar="FILE",
                            help="base configuration of every run (default: the study file's "
                                 "base_config, else the package defaults)")
        parser.add_argument("--set", action="append", metavar="KEY=VALUE",
                            help="configuration override for every run, value as YAML, e.g. "
                                 "--set biaxial.final_axial_strain=0.004 (repeatable)")
        parser.add_argument("--levels", nargs="+", metavar="VALUE",
                            help="ladder values (size: grain counts, default 50 100 200 400; "
                                 "rate: inertial numbers, default 4e-3 1e-3 2.5e-4; mesh: "
                                 "elements per diameter, default 4 6 8; boundary: rigid "
                                 "flexible)")
        parser.add_argument("--kinds", nargs="+", choices=("breakable", "unbreakable"),
                            help="assembly kinds (default: unbreakable; rate: both)")
        parser.add_argument("--sigma3", type=float, metavar="PA",
                            help="confining pressure of every run, Pa (default 1e6)")
        parser.add_argument("--replicates", type=int, metavar="N",
                            help="replicate assemblies per level (default 3)")
        parser.add_argument("--workdir", default="results/validity", metavar="DIR",
                            help="work folder of the specimens and run files (default "
                                 "results/validity)")

    plan = actions.add_parser("plan", help="write <workdir>/<study>/plan.json and list the runs",
                              description="Validate every run's configuration, write the plan "
                                          "the report reads and list run and specimen ids.")
    study_options(plan)
    plan.set_defaults(handler=_validity_plan)

    prepare = actions.add_parser(
        "prepare", help="assemble, compact and pair one specimen of a study",
        description="Build <workdir>/<study>/specimens/<specimen>/{loose,compacted,breakable,"
                    "unbreakable}.nc, keeping the stages already there.")
    study_options(prepare)
    prepare.add_argument("--specimen", required=True, metavar="ID",
                         help="specimen id (see 'validity plan')")
    prepare.set_defaults(handler=_validity_prepare)

    run = actions.add_parser(
        "run", help="run (or resume) the runs of a study, one after the other",
        description="For every run of the study (or those given with --run): build its "
                    "specimen if needed and run the biaxial test to "
                    "<workdir>/<study>/runs/<run_id>.nc. Runs whose file exists are skipped, "
                    "a killed run resumes from its checkpoint.")
    study_options(run)
    run.add_argument("--run", nargs="+", metavar="RUN_ID",
                     help="only these runs (see 'validity plan')")
    run.set_defaults(handler=_validity_run)

    report = actions.add_parser(
        "report", help="write the sections of the studies with results into a Markdown file",
        description="For every study with a plan in the work folder: tables per ladder level "
                    "(mean, std, SE of the angles; replicates), convergence verdicts and one "
                    "PNG figure (<out without .md>/<study>.png). Only these sections of the "
                    "file are replaced; every other section is kept.")
    report.add_argument("--workdir", default="results/validity", metavar="DIR",
                        help="work folder (default results/validity)")
    report.add_argument("--study", nargs="+", choices=STUDY_NAMES,
                        help="only these studies (default: every study with a plan)")
    report.add_argument("--out", default="reports/validity.md", metavar="FILE",
                        help="Markdown report (default reports/validity.md)")
    report.set_defaults(handler=_validity_report)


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

    _validity_parser(commands)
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
