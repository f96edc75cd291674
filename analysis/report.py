"""The self-contained HTML report of a workflow run: ``reports/report.html`` (issue 7).

One file that opens anywhere without the results folder or a network: every figure's PNG is
embedded as a ``data:image/png;base64`` URI, the styles are inline, and nothing is fetched
(no scripts, no fonts, no CDN). Sections, each reachable from the table of contents at the top:

1. the figures in manifest order, each an anchor ``#fig-<stem>`` with its caption;
2. the summary table (``results/summary.csv``, one row per run), units in the column headers
   taken from the combined dataset's variables where it is given;
3. the configuration (YAML) the results were computed with;
4. provenance: the software version and git commit that wrote the report, the ones recorded in
   the combined dataset (``source``, ``history``), the date (UTC) and the command line.

All text from files (captions, table cells, configuration) is HTML-escaped.
"""

from __future__ import annotations

import base64
import html
import re
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import pandas as pd

from fdem_core.files import write_text_atomically

from .metrics import REPLICATE_KEYS, replicate_statistics
from .plotting import FigureFile

__all__ = ["figure_anchor", "provenance", "render_report", "summary_html", "write_report"]

TITLE = "Breakable vs unbreakable biaxial tests: report"

_STYLE = """
body { font-family: sans-serif; max-width: 70rem; margin: 2rem auto; padding: 0 1rem;
       line-height: 1.45; color: #222; }
h1, h2, h3 { line-height: 1.2; }
nav ol { columns: 2; }
figure { margin: 2rem 0; border-top: 1px solid #ccc; padding-top: 1rem; }
figure img { max-width: 100%; height: auto; }
figcaption { font-size: 0.95rem; color: #333; }
table { border-collapse: collapse; font-size: 0.85rem; }
th, td { border: 1px solid #bbb; padding: 0.25rem 0.5rem; text-align: right; }
th { background: #f0f0f0; }
td:first-child, th:first-child { text-align: left; }
pre { background: #f7f7f7; padding: 0.75rem; overflow-x: auto; font-size: 0.85rem; }
dt { font-weight: bold; } dd { margin: 0 0 0.5rem 1.5rem; font-family: monospace; }
.table-wrap { overflow-x: auto; }
"""


def figure_anchor(stem: str) -> str:
    """HTML id of a figure: ``fig-`` and the stem with anything but ``[A-Za-z0-9_-]`` as ``-``."""
    return "fig-" + re.sub(r"[^A-Za-z0-9_-]", "-", str(stem))


def _png_of(figure: FigureFile) -> Path:
    for path in figure.paths:
        if Path(path).suffix.lower() == ".png":
            return Path(path)
    raise ValueError(f"figure {figure.stem!r} has no PNG file (paths: "
                     f"{', '.join(str(p) for p in figure.paths)})")


