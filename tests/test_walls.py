"""Rigid walls: a servo-controlled wall holds its target force; a prescribed wall does work F.v."""

import numpy as np
import pytest

import fdem_core as fc

WIDTH, HEIGHT = 0.01, 0.005


def _block(nx=8, ny=4):
    nodes, quads = fc.mesh_rectangle(WIDTH, HEIGHT, nx, ny)
    return fc.make_mesh(nodes, quads)


def test_servo_wall_holds_its_target_force():
    sim = fc.Simulation(_block(), contact=fc.ContactParameters(damping_ratio=0.5))
    sim.add_wall((0.0, 0.0), (0.0, 1.0))
    top = sim.add_wall((0.0, HEIGHT + 1e-5), (0.0, -1.0))
    stress = 1e6
    target = stress * WIDTH  # N/m
    stiffness = sim.material.youngs_modulus * WIDTH / HEIGHT
    # gain well below 1 / (stiffness dt), and low enough that the wall dashpot cannot ring
    sim.set_wall_servo(top, target_force=target, gain=0.002 / (stiffness * sim.dt),
                       max_speed=0.5)
    sim.run(20_000)
    carried = [sim.run(50).wall_normal_force(top) for _ in range(40)]
    assert np.mean(carried) == pytest.approx(target, rel=0.01)
    assert np.ptp(carried) < 0.02 * target
    # the bottom wall carries the same force (static equilibrium)
    assert sim.wall_normal_force(0) == pytest.approx(target, rel=0.02)
    # and the block is compressed by about sigma/E' of its height (plane strain, free sides)
    material = sim.material
    plane_strain_modulus = material.youngs_modulus / (1 - material.poisson_ratio ** 2)
    y = sim.position[:, 1]
    squeeze = HEIGHT - (y.max() - y.min())
    assert squeeze == pytest.approx(stress / plane_strain_modulus * HEIGHT, rel=0.05)


def test_prescribed_wall_work_equals_force_times_travel():
    sim = fc.Simulation(_block(), contact=fc.ContactParameters(damping_ratio=0.5))
    sim.add_wall((0.0, 0.0), (0.0, 1.0))
    speed = 0.02
    top = sim.add_wall((0.0, HEIGHT), (0.0, -1.0), velocity=(0.0, -speed))
    forces, travel = [], []
    for _ in range(200):
        sim.run(50)
        forces.append(sim.wall_normal_force(top))
        travel.append(speed * sim.time)
    work = np.trapezoid(forces, travel)
    ledger = sim.energy()
    assert ledger["external_work"] == pytest.approx(work, rel=0.02)
    assert abs(ledger["energy_balance_error"]) < 0.01 * ledger["external_work"]
