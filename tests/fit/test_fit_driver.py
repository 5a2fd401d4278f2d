"""pt.fit on a damped spring chain: the masses refitted from a recording, the scaling, and refused input."""

from __future__ import annotations

import numpy as np
import pytest

import potentia as pt

DT, STEPS, EVERY = 0.01, 60, 5
X0 = [[0.0, 0.0, 0.0], [1.3, 0.0, 0.0], [2.5, 0.0, 0.0]]


def chain(masses) -> tuple[pt.ParticleSystem, pt.Spring]:
    s = pt.ParticleSystem(X0, masses=masses, fixed=[0])
    spring = s.add(pt.Spring([[0, 1], [1, 2]], stiffness=40.0, damping=0.5, rest_length=1.0))
    return s, spring


def build(values):
    s, _ = chain(values["m"])
    return s, {"m": "masses"}


@pytest.fixture(scope="module")
def recorded():
    s, _ = chain(0.2)
    return pt.Simulator(s, DT, integrator=pt.ImplicitEuler(newton_tol=1e-12)).run(STEPS, EVERY)


def test_a_mass_is_refitted_from_a_recording(recorded):
    seen = []
    result = pt.fit(build, recorded, {"m": 0.5}, callback=lambda k, values, loss: seen.append((k, values, loss)))
    assert result.converged, result.message
    assert result.values["m"] == pytest.approx(0.2, rel=1e-6)
    assert result.initial == {"m": 0.5} and result.scales == {"m": "log"}
    assert result.loss < 1e-12 * result.initial_loss
    assert result.frames == STEPS // EVERY and result.every == EVERY and result.dt == DT
    assert result.simulations == len(result.history) == len(seen) and seen[0][1] == {"m": 0.5}
    assert [loss for _, _, loss in seen] == result.history and result.history[0] == result.initial_loss
    assert result.loss == min(result.history)
    # the loss is the PositionLoss of a run at the fitted value against the recording
    s, _ = build(result.values)[0], None
    again = pt.Simulator(s, DT, integrator=pt.ImplicitEuler(newton_tol=1e-12)).run(STEPS, EVERY)
    assert result.loss == pytest.approx(float(np.sum((again.positions[1:] - recorded.positions[1:]) ** 2)),
                                        rel=1e-6, abs=1e-24)  # fmt: skip
    assert result.rms == pytest.approx(np.sqrt(result.loss / (result.frames * 2)))
    text = str(result)
    assert "fit converged after" in text and " m " in text and "0.2" in text
    assert repr(result).startswith("FitResult(m=0.2; loss=")


def test_a_gradient_is_that_of_the_loss(recorded):
    """FitResult.gradient is ∂L/∂θ: against a central difference of the loss of whole runs."""
    result = pt.fit(build, recorded, {"m": 0.5}, max_simulations=2)
    assert result.simulations == 2 and not result.converged

    def loss(m):
        s, _ = chain(m)
        run = pt.Simulator(s, DT, integrator=pt.ImplicitEuler(newton_tol=1e-13)).run(STEPS, EVERY)
        return float(np.sum((run.positions[1:] - recorded.positions[1:]) ** 2))

    m, h = result.values["m"], 1e-6 * result.values["m"]
    assert result.gradient["m"] == pytest.approx((loss(m + h) - loss(m - h)) / (2 * h), rel=1e-6)


def test_array_values_bounds_and_linear_scaling(recorded):
    """Per-particle masses as an array, bounded, in linear units: the bound holds the fit at it."""

    def per_particle(values):
        s, _ = chain(values["m"])
        return s, {"m": "masses"}

    result = pt.fit(per_particle, recorded, {"m": np.array([1.0, 0.5, 0.5])}, bounds={"m": (0.25, None)},
                    scale="linear")  # fmt: skip
    assert result.scales == {"m": "linear"}
    assert result.values["m"].shape == (3,)
    assert result.values["m"][1] >= 0.25 and result.values["m"][2] >= 0.25  # the bound, not the recorded 0.2
    assert result.values["m"][0] == 1.0  # the fixed particle's mass moves nothing


def test_a_simulator_of_its_own_and_an_array_recording(recorded):
    def simulator(values):
        s, _ = chain(values["m"])
        return pt.Simulator(s, DT, integrator=pt.ImplicitEuler(newton_tol=1e-12)), {"m": "masses"}

    result = pt.fit(simulator, recorded.positions, {"m": 0.3}, every=EVERY, frames=4)
    assert result.frames == 4 and result.values["m"] == pytest.approx(0.2, rel=1e-6)


