"""Every failed step is a SimulationError naming the step, the time and the cause; the last good state is kept."""

from __future__ import annotations

import re

import numpy as np
import pytest

import potentia as pt
from potentia.cli import main


def chain(n=6, stiffness=100.0, bend=0.0):
    x = np.zeros((n, 3))
    x[:, 0] = np.linspace(0.0, 1.0, n)
    s = pt.ParticleSystem(x, masses=0.01, fixed=[0])
    pairs = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1)
    s.add(pt.Spring(pairs, stiffness))
    if bend:
        s.add(pt.BendSpring(np.stack([pairs[:-1, 0], pairs[:-1, 1], pairs[1:, 1]], axis=1), bend))
    s.add(pt.Gravity((0.0, 0.0, -9.81)))
    return s


def failing_step(sim, steps=5):
    with pytest.raises(pt.SimulationError) as err:
        sim.step(steps)
    return err.value


def replay(make, steps, **options):
    """The state of a fresh system after ``steps`` good steps."""
    s = make()
    pt.Simulator(s, 0.01, "implicit_euler", **options).step(steps)
    return s.x, s.v


def test_a_singular_matrix_is_a_simulation_error_and_keeps_the_last_good_state():
    """Stiffness × dt² so large that the masses are lost to rounding: M − h²K is exactly singular."""

    def make():
        return chain(stiffness=1e300)

    s = make()
    sim = pt.Simulator(s, 0.01, "implicit_euler", solver="direct")
    err = failing_step(sim)
    k = err.step
    assert k == sim.step_count + 1 and err.time == pytest.approx(0.01 * (k - 1))
    assert "singular" in err.cause and f"step {k} (t = {err.time:.6g} s, implicit_euler, dt = 0.01 s)" in str(err)
    assert f"the system was left at step {k - 1}" in str(err)
    x, v = replay(make, k - 1, solver="direct")
    assert np.array_equal(s.x, x) and np.array_equal(s.v, v)


def test_overflow_in_the_linear_system_is_a_simulation_error():
    s = chain()
    sim = pt.Simulator(s, 1e308, "implicit_euler")
    err = failing_step(sim)
    assert err.step == 1 and "not finite" in err.cause and "overflowed" in err.cause


def test_conjugate_gradients_that_do_not_converge_are_a_simulation_error_when_asked_for():
    def make():
        return chain(n=40, stiffness=1e6)

    s = make()
    sim = pt.Simulator(s, 0.01, "implicit_euler", solver="cg", rtol=1e-300)  # a residual no iteration reaches
    err = failing_step(sim, 3)
    assert err.step == sim.step_count + 1 and "conjugate gradients did not reach" in err.cause
    x, v = replay(make, err.step - 1, solver="cg", rtol=1e-300)
    assert np.array_equal(s.x, x) and np.array_equal(s.v, v)


def test_a_failure_after_good_steps_names_that_step_and_keeps_the_state_before_it():
    s = chain()
    sim = pt.Simulator(s, 0.01, "implicit_euler")
    sim.step(3)
    x3, v3 = s.x.copy(), s.v.copy()
    s.terms[1]._weights[:] = np.inf  # a field that turns absurd mid-run: the forces are not finite
    err = failing_step(sim)
    assert err.step == 4 and err.time == pytest.approx(0.03)
    assert np.array_equal(s.x, x3) and np.array_equal(s.v, v3) and sim.step_count == 3


@pytest.mark.parametrize("change", ["bend_stiffness = 1e308", "stiffness = 1e308"])
def test_the_command_line_reports_a_failed_step_in_one_line_with_exit_1_and_keeps_the_frames(tmp_path, capsys,
                                                                                             change):  # fmt: skip
    text = "[simulation]\ndt = 0.005\nsteps = 20\nrecord_every = 1\n\n[rope]\npoints = 10\n" + change + "\n"
    (tmp_path / "rope.toml").write_text(text)
    assert main(["run", str(tmp_path / "rope.toml"), "--out", str(tmp_path / "out"), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    match = re.match(r"potentia: error: step (\d+) \(t = .* s, implicit_euler, dt = 0.005 s\) failed: .*Frames "
                     r"recorded so far: (\d+), in", err[0])  # fmt: skip
    assert match, err[0]
    step, frames = int(match[1]), int(match[2])
    assert frames == step  # frames 0 .. step - 1, one per step
    assert main(["info", str(tmp_path / "out" / "rope.h5")]) == 0
    assert f"frames      {frames}: steps 0..{step - 1}" in capsys.readouterr().out
