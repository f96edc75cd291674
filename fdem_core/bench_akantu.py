"""The peer-code side of the benchmark: the same breakable mesh stepped by Akantu.

Akantu (https://akantu.ch, PyPI wheel ``akantu``, the optional ``bench`` extra) is an
open-source explicit finite-element code with cohesive elements. :class:`AkantuSession` writes the
*unbreakable* quad mesh to a Gmsh 2.2 file, lets Akantu's ``SolidMechanicsModelCohesive`` insert
intrinsic cohesive elements (``cohesive_bilinear``) on every internal facet -- the same edges on
which :func:`fdem_core.mesh.insert_cohesive_elements` puts our CIEs -- and steps it with explicit
central differences and a lumped mass (``_explicit_lumped_mass``) from the same initial velocity
field with the same time step and the same number of steps.

It runs in a child process (``python -m fdem_core.bench_akantu IN.npz``) with
``OMP_NUM_THREADS=1``: one thread, and Akantu's global input parser and memory stay out of the
benchmark's own process. The child steps the model a chunk at a time, on request, so that the
benchmark can let the two codes take turns (:func:`fdem_core.bench.akantu_comparison`).
"""

from __future__ import annotations

import json
import os
import select
import subprocess
import sys
import tempfile
import time

import numpy as np

__all__ = ["AkantuSession", "akantu_available", "spin", "write_gmsh"]


def spin(seconds: float) -> None:
    """Keep this process's CPU busy for ``seconds`` (a busy wait).

    Run before a timed chunk that follows a wait: on the benchmark machine (a VM), the first
    ~50 ms of steps after this process had waited for the other code's turn (or slept) ran
    1.4-1.6x slower than the steps after them in a probe, and 0.1 s of busy waiting first
    removed that (the breakable model at 1200 quads, turns of 1875 steps).
    """
    end = time.perf_counter() + max(float(seconds), 0.0)
    while time.perf_counter() < end:
        pass


def akantu_available() -> str | None:
    """Akantu's version if it can be imported, else None."""
    try:
        from importlib.metadata import PackageNotFoundError, version
        try:
            return version("akantu")
        except PackageNotFoundError:
            return None
    except ImportError:  # pragma: no cover
        return None


def write_gmsh(path, position, element_nodes):
    """Write quads as a Gmsh 2.2 ASCII mesh (element type 3, physical group 1).

    Parameters
    ----------
    path : str
        File to write.
    position : ndarray, shape (n, 2)
        Node coordinates (m).
    element_nodes : ndarray of int, shape (m, 4)
        Quad corners, counter-clockwise, 0-based.
    """
    lines = ["$MeshFormat", "2.2 0 8", "$EndMeshFormat", "$PhysicalNames", "1",
             '2 1 "bulk"', "$EndPhysicalNames", "$Nodes", str(len(position))]
    lines += [f"{k + 1} {float(x)!r} {float(y)!r} 0" for k, (x, y) in enumerate(position)]
    lines += ["$EndNodes", "$Elements", str(len(element_nodes))]
    lines += [f"{k + 1} 3 2 1 1 " + " ".join(str(int(v) + 1) for v in quad)
              for k, quad in enumerate(element_nodes)]
    lines += ["$EndElements", ""]
    with open(path, "w") as handle:
        handle.write("\n".join(lines))


_MATERIAL = """material elastic [
  name = bulk
  rho = {density!r}
  E = {youngs_modulus!r}
  nu = {poisson_ratio!r}
  Plane_Stress = false
]
material cohesive_bilinear [
  name = cohesive
  sigma_c = {tensile_strength!r}
  beta = 1
  G_c = {fracture_energy!r}
  delta_0 = {delta_0!r}
  penalty = {penalty!r}
]
"""


#: Prefix of each reply of the child (a check that the parent reads a reply, not stray output).
_REPLY = "@@fdem_akantu "


