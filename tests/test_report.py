"""The HTML report and the figure registry: embedding, links, escaping, the manifest."""

import base64
import json
import re
from html.parser import HTMLParser

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

from analysis import figures as figures_module
from analysis.cli import main
from analysis.figures import (FIGURE_WRITERS, read_manifest, rst_escape, write_all_figures,
                              write_manifest)
from analysis.plotting import FigureFile, save_figure
from analysis.report import figure_anchor, render_report, summary_html, write_report


class Parsed(HTMLParser):
    """Ids, link targets, image sources and the text of an HTML document."""

    def __init__(self, document):
        super().__init__()
        self.ids, self.links, self.images, self.text, self.external = [], [], [], [], []
        self.feed(document)

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if "id" in attrs:
            self.ids.append(attrs["id"])
        if tag == "a" and "href" in attrs:
            self.links.append(attrs["href"])
        if tag == "img":
            self.images.append(attrs["src"])
        for key in ("src", "href"):
            value = attrs.get(key, "")
            if value and not value.startswith(("#", "data:")):
                self.external.append(value)
        if tag in ("script", "link", "iframe", "object"):
            self.external.append(tag)

    def handle_data(self, data):
        self.text.append(data)


def synthetic_figures(folder, captions):
    """One small PNG per caption, each with a different colour so their bytes differ."""
    figures = []
    for number, (stem, caption) in enumerate(captions.items()):
        figure = Figure(figsize=(2, 1.5))
        figure.add_subplot().plot([0, 1], [0, number], color=f"C{number}")
        figures.append(save_figure(figure, folder, stem, caption, dpi=50))
    return figures


CAPTIONS = {
    "q_axial_strain": "Deviatoric stress against axial strain.",
    "odd stem é": "Caption with <script>alert('x')</script> & \"quotes\" and *stars*.",
    "traction_separation": "The law.",
}


@pytest.fixture
def manifest(tmp_path):
    figures = synthetic_figures(tmp_path / "figures", CAPTIONS)
    return write_manifest(figures, tmp_path / "figures"), figures


def test_manifest_round_trip_with_relative_paths(manifest, tmp_path):
    path, figures = manifest
    entries = json.loads(path.read_text())
    assert [entry["stem"] for entry in entries] == list(CAPTIONS)
    assert entries[0]["paths"] == ["q_axial_strain.png", "q_axial_strain.svg"]
    # the folder can move: the paths are relative to the manifest
    moved = tmp_path / "moved"
    (tmp_path / "figures").rename(moved)
    back = read_manifest(moved / "manifest.json")
    assert [(f.stem, f.caption) for f in back] == [(f.stem, f.caption) for f in figures]
    assert all(p.exists() and p.parent == moved for f in back for p in f.paths)
    # and a caption file per figure for snakemake --report, with no markup left active
    assert (moved / "captions" / "q_axial_strain.rst").read_text() == \
        "Deviatoric stress against axial strain\\.\n"
    with pytest.raises(ValueError, match="unique"):
        write_manifest(figures + figures[:1], tmp_path / "again")
    with pytest.raises(ValueError, match="plain file names"):
        write_manifest([FigureFile("sub/name", "x", ())], tmp_path / "again")


def test_rst_escape_leaves_no_markup():
    from docutils.core import publish_parts

    text = "*bold* `code` |sub| name_ [1]_ - list .. note:: a\\b"
    body = publish_parts(rst_escape(text), writer="html")["body"]
    assert "<em>" not in body and "<cite>" not in body and "<ul" not in body
    assert body.count("<p>") == 1
    plain = re.sub(r"<[^>]+>", "", body).strip()
    import html

    assert html.unescape(plain) == text


