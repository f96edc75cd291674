# Breakable vs unbreakable biaxial tests over a grid of confining pressures.
#
#   generate (assemble) -> compact -> pair (breakable, unbreakable)
#     -> biaxial for every (assembly, sigma_3, replicate) -> combine -> results/biaxial.nc
#     -> figures (results/figures/, manifest.json) -> report (reports/report.html)
#
# Every rule is a shell call of a documented package command (`python -m fdem_core --help`,
# `python -m analysis --help`); its log line shows how to repeat it by hand. All commands read one
# configuration, results/config.yaml: the workflow's configuration (config/config.yaml, or the
# files given with --configfile), merged onto the package defaults and validated before any job
# runs. Each rule's `params` hold the configuration sections it depends on, so changing a key
# reruns exactly the jobs it affects.
#
# Run:   snakemake --cores all            (what `make run` does)
# Tiny:  snakemake --cores all --configfile config/tiny.yaml
# SLURM: snakemake --workflow-profile config/profiles/slurm --configfile config/paper.yaml
# After a run, Snakemake's own report of it (runtimes, provenance, the figures with captions):
#        snakemake --report reports/snakemake_report.html   (same --configfile as the run)

import json
import os
import sys

from snakemake.utils import min_version, validate

from fdem_core.config import ConfigError, dump_config, load_config

min_version("8.0")


configfile: os.path.join(workflow.basedir, "config", "config.yaml")


# The front page of `snakemake --report`; the figures' captions are registered on rule figures.
report: os.path.join(workflow.basedir, "reports", "captions", "workflow.rst")


# The validity studies read their own study file (see the end of this file), not this
# configuration: take its name out before the configuration is validated.
VALIDITY_FILE = config.pop("validity_file",
                           os.path.join(workflow.basedir, "config", "validity.yaml"))

# Our own validation first: it fills the defaults (from the schema) and names the offending key
# and what is allowed; snakemake's schema validation of the complete result then can only agree.
# (set_default=False: snakemake's default filling cannot descend into keys whose value is null.)
try:
    config.update(load_config(overrides=dict(config)))
except ConfigError as error:
    raise WorkflowError(str(error))
validate(config, os.path.join(workflow.basedir, "config", "config.schema.yaml"),
         set_default=False)

CONFIG_FILE = "results/config.yaml"
os.makedirs("results", exist_ok=True)
_text = dump_config(config)
if not os.path.exists(CONFIG_FILE) or open(CONFIG_FILE).read() != _text:
    with open(CONFIG_FILE + ".tmp", "w") as _handle:
        _handle.write(_text)
    os.replace(CONFIG_FILE + ".tmp", CONFIG_FILE)

# Wildcard value (kPa, as few digits as it needs) -> the configured pressure (Pa), exactly.
PRESSURES = {f"{p / 1e3:g}": p for p in config["biaxial"]["confining_pressures"]}
if len(PRESSURES) != len(config["biaxial"]["confining_pressures"]):
    raise WorkflowError("invalid configuration: biaxial.confining_pressures holds values that "
                        "agree to 6 significant digits in kPa; make them differ more")
REPLICATES = range(config["assembly"]["replicates"])
ASSEMBLIES = ("breakable", "unbreakable")
THREADS = config["solver"]["threads"] or 1
# The package commands run with the Python that runs Snakemake (the project's environment).
PYTHON = sys.executable
RUN = "results/runs/{assembly}/sigma3_kPa~{sigma3_kPa}/replicate~{replicate}.nc"


def sections(*names):
    """The configuration sections a rule depends on, as text for its params."""
    return json.dumps({name: config[name] for name in names}, sort_keys=True)


wildcard_constraints:
    assembly="breakable|unbreakable",
    sigma3_kPa=r"[0-9]+(\.[0-9]+)?(e[+-]?[0-9]+)?",
    replicate=r"[0-9]+",


rule all:
    input:
        "results/biaxial.nc",
        "results/summary.csv",
        "results/figures",
        "reports/report.html",
        "results/vtk",


rule assemble:
    output:
        "results/assemblies/replicate~{replicate}/loose.nc",
    params:
        settings=sections("material", "assembly"),
    log:
        "logs/assemble/replicate~{replicate}.log",
    benchmark:
        "benchmarks/assemble/replicate~{replicate}.tsv"
    shell:
        "{PYTHON} -m fdem_core assemble --config {CONFIG_FILE} --replicate {wildcards.replicate}"
        " --out {output} > {log} 2>&1"