def _serve(npz_path):
    """Child process: build the Akantu model, run the warm-up, then step it on request.

    Reads commands from stdin, one per line: ``steps N [S]`` keeps the CPU busy for S seconds
    (default 0, untimed; see :func:`spin`), then runs N steps and replies with
    their wall and CPU seconds; ``finish`` replies with the figures of the model and exits. Each
    reply is one JSON line after :data:`_REPLY` on the process's original stdout, which
    carries nothing else: everything else written to stdout, by Python or by Akantu's C++
    code, goes to stderr (file descriptor 1 is pointed there before Akantu is loaded).
    """
    replies = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)

    def reply(payload):
        replies.write(_REPLY + json.dumps(payload) + "\n")
        replies.flush()

    import akantu as aka

    data = np.load(npz_path)
    folder = os.path.dirname(npz_path)
    mesh_path = os.path.join(folder, "mesh.msh")
    material_path = os.path.join(folder, "material.dat")
    write_gmsh(mesh_path, data["position"], data["element_nodes"])
    params = {name: float(data[name]) for name in (
        "density", "youngs_modulus", "poisson_ratio", "tensile_strength", "fracture_energy",
        "delta_0", "penalty")}
    with open(material_path, "w") as handle:
        handle.write(_MATERIAL.format(**params))
    start = time.perf_counter()
    aka.parseInput(material_path)
    mesh = aka.Mesh(2)
    mesh.read(mesh_path)
    model = aka.SolidMechanicsModelCohesive(mesh)
    model.initFull(_analysis_method=aka._explicit_lumped_mass, _is_extrinsic=False)
    setup_seconds = time.perf_counter() - start
    n_quads = mesh.getNbElement(type=aka._quadrangle_4)
    n_cohesive = mesh.getNbElement(type=aka._cohesive_2d_4)
    quad_points = model.getFEEngine().getNbIntegrationPoints(aka._quadrangle_4)
    cohesive_points = model.getFEEngine("CohesiveFEEngine").getNbIntegrationPoints(
        aka._cohesive_2d_4)
    # Inserting cohesive elements duplicates nodes: give each node the initial velocity of the
    # mesh node at its position (the field is a function of position).
    nodes = np.array(mesh.getNodes(), copy=True)
    model.getVelocity()[:] = (nodes - data["centre"]) @ data["velocity_gradient"].T
    model.setTimeStep(float(data["dt"]))
    for _ in range(int(data["warmup"])):
        model.solveStep()
    reply({"ready": True})
    steps = 0
    for line in sys.stdin:
        command = line.split()
        if command[:1] == ["steps"]:
            n = int(command[1])
            spin(float(command[2]) if len(command) > 2 else 0.0)
            start = time.perf_counter()
            cpu = time.process_time()
            for _ in range(n):
                model.solveStep()
            reply({"seconds": time.perf_counter() - start,
                    "cpu_seconds": time.process_time() - cpu})
            steps += n
        elif command[:1] == ["finish"]:
            displacement = np.array(model.getDisplacement())
            reply({
                "version": (aka.__version__ if hasattr(aka, "__version__")
                            else akantu_available()),
                "n_quads": int(n_quads), "n_cohesive": int(n_cohesive),
                "n_nodes": int(len(nodes)), "quad_integration_points": int(quad_points),
                "cohesive_integration_points": int(cohesive_points), "steps": steps,
                "setup_seconds": setup_seconds,
                "finite": bool(np.all(np.isfinite(displacement))),
                "max_displacement": float(np.abs(displacement).max()),
            })
            return
        else:
            raise ValueError(f"unknown command {line!r}")


