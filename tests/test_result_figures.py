"""analysis.result_figures on a small synthetic set of run files: every figure draws what it
should (lines per pressure and replicate, replicate means, crack segments = failed CIEs,
known work densities and gradings), and the writer returns every stem once, PNG and SVG."""

import math

import numpy as np
import pytest
import xarray as xr
from matplotlib.colors import to_hex

from analysis.breakage import EINAV_FRACTAL_EXPONENT
from analysis.combine import combine_runs
from analysis.plotting import axis_label
from analysis.result_figures import (ENERGY_STACK, MODE_COLOURS, RESULT_FIGURE_STEMS,
                                     plot_breakage_strain, plot_breakage_work, plot_crack_maps,
                                     plot_energy_budget, plot_final_breakage,
                                     plot_friction_angles, plot_size_distributions,
                                     plot_stress_strain, write_result_figures)
from fdem_core.config import load_config

CONFIG = load_config(overrides={"biaxial.final_axial_strain": 0.02,
                                "biaxial.snapshot_axial_strains": [0.0, 0.02],
                                "analysis.axial_strain_step": 0.005,
                                "analysis.residual_window": 0.005,
                                "analysis.dilatancy_window": 0.005})
PRESSURES = (5e5, 1e6)
REPLICATES = (0, 1)
UNIT = 1e-3  # m, side of every square element
N_RECORD = 21
# CIE damage at the last snapshot: 3 failed (1), 2 partly damaged, 3 intact
LAST_DAMAGE = np.array([1.0, 1.0, 1.0, 0.5, 0.2, 0.0, 0.0, 0.0])
N_FAILED, N_DAMAGED = 3, 2
VOID_RATIO_0 = 0.2
WORK_0, WORK_RATE = 5.0, 1000.0  # J/m at the start of shear, J/m per unit axial strain


def grain_mesh():
    """Two grains of 2 x 2 unit squares, every element with its own four nodes (as in a
    breakable mesh), and a CIE on each of the 4 internal edges of each grain (8 in all)."""
    nodes, quads, particle, cie = [], [], [], []
    corner = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    for grain in range(2):
        index = {}
        for j in range(2):
            for i in range(2):
                element = len(quads)
                index[i, j] = element
                nodes.extend(corner + (i + 3 * grain, j))
                quads.append(4 * element + np.arange(4))
                particle.append(grain)
        for j in range(2):  # vertical edges: right face of (0, j), left face of (1, j)
            a, b = index[0, j], index[1, j]
            cie.append([4 * a + 1, 4 * a + 2, 4 * b + 3, 4 * b + 0])
        for i in range(2):  # horizontal edges: top face of (i, 0), bottom face of (i, 1)
            a, b = index[i, 0], index[i, 1]
            cie.append([4 * a + 3, 4 * a + 2, 4 * b + 1, 4 * b + 0])
    return (np.array(nodes) * UNIT, np.array(quads), np.array(particle), np.array(cie))


def q_scale(kind, pressure, replicate):
    """Peak deviatoric stress of each synthetic run (Pa): replicate 1 is 10 % stronger."""
    return pressure * (2.0 if kind == "unbreakable" else 1.5) * (1.1 if replicate else 1.0)


