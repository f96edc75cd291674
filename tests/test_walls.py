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


def _servo_block():
    sim = fc.Simulation(_block(), contact=fc.ContactParameters(damping_ratio=0.5))
    sim.add_wall((0.0, 0.0), (0.0, 1.0))
    top = sim.add_wall((0.0, HEIGHT - 2e-6), (0.0, -1.0))  # pressed in a little: in contact
    sim.run(1)
    return sim, top


def _servo_run(sim, top, gain, target, limit_gain, controls=300, every=20):
    """Run ``controls`` control intervals, setting the servo again before each as the
    protocols do; the carried force at every step of the last interval."""
    for _ in range(controls):
        sim.set_wall_servo(top, target, gain, max_speed=5.0, limit_gain=limit_gain)
        sim.run(every)
    return np.array([sim.run(1).wall_normal_force(top) for _ in range(every)])


def test_stable_servo_gain_bound():
    from fdem_core.simulation import SERVO_LOOP_BOUND, stable_servo_gain

    assert stable_servo_gain(2.0, 0.0, 0.0, 1e-7) == 2.0  # no contact: nothing to bound
    assert stable_servo_gain(1e-9, 1e9, 1e3, 1e-7) == 1e-9  # below the bound: unchanged
    # capped at 2 g c + g k dt = SERVO_LOOP_BOUND
    capped = stable_servo_gain(1.0, 1e9, 1e3, 1e-7)
    assert 2 * capped * 1e3 + capped * 1e9 * 1e-7 == pytest.approx(SERVO_LOOP_BOUND)


def test_set_wall_servo_caps_the_gain_for_the_current_contacts():
    from fdem_core.simulation import SERVO_LOOP_BOUND

    sim, top = _servo_block()
    stiffness, dashpot = sim.wall_contact_coefficients(top)
    sim.set_wall_servo(top, 1e4, 1.0, max_speed=5.0)
    assert sim.wall_gain[top] * (2.0 * dashpot + stiffness * sim.dt) == pytest.approx(
        SERVO_LOOP_BOUND)
    small = 0.1 * sim.wall_gain[top]
    sim.set_wall_servo(top, 1e4, small, max_speed=5.0)
    assert sim.wall_gain[top] == small  # a gain below the bound is left as it is
    sim.set_wall_servo(top, 1e4, 1.0, max_speed=5.0, limit_gain=False)
    assert sim.wall_gain[top] == 1.0
    # a wall without contacts has nothing to bound its gain
    free = sim.add_wall((-1.0, 0.0), (1.0, 0.0))
    sim.run(1)
    sim.set_wall_servo(free, 0.0, 1.0, max_speed=5.0)
    assert sim.wall_gain[free] == 1.0


def test_wall_contact_coefficients_are_the_kernels():
    """The summed stiffness and dashpot coefficient equal the wall kernel's response: the
    change of the wall's elastic force for a small extra penetration, and its dashpot force
    for a wall speed into the block (nodes at rest)."""
    sim, top = _servo_block()
    stiffness, dashpot = sim.wall_contact_coefficients(top)
    sim.velocity[...] = 0.0
    sim.velocity_previous[...] = 0.0
    sim.evaluate()
    before = sim.wall_normal_force(top)
    step = 1e-9
    sim.wall_point[top] += step * sim.wall_normal[top]
    sim.evaluate()
    assert (sim.wall_normal_force(top) - before) / step == pytest.approx(stiffness, rel=1e-6)
    speed = 1e-3
    sim.wall_velocity[top] = speed * sim.wall_normal[top]
    sim.evaluate()
    assert sim.wall_contact_coefficients(top) == pytest.approx((stiffness, dashpot), rel=1e-12)
    assert sim._wall_node_dashpot_force[:, top].sum() == pytest.approx(dashpot * speed,
                                                                       rel=1e-9)


def test_servo_beyond_its_loop_bound_rings_and_the_capped_gain_settles():
    """A servo whose loop gain 2a + b (a = g c, b = g k dt) is too large alternates every
    step (beyond 2 with the nodes held; with their own motion this block rings from 1.3);
    set_wall_servo caps a too large gain so that the wall holds its force."""
    target = 1e6 * WIDTH
    sim, top = _servo_block()
    stiffness, dashpot = sim.wall_contact_coefficients(top)
    # the node count touching the wall and the kernel's coefficients
    touching = int(np.count_nonzero(sim._wall_ft_new[:, top, 1] > 0))
    assert touching == 9  # the top row of the 8 x 4 block
    assert stiffness > 0 and dashpot > 0

    ringing = 1.5 / (2.0 * dashpot + stiffness * sim.dt)  # 2a + b = 1.5
    rung = _servo_run(sim, top, ringing, target, limit_gain=False)
    assert np.ptp(rung) > 0.5 * target  # rings by more than half the target, for ever

    sim, top = _servo_block()
    held = _servo_run(sim, top, 1.0, target, limit_gain=True)
    assert np.mean(held) == pytest.approx(target, rel=0.01)
    assert np.ptp(held) < 0.01 * target