def test_report_embeds_links_and_escapes(manifest, tmp_path):
    path, figures = manifest
    summary = pd.DataFrame({"assembly": ["breakable", "unbreakable"],
                            "peak_deviatoric_stress": [2.03296e6, 4.0241e6],
                            "run_file": ["a<b>.nc", "c&d.nc"]})
    config_text = "cohesive:\n  tensile_strength: 3.0e+6  # <T>\n"
    document = render_report(read_manifest(path), summary, config_text,
                             {"software version": "fdem-lab 9 (git <x>)", "command": "a & b"},
                             units={"peak_deviatoric_stress": "Pa", "assembly": "1"})
    parsed = Parsed(document)
    assert parsed.external == []  # self-contained: nothing loaded from elsewhere
    # every figure: its PNG bytes as a data URI, an anchor, and a link to it
    assert len(parsed.images) == len(CAPTIONS)
    for figure, source in zip(figures, parsed.images):
        assert source == "data:image/png;base64," + base64.b64encode(
            figure.paths[0].read_bytes()).decode()
        anchor = figure_anchor(figure.stem)
        assert anchor in parsed.ids and f"#{anchor}" in parsed.links
    assert figure_anchor("odd stem é") == "fig-odd-stem--"
    # every internal link lands on an id
    assert all(link[1:] in parsed.ids for link in parsed.links)
    assert {"summary", "configuration", "provenance"} <= set(parsed.ids)
    # text is escaped: the caption's script is text, not an element
    text = "".join(parsed.text)
    assert "<script>alert('x')</script>" in text and "<script>" not in document
    assert "a<b>.nc" in text and "c&d.nc" in text
    assert "tensile_strength: 3.0e+6  # <T>" in text
    assert "fdem-lab 9 (git <x>)" in text and "a & b" in text
    # the table: units in the header (not for dimensionless columns), 4 significant digits
    assert "peak_deviatoric_stress (Pa)" in text and "assembly (1)" not in text
    assert "2.033e+06" in text and "4.024e+06" in text


def test_report_refuses_a_figure_without_png(tmp_path):
    figure = Figure()
    svg_only = save_figure(figure, tmp_path, "vector", "caption", formats=("svg",))
    with pytest.raises(ValueError, match="vector"):
        render_report([svg_only], None, None, {})


def test_report_shows_the_replicate_statistics(manifest):
    path, _ = manifest
    summary = pd.DataFrame({"assembly": ["breakable"] * 3 + ["unbreakable"],
                            "confining_pressure": [1e6] * 4, "replicate": [0, 1, 2, 0],
                            "peak_friction_angle": [40.0, 42.0, 44.0, 50.0],
                            "run_file": ["a.nc", "b.nc", "c.nc", "d.nc"]})
    document = render_report(read_manifest(path), summary, None, {},
                             units={"peak_friction_angle": "degree"})
    parsed = Parsed(document)
    assert "replicates" in parsed.ids
    text = "".join(parsed.text)
    assert "peak_friction_angle_mean (degree)" in text
    assert "peak_friction_angle_std (degree)" in text
    assert "n_replicates" in text
    # breakable: mean 42, spread 2; unbreakable: one replicate, no spread
    table = document[document.index('id="replicates"'):]
    assert "<td>42</td>" in table and "<td>2</td>" in table and "<td>–</td>" in table


def test_summary_table_shows_missing_values():
    table = summary_html(pd.DataFrame({"x": [1.0, np.nan]}), {"x": "m"})
    assert "x (m)" in table and "–" in table


def test_registry_runs_every_writer_and_the_cli_report(tmp_path, capsys, monkeypatch):
    calls = []

    def first(combined, runs, out_dir, config):
        calls.append(("first", combined, dict(runs), config["cohesive"]["tensile_strength"]))
        return synthetic_figures(out_dir, {"one": "First."})

    def second(combined, runs, out_dir, config):
        calls.append(("second",))
        return synthetic_figures(out_dir, {"two": "Second.", "three": "Third."})

    # adding a writer is appending to the list
    monkeypatch.setattr(figures_module, "FIGURE_WRITERS", [first, second])
    config = tmp_path / "config.yaml"
    config.write_text("cohesive:\n  tensile_strength: 2.5e+6\n")
    out = tmp_path / "figures"
    assert main(["figures", "--config", str(config), "--out", str(out)]) == 0
    assert calls == [("first", None, {}, 2.5e6), ("second",)]
    assert [f.stem for f in read_manifest(out / "manifest.json")] == ["one", "two", "three"]

    summary = tmp_path / "summary.csv"
    pd.DataFrame({"assembly": ["breakable"], "peak_friction_angle": [42.0]}).to_csv(
        summary, index=False)
    html_path = tmp_path / "reports" / "report.html"
    assert main(["report", "--figures", str(out / "manifest.json"), "--summary", str(summary),
                 "--config", str(config), "--out", str(html_path)]) == 0
    parsed = Parsed(html_path.read_text())
    assert len(parsed.images) == 3 and {"#fig-one", "#fig-two", "#fig-three"} <= set(
        parsed.links)
    text = "".join(parsed.text)
    assert "tensile_strength: 2.5e+6" in text and "42" in text
    assert f"python -m analysis report --figures {out / 'manifest.json'}" in text