def run_dataset(kind, pressure, replicate):
    strain = np.linspace(0.0, 0.02, N_RECORD)
    q = q_scale(kind, pressure, replicate) * np.sin(np.pi * strain / 0.04)  # peak at the end
    breakable = kind == "breakable"
    tensile = np.round(np.linspace(0, 2 * breakable, N_RECORD))
    shear = np.round(np.linspace(0, 1 * breakable, N_RECORD))
    work = WORK_0 + WORK_RATE * strain
    records = {
        "axial_strain": strain, "deviatoric_stress": q, "sigma_3": np.full(N_RECORD, pressure),
        "mobilized_friction_angle": np.degrees(np.arcsin(q / (q + 2 * pressure))),
        "volumetric_strain": -0.1 * strain, "void_ratio": VOID_RATIO_0 + strain,
        "broken_cie": tensile + shear, "broken_cie_tensile": tensile, "broken_cie_shear": shear,
        "external_work": work, "strain_energy": 0.3 * work, "cohesive_energy": 0.05 * work,
        "contact_energy": 0.05 * work, "fracture_energy": 0.1 * work * breakable,
        "friction_energy": 0.2 * work, "damping_energy": (0.399 - 0.1 * breakable) * work,
        "kinetic_energy": 0.0 * work, "energy_balance_error": 1e-3 * work,
    }
    ds = xr.Dataset({name: ("record", values, {"units": "J m-1" if "energ" in name or
                                               name == "external_work" else "1",
                                               "long_name": name.replace("_", " ")})
                     for name, values in records.items()})
    ds["deviatoric_stress"].attrs.update(units="Pa", long_name="deviatoric stress q")
    ds["axial_strain"].attrs["long_name"] = "axial strain"
    position, quads, particle, cie = grain_mesh()
    ds["node_reference_position"] = (("node", "xy"), position, {"units": "m"})
    ds["element_nodes"] = (("element", "corner"), quads)
    ds["element_particle"] = ("element", particle)
    # the last snapshot: squeezed by 2 % vertically; grain 0 split into its two columns
    deformed = position * np.array([1.0, 0.98])
    ds["node_position"] = (("snapshot", "node", "xy"), np.stack([position, deformed]),
                           {"units": "m", "long_name": "current node position"})
    ds["snapshot_step"] = ("snapshot", np.array([0, 100]))
    ds = ds.assign_coords(snapshot_axial_strain=("snapshot", [0.0, 0.02]))
    ds["fragment_id"] = (("snapshot", "element"), np.array([[0, 0, 0, 0, 1, 1, 1, 1],
                                                            [0, 1, 0, 1, 2, 2, 2, 2]]))
    if breakable:
        ds["cie_nodes"] = (("cie", "corner"), cie)
        ds["cie_damage"] = (("snapshot", "cie"), np.stack([np.zeros(8), LAST_DAMAGE]),
                            {"units": "1", "long_name": "damage of each CIE"})
    ds.attrs.update(assembly_kind=kind, confining_pressure=pressure, replicate=replicate)
    return ds


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    folder = tmp_path_factory.mktemp("runs")
    paths, runs = [], {}
    for kind in ("breakable", "unbreakable"):
        for pressure in PRESSURES:
            for replicate in REPLICATES:
                run_id = f"{kind}/sigma3_kPa~{pressure / 1e3:g}/replicate~{replicate}"
                path = folder / f"{kind}_{pressure:g}_{replicate}.nc"
                run_dataset(kind, pressure, replicate).to_netcdf(path)
                paths.append(path)
                runs[run_id] = xr.open_dataset(path)
    combined, _ = combine_runs(paths, CONFIG)
    yield combined, runs
    for ds in runs.values():
        ds.close()


def lines_of(ax):
    return [line for line in ax.get_lines() if line.get_xdata().size]


def test_combine_adds_einav_and_the_final_fractions_by_mode(synthetic):
    combined, _ = synthetic
    breakable = combined.sel(assembly="breakable", confining_pressure=5e5, replicate=0)
    # grain 0 (half the area) split into halves of size d_M / sqrt 2; finest = one element,
    # d_M / 2: Bt = 0.5 log10(sqrt 2); Hardin Bp = log10 2 -> Br = 0.25; Einav's
    # Bp* = (1 - 0.5^a) / (a ln 10) with a = 0.5.
    total = 0.5 * math.log10(math.sqrt(2.0))
    a = EINAV_FRACTAL_EXPONENT
    assert float(breakable.relative_breakage) == pytest.approx(0.25)
    assert float(breakable.einav_breakage) == pytest.approx(
        total / ((1 - 0.5 ** a) / (a * math.log(10))))
    assert float(breakable.final_tensile_broken_cie_fraction) == pytest.approx(2 / 8)
    assert float(breakable.final_shear_broken_cie_fraction) == pytest.approx(1 / 8)
    unbreakable = combined.sel(assembly="unbreakable", confining_pressure=5e5, replicate=0)
    assert float(unbreakable.final_tensile_broken_cie_fraction) == 0.0


def test_stress_strain_has_both_assemblies_per_pressure_as_replicate_means(synthetic):
    combined, _ = synthetic
    figure, caption = plot_stress_strain(combined)
    axes = np.array(figure.axes).reshape(2, len(PRESSURES))
    for row in range(2):
        assert sum(len(lines_of(ax)) for ax in axes[row]) == 2 * len(PRESSURES)
    q_axes = axes[0, 1]  # sigma_3 = 1 MPa
    breakable = next(line for line in lines_of(q_axes) if line.get_label() == "breakable")
    strain = combined.axial_strain.values
    expected = (q_scale("breakable", 1e6, 0) + q_scale("breakable", 1e6, 1)) / 2 * np.sin(
        np.pi * strain / 0.04)
    np.testing.assert_allclose(breakable.get_ydata(), expected, rtol=1e-9, atol=1e-6)
    # two replicates: a min-max band per assembly
    assert len(q_axes.collections) == 2
    assert q_axes.get_ylabel().replace("\n", " ") == axis_label(combined.deviatoric_stress)
    assert "mean of 2 replicates" in caption