def _data_uri(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def summary_html(table: pd.DataFrame, units: Mapping[str, str] | None = None) -> str:
    """The summary table as an HTML ``<table>`` (escaped; 4 significant digits).

    Parameters
    ----------
    table : pandas.DataFrame
        One row per run.
    units : mapping of str to str, optional
        Units of columns, shown in the header as ``name (units)``; ``"1"`` (dimensionless)
        is not shown.
    """
    units = units or {}
    shown = table.rename(columns={
        column: f"{column} ({units[column]})" if units.get(column) not in (None, "", "1")
        else column for column in table.columns})
    return shown.to_html(index=False, escape=True, na_rep="–", border=0,
                         float_format=lambda value: f"{value:.4g}")


def provenance(command: Sequence[str] | str | None = None,
               data_attrs: Mapping | None = None) -> dict[str, str]:
    """What made the report, and the data, as ``{label: text}`` in display order.

    Parameters
    ----------
    command : sequence of str or str, optional
        The command line (default ``sys.argv``).
    data_attrs : mapping, optional
        Global attributes of the combined dataset (``source``, ``history``).
    """
    from fdem_core.provenance import git_revision, history_line, software_version

    # history_line: "<UTC time stamp> <command>", the command shell-quoted, python -m shown
    stamp, text = history_line(sys.argv if command is None else command).split(" ", 1)
    items = {
        "software version": software_version(),
        "git commit": git_revision(),
        "date (UTC)": stamp,
        "command": text,
    }
    for key in ("source", "history"):
        if data_attrs and key in data_attrs:
            items[f"combined dataset {key}"] = str(data_attrs[key])
    return items


def render_report(figures: Sequence[FigureFile], summary: pd.DataFrame | None,
                  config_text: str | None, provenance_items: Mapping[str, str],
                  units: Mapping[str, str] | None = None, title: str = TITLE) -> str:
    """The report as one HTML document (a string).

    Parameters
    ----------
    figures : sequence of FigureFile
        In display order; each needs a PNG among its paths.
    summary : pandas.DataFrame or None
        The summary table (None: the section says it is missing).
    config_text : str or None
        The configuration as YAML text.
    provenance_items : mapping of str to str
        Label and text of each provenance line (see :func:`provenance`).
    units : mapping of str to str, optional
        Units of summary columns.
    title : str, optional

    Raises
    ------
    ValueError
        If two figures share a stem (their anchors would collide) or a figure has no PNG.
    FileNotFoundError
        If a figure's PNG does not exist.
    """
    escape = html.escape
    anchors = [figure_anchor(figure.stem) for figure in figures]
    if len(set(anchors)) != len(anchors):
        raise ValueError("figure stems must give unique anchors, got "
                         f"{[figure.stem for figure in figures]}")
    toc = ['<nav id="contents"><h2>Contents</h2><ol>',
           '<li><a href="#figures">Figures</a><ol>']
    toc += [f'<li><a href="#{anchor}">{escape(figure.stem)}</a></li>'
            for figure, anchor in zip(figures, anchors)]
    toc += ['</ol></li>', '<li><a href="#summary">Summary table</a></li>',
            '<li><a href="#configuration">Configuration</a></li>',
            '<li><a href="#provenance">Provenance</a></li>', '</ol></nav>']

    body = ['<section id="figures"><h2>Figures</h2>']
    if not figures:
        body.append("<p>No figures.</p>")
    for number, (figure, anchor) in enumerate(zip(figures, anchors), start=1):
        caption = escape(figure.caption)
        body.append(
            f'<figure id="{anchor}"><img src="{_data_uri(_png_of(figure))}" '
            f'alt="{caption}"><figcaption><strong>Figure {number} '
            f'({escape(figure.stem)}).</strong> {caption}</figcaption></figure>')
    body.append("</section>")

    body.append('<section id="summary"><h2>Summary table</h2>')
    if summary is None:
        body.append("<p>No summary table was given.</p>")
    else:
        body.append(f"<p>One row per run ({len(summary)} runs).</p>")
        body.append(f'<div class="table-wrap">{summary_html(summary, units)}</div>')
        if set(REPLICATE_KEYS) <= set(summary.columns):
            across = replicate_statistics(summary.drop(columns=["run_file"], errors="ignore"))
            across_units = {f"{name}_{kind}": unit for name, unit in (units or {}).items()
                            for kind in ("mean", "std")}
            body.append('<h3 id="replicates">Across replicates</h3><p>Mean and sample '
                        'standard deviation over the replicates of each assembly and confining '
                        'pressure (a single replicate has no spread: –).</p>')
            body.append(f'<div class="table-wrap">{summary_html(across, across_units)}</div>')
    body.append("</section>")

    body.append('<section id="configuration"><h2>Configuration</h2>')
    body.append(f"<pre>{escape(config_text)}</pre>" if config_text
                else "<p>No configuration was given.</p>")
    body.append("</section>")

    body.append('<section id="provenance"><h2>Provenance</h2><dl>')
    body += [f"<dt>{escape(str(label))}</dt><dd>{escape(str(text))}</dd>"
             for label, text in provenance_items.items()]
    body.append("</dl></section>")

    return "\n".join([
        "<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{escape(title)}</title>", f"<style>{_STYLE}</style>", "</head>", "<body>",
        f"<h1>{escape(title)}</h1>", *toc, *body, "</body>", "</html>", ""])


def write_report(out, manifest_path=None, summary_path=None, combined_path=None,
                 config_path=None, command: Sequence[str] | str | None = None) -> Path:
    """Read the workflow's outputs and write the report atomically.

    Parameters
    ----------
    out : path-like
        The HTML file (``reports/report.html``).
    manifest_path : path-like, optional
        Figure manifest (``results/figures/manifest.json``, :mod:`analysis.figures`).
    summary_path : path-like, optional
        Summary CSV (``results/summary.csv``).
    combined_path : path-like, optional
        Combined dataset, for the summary's units and the data's provenance.
    config_path : path-like, optional
        The configuration YAML shown in the report (``results/config.yaml``).
    command : sequence of str or str, optional
        Command line for the provenance (default ``sys.argv``).
    """
    from .figures import read_manifest

    figures = read_manifest(manifest_path) if manifest_path is not None else []
    summary = pd.read_csv(summary_path) if summary_path is not None else None
    units, data_attrs = {}, None
    if combined_path is not None:
        import xarray as xr

        with xr.open_dataset(combined_path, engine="netcdf4") as combined:
            units = {name: str(combined[name].attrs["units"]) for name in combined.variables
                     if "units" in combined[name].attrs}
            data_attrs = dict(combined.attrs)
    config_text = Path(config_path).read_text("utf-8") if config_path is not None else None
    document = render_report(figures, summary, config_text, provenance(command, data_attrs),
                             units)
    return write_text_atomically(out, document)