class AkantuSession:
    """The same mesh stepped by Akantu's intrinsic cohesive model in a child process, one
    thread, a chunk of steps at a time, so that its steps can take turns with ours: on a shared
    machine whose speed changes over seconds, both codes are then timed under the same load.

    Parameters
    ----------
    position : ndarray, shape (n, 2)
        Node coordinates of the unbreakable mesh (m).
    element_nodes : ndarray of int, shape (m, 4)
        Quads, counter-clockwise.
    velocity_gradient : ndarray, shape (2, 2)
        Initial velocity ``v = L (x - centre)`` (1/s).
    centre : ndarray, shape (2,)
        Centre of the velocity field (m).
    dt : float
        Time step (s), the same as ours.
    warmup : int
        Untimed steps run before the session is ready.
    material : Material
    cohesive : CohesiveParameters
        Tensile strength (``sigma_c``) and mode-I fracture energy (``G_c``) of the cohesive law.
    delta_0 : float
        Opening at the strength (m): ``sigma_c / kn0``, so that Akantu's elastic cohesive
        stiffness equals our penalty ``kn0``; also its compression penalty ``kn0`` (Pa/m).
    timeout : float
        Longest wait for one reply of the child (s).

    Use it as a context manager (the child is ended on exit): :meth:`step` runs a chunk,
    :meth:`finish` returns the figures of the model. POSIX only (``select`` on a pipe).
    """

    def __init__(self, position, element_nodes, velocity_gradient, centre, dt, warmup,
                 material, cohesive, delta_0, timeout=1800.0):
        self.timeout = timeout
        self._folder = tempfile.TemporaryDirectory(prefix="fdem_akantu_")
        folder = self._folder.name
        npz = os.path.join(folder, "input.npz")
        np.savez(npz, position=position, element_nodes=element_nodes,
                 velocity_gradient=velocity_gradient, centre=centre, dt=dt, warmup=warmup,
                 density=material.density, youngs_modulus=material.youngs_modulus,
                 poisson_ratio=material.poisson_ratio,
                 tensile_strength=cohesive.tensile_strength,
                 fracture_energy=cohesive.fracture_energy_mode_1, delta_0=delta_0,
                 penalty=cohesive.tensile_strength / delta_0)
        package_root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        path = os.pathsep.join([package_root] + [p for p in os.environ.get(
            "PYTHONPATH", "").split(os.pathsep) if p])
        env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
                   MKL_NUM_THREADS="1", PYTHONPATH=path)
        # stderr to a file: a chatty child cannot fill a pipe nobody reads
        self._stderr = open(os.path.join(folder, "stderr.txt"), "w+")
        self._proc = None
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "fdem_core.bench_akantu", npz], env=env, cwd=folder,
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._stderr,
                text=True, bufsize=1)
            self._read_reply()
        except BaseException:
            self.close()
            raise

    def _failure(self, why) -> RuntimeError:
        self._stderr.flush()
        self._stderr.seek(0)
        return RuntimeError(f"Akantu run failed ({why}):\n" + self._stderr.read()[-3000:])

    def _read_reply(self) -> dict:
        # The reply channel carries one line per command, written at once and flushed, so a
        # line that select() announces is there whole (no half-line left in a buffer).
        ready, _, _ = select.select([self._proc.stdout], [], [], self.timeout)
        if not ready:
            raise self._failure(f"no reply in {self.timeout:g} s")
        line = self._proc.stdout.readline()
        if not line:
            raise self._failure("it stopped")
        if not line.startswith(_REPLY):
            raise self._failure(f"unexpected output {line[:200]!r}")
        return json.loads(line[len(_REPLY):])

    def _command(self, text) -> dict:
        try:
            self._proc.stdin.write(text + "\n")
            self._proc.stdin.flush()
        except BrokenPipeError:
            raise self._failure("it stopped") from None
        return self._read_reply()

    def step(self, n: int, spin_seconds: float = 0.0) -> tuple[float, float]:
        """Run ``n`` steps; their (wall, CPU) seconds, timed in the child around the steps,
        after it has kept its CPU busy for ``spin_seconds`` (untimed)."""
        reply = self._command(f"steps {int(n)} {float(spin_seconds)!r}")
        return reply["seconds"], reply["cpu_seconds"]

    def finish(self) -> dict:
        """The figures of the model: ``version, n_quads, n_cohesive, n_nodes,
        quad_integration_points, cohesive_integration_points, steps`` (timed, in all),
        ``setup_seconds, finite, max_displacement``."""
        result = self._command("finish")
        self._proc.wait(timeout=self.timeout)
        return result

    def close(self) -> None:
        """End the child (if still running) and remove its folder."""
        try:
            if self._proc is not None:
                if self._proc.poll() is None:
                    self._proc.kill()
                    self._proc.wait()
                for stream in (self._proc.stdin, self._proc.stdout):
                    try:
                        stream.close()
                    except OSError:  # unflushed input to a child that is gone
                        pass
        finally:
            self._stderr.close()
            self._folder.cleanup()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


if __name__ == "__main__":
    _serve(sys.argv[1])