def test_friction_angles_per_assembly_and_kind(synthetic):
    combined, _ = synthetic
    figure, _ = plot_friction_angles(combined)
    (ax,) = figure.axes
    assert len(ax.containers) == 4  # peak and residual, both assemblies
    peak = next(c for c in ax.containers if c.get_label() == "unbreakable, peak")
    expected = [combined.peak_friction_angle.sel(assembly="unbreakable",
                                                 confining_pressure=p).mean().item()
                for p in PRESSURES]
    np.testing.assert_allclose(peak.lines[0].get_ydata(), expected)
    np.testing.assert_allclose(peak.lines[0].get_xdata(), np.array(PRESSURES) / 1e3)
    assert "(kPa)" in ax.get_xlabel()


def test_breakage_strain_three_modes_per_breakable_run(synthetic):
    _, runs = synthetic
    figure, caption = plot_breakage_strain(runs)
    assert len(figure.axes) == len(PRESSURES)
    for ax in figure.axes:
        lines = lines_of(ax)
        assert len(lines) == 3 * len(REPLICATES)
        final = {line.get_label().split(",")[0]: line.get_ydata()[-1] for line in lines}
        assert final == pytest.approx({"tensile": 2 / 8, "shear": 1 / 8, "total": 3 / 8})
    assert "unbreakable" not in caption and "breakable/sigma3_kPa~500/replicate~1" in caption


def test_final_breakage_draws_modes_and_indices(synthetic):
    combined, _ = synthetic
    figure, caption = plot_final_breakage(combined)
    modes, indices = figure.axes
    assert {c.get_label() for c in modes.containers} == {"tensile", "shear", "total"}
    assert {c.get_label() for c in indices.containers} == {"Hardin Br", "Marsal Bg",
                                                                    "Einav Br*"}
    hardin = next(c for c in indices.containers if c.get_label() == "Hardin Br")
    np.testing.assert_allclose(hardin.lines[0].get_ydata(), [0.25, 0.25])


def test_breakage_work_is_shear_work_over_the_initial_sample_area(synthetic):
    _, runs = synthetic
    figure, _ = plot_breakage_work(runs)
    (ax,) = figure.axes
    lines = lines_of(ax)
    assert len(lines) == len(PRESSURES) * len(REPLICATES)
    # 8 unit elements of (1 mm)² at e0 = 0.2: A0 = 9.6e-6 m²; work since the start of shear
    # at eps_a = 0.02 is 1000 x 0.02 = 20 J/m
    area = 8 * UNIT ** 2 * (1 + VOID_RATIO_0)
    for line in lines:
        assert line.get_xdata()[0] == 0.0
        assert line.get_xdata()[-1] == pytest.approx(WORK_RATE * 0.02 / area)
        assert line.get_ydata()[-1] == pytest.approx(3 / 8)
    assert "(J m-3)" in ax.get_xlabel().replace("\n", " ")


def test_crack_maps_draw_one_segment_per_failed_cie(synthetic):
    _, runs = synthetic
    figure, caption = plot_crack_maps(runs)
    panels = [ax for ax in figure.axes if ax.get_label() != "<colorbar>"]
    assert len(panels) == len(PRESSURES) * len(REPLICATES)
    for ax in panels:
        by_gid = {c.get_gid(): c for c in ax.collections}
        assert len(by_gid["failed_cie"].get_segments()) == N_FAILED
        assert len(by_gid["damaged_cie"].get_segments()) == N_DAMAGED
        assert by_gid["damaged_cie"].get_clim() == (0.0, 1.0)
        np.testing.assert_allclose(sorted(by_gid["damaged_cie"].get_array()), [0.2, 0.5])
        # the mesh is the last snapshot's: 8 squares squeezed to 0.98 of their height
        polygons = by_gid["mesh"].get_paths()
        assert len(polygons) == 8
        assert polygons[0].vertices[:, 1].max() == pytest.approx(0.98 * UNIT)
        # the first failed CIE is grain 0's lower vertical edge x = 1 mm, y from 0 to 0.98 mm
        first = by_gid["failed_cie"].get_segments()[0]
        np.testing.assert_allclose(first, [[UNIT, 0.0], [UNIT, 0.98 * UNIT]])
    assert "failure mode" in caption
    assert {to_hex(c) for c in by_gid["failed_cie"].get_colors()} == {"#d62728"}