def test_registry_holds_the_assembly_and_law_writers():
    from analysis.law_figure import write_law_figures

    assert FIGURE_WRITERS[:2] == [figures_module.write_assembly_run_figures, write_law_figures]


def run_like_assembly(kind):
    """An assembly dataset in a run file's layout: two meshed discs, a void_ratio record."""
    from fdem_core import combine_meshes, mesh_disc, regular_polygon
    from fdem_core.assembly_io import AssemblyData, assembly_dataset, pair_assemblies

    centres = np.array([[0.015, 0.015], [0.045, 0.015]])
    parts = [(nodes + centre, quads) for centre, (nodes, quads) in
             zip(centres, [mesh_disc(0.024, 0.006, seed=k) for k in range(2)])]
    compacted = AssemblyData(
        mesh=combine_meshes(parts), box=[0.0, 0.0, 0.06, 0.03], void_ratio=0.5,
        particle_diameter=np.full(2, 0.024),
        polygons=[regular_polygon(0.024, 10) + centre for centre in centres], kind="compacted",
        seed=3)
    breakable, unbreakable = pair_assemblies(compacted)
    data = breakable if kind == "breakable" else unbreakable
    run = assembly_dataset(data, None).rename({"void_ratio": "initial_void_ratio"})
    run["void_ratio"] = ("record", np.array([0.2, 0.19]))
    run.attrs.update(confining_pressure=5e5)
    return run, breakable


@pytest.mark.parametrize("kind", ["breakable", "unbreakable"])
def test_assembly_figures_from_run_files(tmp_path, kind):
    run, breakable = run_like_assembly(kind)
    written = figures_module.write_assembly_run_figures(None, {"r": run}, tmp_path, {})
    assert [f.stem for f in written] == ["assembly_mesh", "cie_insertion"]
    assert all(p.stat().st_size > 1000 for f in written for p in f.paths)
    # the CIE figure shows CIEs of the breakable assembly, built on the fly from an
    # unbreakable run
    svg = written[1].paths[1].read_text()
    assert 'id="cies"' in svg
    assert breakable.mesh.n_cie > 0
    assert figures_module.write_assembly_run_figures(None, {}, tmp_path, {}) == []


def test_write_all_figures_refuses_two_files_of_one_run(tmp_path):
    import xarray as xr

    ds = xr.Dataset({"axial_strain": ("record", [0.0])},
                    attrs={"assembly_kind": "breakable", "confining_pressure": 5e5,
                           "replicate": 0})
    for name in ("a.nc", "b.nc"):
        ds.to_netcdf(tmp_path / name, engine="netcdf4")
    with pytest.raises(ValueError, match="breakable/sigma3_kPa~500/replicate~0"):
        write_all_figures(None, [tmp_path / "a.nc", tmp_path / "b.nc"], tmp_path / "f",
                          writers=[])


def test_write_report_reads_units_from_the_combined_dataset(manifest, tmp_path):
    import xarray as xr

    path, _ = manifest
    combined = xr.Dataset({"peak_friction_angle": ("run", [42.0],
                                                   {"units": "degree", "long_name": "phi"})},
                          attrs={"source": "fdem-lab 0.1.0 (git abc1234)",
                                 "history": "2026-01-01T00:00:00Z python -m analysis combine"})
    combined.to_netcdf(tmp_path / "biaxial.nc", engine="netcdf4")
    summary = tmp_path / "summary.csv"
    pd.DataFrame({"peak_friction_angle": [42.0]}).to_csv(summary, index=False)
    out = write_report(tmp_path / "r.html", manifest_path=path, summary_path=summary,
                       combined_path=tmp_path / "biaxial.nc", command=["python", "x"])
    text = "".join(Parsed(out.read_text()).text)
    assert "peak_friction_angle (degree)" in text
    assert "fdem-lab 0.1.0 (git abc1234)" in text and "python -m analysis combine" in text