rule compact:
    input:
        rules.assemble.output,
    output:
        "results/assemblies/replicate~{replicate}/compacted.nc",
    params:
        settings=sections("material", "contact", "assembly", "solver"),
    threads: THREADS
    resources:
        mem_mb=2000,
        runtime=60,
    log:
        "logs/compact/replicate~{replicate}.log",
    benchmark:
        "benchmarks/compact/replicate~{replicate}.tsv"
    shell:
        "NUMBA_NUM_THREADS={threads} {PYTHON} -m fdem_core compact --config {CONFIG_FILE}"
        " --assembly {input} --out {output} > {log} 2>&1"


rule pair:
    input:
        rules.compact.output,
    output:
        breakable="results/assemblies/replicate~{replicate}/breakable.nc",
        unbreakable="results/assemblies/replicate~{replicate}/unbreakable.nc",
    params:
        settings=sections("assembly"),
    log:
        "logs/pair/replicate~{replicate}.log",
    shell:
        "{PYTHON} -m fdem_core pair --config {CONFIG_FILE} --assembly {input}"
        " --out {output.breakable} --out-unbreakable {output.unbreakable} > {log} 2>&1"


# A killed biaxial job leaves its checkpoint (RUN + ".checkpoint"); the same command resumes
# from it, so the rerun that Snakemake schedules continues instead of starting over.
rule biaxial:
    input:
        "results/assemblies/replicate~{replicate}/{assembly}.nc",
    output:
        RUN,
    params:
        pressure=lambda wildcards: PRESSURES[wildcards.sigma3_kPa],
        settings=sections("material", "cohesive", "contact", "biaxial", "solver"),
    threads: THREADS
    resources:
        mem_mb=4000,
        runtime=720,
    log:
        "logs/biaxial/{assembly}/sigma3_kPa~{sigma3_kPa}/replicate~{replicate}.log",
    benchmark:
        "benchmarks/biaxial/{assembly}/sigma3_kPa~{sigma3_kPa}/replicate~{replicate}.tsv"
    shell:
        "NUMBA_NUM_THREADS={threads} {PYTHON} -m fdem_core biaxial --config {CONFIG_FILE}"
        " --assembly {input} --confining-pressure {params.pressure} --out {output}"
        " > {log} 2>&1"


rule combine:
    input:
        expand(RUN, assembly=ASSEMBLIES, sigma3_kPa=PRESSURES, replicate=REPLICATES),
    output:
        dataset="results/biaxial.nc",
        summary="results/summary.csv",
    params:
        settings=sections("biaxial", "analysis"),
    log:
        "logs/combine.log",
    shell:
        "{PYTHON} -m analysis combine --config {CONFIG_FILE} --out {output.dataset}"
        " --summary {output.summary} {input} > {log} 2>&1"


# Every figure of analysis.figures.FIGURE_WRITERS, PNG and SVG, with manifest.json (stem,
# caption, files) and captions/<stem>.rst. For `snakemake --report` each PNG is registered
# through the pattern; the caption template includes that figure's own caption file.
rule figures:
    input:
        combined="results/biaxial.nc",
        runs=expand(RUN, assembly=ASSEMBLIES, sigma3_kPa=PRESSURES, replicate=REPLICATES),
    output:
        report(directory("results/figures"), patterns=["{figure}.png"],
               caption=os.path.join(workflow.basedir, "reports", "captions", "figure.rst"),
               category="Figures", labels={"figure": "{figure}"}),
    params:
        settings=sections("material", "cohesive", "contact", "assembly", "biaxial",
                          "analysis"),
    log:
        "logs/figures.log",
    shell:
        "{PYTHON} -m analysis figures --combined {input.combined} --config {CONFIG_FILE}"
        " --out {output} {input.runs} > {log} 2>&1"


# The self-contained HTML report (figures embedded). It shows the whole configuration, so it
# depends on results/config.yaml, which is rewritten only when the configuration changes.
rule report:
    input:
        combined="results/biaxial.nc",
        summary="results/summary.csv",
        figures="results/figures",
        config=CONFIG_FILE,
    output:
        "reports/report.html",
    log:
        "logs/report.log",
    shell:
        "{PYTHON} -m analysis report --combined {input.combined} --summary {input.summary}"
        " --figures {input.figures}/manifest.json --config {input.config} --out {output}"
        " > {log} 2>&1"