def test_size_distributions_before_and_after_per_pressure(synthetic):
    _, runs = synthetic
    figure, _ = plot_size_distributions(runs)
    assert len(figure.axes) == len(PRESSURES)
    d_max = 1e3 * math.sqrt(4 * 4 * UNIT ** 2 / math.pi)  # mm, a grain of 4 elements
    for ax in figure.axes:
        lines = lines_of(ax)
        assert len(lines) == 2 * len(REPLICATES) + 1  # before, after per replicate; fractal
        assert ax.get_xscale() == "log"
        after = next(line for line in lines if line.get_label() == "after")
        # after: half the area in halves of size d_max / sqrt 2, the other half at d_max
        np.testing.assert_allclose(after.get_xdata(), [d_max / math.sqrt(2)] * 3 + [d_max])
        np.testing.assert_allclose(after.get_ydata(), [0, 25, 50, 100])
        before = next(line for line in lines if line.get_label() == "before")
        np.testing.assert_allclose(before.get_ydata(), [0, 50, 100])


def test_energy_budget_one_panel_per_run(synthetic):
    _, runs = synthetic
    figure, caption = plot_energy_budget(runs)
    panels = [ax for ax in figure.axes if ax.has_data()]
    assert len(panels) == len(runs)
    for ax in panels:
        assert len(ax.collections) == len(ENERGY_STACK)
        labels = [line.get_label() for line in lines_of(ax)]
        assert labels == ["external work", "energy balance error"]
    # the drawn stack's top plus the drawn error is the drawn external work (the synthetic
    # ledger closes: the terms sum to 0.999 W, the error is 0.001 W)
    ax = panels[0]
    top = ax.collections[-1].get_paths()[0].vertices[:, 1].max()
    work, error = (line.get_ydata()[-1] for line in lines_of(ax))
    assert top + error == pytest.approx(work) and error == pytest.approx(1e-3 * work)
    assert all(run_id in caption for run_id in runs)


def test_writer_returns_every_stem_once_as_png_and_svg(synthetic, tmp_path):
    combined, runs = synthetic
    written = write_result_figures(combined, runs, tmp_path, CONFIG, dpi=50)
    assert [f.stem for f in written] == list(RESULT_FIGURE_STEMS)
    assert len(set(RESULT_FIGURE_STEMS)) == len(RESULT_FIGURE_STEMS) == 8
    for figure_file in written:
        assert [p.suffix for p in figure_file.paths] == [".png", ".svg"]
        assert all(p.is_file() and p.stat().st_size > 1000 for p in figure_file.paths)
        assert figure_file.paths[0].read_bytes()[:4] == b"\x89PNG"
        assert figure_file.caption


def test_writer_without_breakable_runs_still_writes_every_stem(synthetic, tmp_path):
    combined, runs = synthetic
    unbreakable = {k: v for k, v in runs.items() if k.startswith("unbreakable")}
    written = write_result_figures(combined.sel(assembly=["unbreakable"]), unbreakable,
                                   tmp_path, CONFIG, dpi=50)
    assert [f.stem for f in written] == list(RESULT_FIGURE_STEMS)
    captions = {f.stem: f.caption for f in written}
    for stem in ("breakage_axial_strain", "final_breakage", "breakage_work", "crack_maps",
                 "size_distributions"):
        assert "no breakable run" in captions[stem]


def test_two_runs_of_one_cell_are_refused(synthetic):
    _, runs = synthetic
    run = runs["breakable/sigma3_kPa~500/replicate~0"]
    with pytest.raises(ValueError, match="both assembly breakable"):
        plot_crack_maps({"a": run, "b": run})


def test_crack_maps_colour_failed_cies_by_mode_where_the_file_has_it(synthetic):
    _, runs = synthetic
    run = runs["breakable/sigma3_kPa~500/replicate~0"].copy()
    # the 3 failed CIEs: tension, shear, tension; the rest intact (0)
    run["cie_failure_mode"] = (("snapshot", "cie"), np.array([[0] * 8,
                                                              [1, 2, 1, 0, 0, 0, 0, 0]]))
    figure, caption = plot_crack_maps({"with_modes": run})
    cracks = next(c for c in figure.axes[0].collections if c.get_gid() == "failed_cie")
    colours = [to_hex(c) for c in cracks.get_colors()]
    assert colours == [MODE_COLOURS["tensile"], MODE_COLOURS["shear"], MODE_COLOURS["tensile"]]
    assert "tension orange, shear purple" in caption
    legend = figure.axes[0].get_legend()
    assert [text.get_text() for text in legend.get_texts()] == ["failed in tension",
                                                                "failed in shear"]