def _bad_build(returned):
    return lambda values: returned(values)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"parameters": {}}, r"parameters must be a non-empty mapping"),
        ({"parameters": {"m": "heavy"}}, r"parameters\['m'\] must be a number or an array of numbers"),
        ({"parameters": {"m": np.inf}}, r"parameters\['m'\] = inf must be finite numbers"),
        ({"bounds": {"k": (0, 1)}}, r"bounds\['k'\]: no such parameter; parameters: m"),
        ({"bounds": {"m": (1.0, 2.0)}}, r"parameters\['m'\] = 0.5 is outside its bounds \[1, 2\]"),
        ({"bounds": {"m": (1.0, 0.5)}}, r"bounds\['m'\] = \(1, 0.5\): low must be below high"),
        ({"bounds": {"m": 3}}, r"bounds\['m'\] must be a pair \(low, high\)"),
        ({"scale": "cubic"}, r"scale\['m'\] must be one of 'log', 'linear', got 'cubic'"),
        ({"parameters": {"m": -0.5}, "scale": "log"}, r"scale\['m'\] = 'log' needs a positive initial value"),
        ({"max_simulations": 0}, r"max_simulations must be an integer >= 1"),
        ({"gtol": -1.0}, r"gtol must be a number > 0"),
        ({"newton_tol": 0.0}, r"newton_tol must be a number in \(0, 1\)"),
        ({"frames": 99}, r"frames = 99, but the Trajectory holds 12 frames after its initial state"),
        ({"dt": 0.003}, r"the frames of the Trajectory are 0.05 s apart, not a whole number of steps of dt = 0.003"),
        ({"weights": [1.0, 2.0]}, r"weights must be 3 finite numbers >= 0"),
        ({"build": lambda v: chain(v["m"])[0]}, r"build must return \(system, targets\), got ParticleSystem"),
        ({"build": lambda v: (None, {})}, r"build must return a potentia.ParticleSystem or Simulator"),
        ({"build": lambda v: (chain(v["m"])[0], {})}, r"build returned no target for the parameter 'm'"),
        (
            {"build": lambda v: (chain(v["m"])[0], {"m": "mass"})},
            r"parameters\['m'\]: its target 'mass': a name must be \"positions\", \"velocities\"",
        ),
        (
            {"build": lambda v: (chain(v["m"])[0], {"m": (pt.StrandMaterial(), "young_modulus")})},
            r"parameters\['m'\]: its target \(StrandMaterial, 'young_modulus'\): .*no term of the system was made ",
        ),
        (
            {"build": lambda v: (chain(1.0)[0], {"m": "masses"})},
            r"parameters\['m'\] is a scalar, but its target "
            r"'masses' holds other values than 0.5",
        ),
        (
            {"build": lambda v: (pt.ParticleSystem(np.zeros((2, 3))), {"m": "masses"})},
            r"trajectory: the Trajectory holds 3 particles, build makes 2",
        ),
        (
            {"build": lambda v: (pt.ParticleSystem(np.ones((3, 3)), masses=v["m"]), {"m": "masses"})},
            r"the first frame of the Trajectory is not the initial state build makes \(particle 2 is 2.06 m from it\)",
        ),
    ],
)
def test_bad_input_is_one_line_naming_it(recorded, kwargs, message):
    args = {"build": build, "trajectory": recorded, "parameters": {"m": 0.5}, **kwargs}
    with pytest.raises(ValueError, match=message) as info:
        pt.fit(**args)
    assert "\n" not in str(info.value)


class _Poison(pt.Term):
    """Forces that are not numbers: a step of a system with it fails."""

    has_potential = False

    def energy(self, x, v):
        return 0.0

    def add_forces(self, x, v, f):
        f += np.nan


def test_a_trial_simulation_that_fails_is_stepped_back_from(recorded):
    """The second simulation fails (whatever its value): L-BFGS-B backs off it and the fit still converges."""
    calls = []

    def build_failing_once(values):
        calls.append(values["m"])
        s, _ = chain(values["m"])
        if len(calls) == 2:
            s.add(_Poison())
        return s, {"m": "masses"}

    seen = []
    result = pt.fit(build_failing_once, recorded, {"m": 0.5}, callback=lambda k, v, loss: seen.append(loss))
    assert result.converged, result.message
    assert result.values["m"] == pytest.approx(0.2, rel=1e-6)
    assert len(result.failed) == 1 and result.failed[0].startswith("fit: simulation 2 (m = ")
    assert np.isnan(result.history[1]) and np.isnan(seen[1]) and result.simulations == len(calls)
    assert "1 trial simulation(s) failed and were stepped back from; the first: fit: simulation 2" in str(result)


def test_a_failing_first_simulation_is_raised(recorded):
    def poisoned(values):
        s, _ = chain(values["m"])
        s.add(_Poison())
        return s, {"m": "masses"}

    with pytest.raises(pt.SimulationError, match=r"fit: simulation 1 \(m = 0.5\) failed: step 1 "):
        pt.fit(poisoned, recorded, {"m": 0.5})


def test_weights_and_checkpoints(recorded):
    """Only the last particle weighed, and the adjoint's states recomputed from checkpoints: the same mass."""
    plain = pt.fit(build, recorded, {"m": 0.5}, weights=[0.0, 0.0, 1.0])
    checkpointed = pt.fit(build, recorded, {"m": 0.5}, weights=[0.0, 0.0, 1.0], checkpoint_every=4)
    assert plain.values["m"] == pytest.approx(0.2, rel=1e-6)
    assert checkpointed.values["m"] == pytest.approx(plain.values["m"], rel=1e-9)
    assert checkpointed.history == pytest.approx(plain.history, rel=1e-9)
    assert plain.rms == pytest.approx(np.sqrt(plain.loss / plain.frames))  # one particle of weight 1 moves