# Every snapshot of every run as VTK files for ParaView (python -m analysis vtk): the elements
# with their stresses, particle and fragment ids, the CIEs with their damage, and a .pvd time
# series per run and kind.
rule vtk:
    input:
        expand(RUN, assembly=ASSEMBLIES, sigma3_kPa=PRESSURES, replicate=REPLICATES),
    output:
        directory("results/vtk"),
    log:
        "logs/vtk.log",
    shell:
        "{PYTHON} -m analysis vtk --out {output} {input} > {log} 2>&1"


# --------------------------------------------------------------------------------------------
# Validity studies (python -m analysis validity --help): sample size, loading rate, mesh and
# lateral boundary, each a ladder of one setting with replicates per level. The study file
# (config/validity.yaml; another with --config validity_file=FILE) holds the ladders, sigma_3,
# replicates and base configuration. Targets, each ending with its section of
# reports/validity.md (the report keeps every other section of that file):
#
#   snakemake validity_size --cores 2        (validity_rate, validity_mesh, validity_boundary)
#   snakemake validity --cores 2             (all four studies, one report)
#
# By hand, sequentially: python -m analysis validity run --study size --study-file FILE, then
# python -m analysis validity report.

from analysis.validity import (STUDY_NAMES, run_path, specimen_path, study_runs,
                               study_spec)

VALIDITY_DIR = "results/validity"
VALIDITY_REPORT = "reports/validity.md"
try:
    VALIDITY_RUNS = {name: {run.run_id: run for run in study_runs(study_spec(
                         name, study_file=VALIDITY_FILE))} for name in STUDY_NAMES}
except (ValueError, OSError) as error:
    raise WorkflowError(f"validity study file {VALIDITY_FILE}: {error}")
VALIDITY_OPTIONS = f"--study-file {VALIDITY_FILE} --workdir {VALIDITY_DIR}"


def validity_run_files(*names):
    """The run files of the named studies."""
    return [str(run_path(VALIDITY_DIR, run)) for name in names
            for run in VALIDITY_RUNS[name].values()]


rule validity_specimen:
    output:
        breakable=VALIDITY_DIR + "/{study}/specimens/{specimen}/breakable.nc",
        unbreakable=VALIDITY_DIR + "/{study}/specimens/{specimen}/unbreakable.nc",
    threads: THREADS
    resources:
        mem_mb=2000,
        runtime=120,
    log:
        "logs/validity/{study}/specimens/{specimen}.log",
    shell:
        "NUMBA_NUM_THREADS={threads} {PYTHON} -m analysis validity prepare --study"
        " {wildcards.study} --specimen {wildcards.specimen} {VALIDITY_OPTIONS} > {log} 2>&1"


rule validity_run:
    input:
        lambda wildcards: str(specimen_path(
            VALIDITY_DIR, wildcards.study, VALIDITY_RUNS[wildcards.study][wildcards.run].specimen,
            VALIDITY_RUNS[wildcards.study][wildcards.run].kind)),
    output:
        VALIDITY_DIR + "/{study}/runs/{run}.nc",
    threads: THREADS
    resources:
        mem_mb=4000,
        runtime=720,
    log:
        "logs/validity/{study}/runs/{run}.log",
    benchmark:
        "benchmarks/validity/{study}/runs/{run}.tsv"
    shell:
        "NUMBA_NUM_THREADS={threads} {PYTHON} -m analysis validity run --study {wildcards.study}"
        " --run {wildcards.run} {VALIDITY_OPTIONS} > {log} 2>&1"


for _name in STUDY_NAMES:

    rule:
        name:
            f"validity_{_name}"
        input:
            validity_run_files(_name),
        params:
            study=_name,
        log:
            f"logs/validity/report_{_name}.log",
        shell:
            "{PYTHON} -m analysis validity report --study {params.study} --workdir"
            " {VALIDITY_DIR} --out {VALIDITY_REPORT} > {log} 2>&1"


rule validity:
    input:
        validity_run_files(*STUDY_NAMES),
    log:
        "logs/validity/report.log",
    shell:
        "{PYTHON} -m analysis validity report --workdir {VALIDITY_DIR} --out {VALIDITY_REPORT}"
        " > {log} 2>&1"
