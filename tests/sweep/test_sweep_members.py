"""Members of a sweep: --vary parsing, keys checked against the scene, grid / zip / seeds, stable names, TOML."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from potentia.scenes import builtin_names, builtin_text, load_scene, scene_from_text
from potentia.sweep.members import (
    MAX_NAME,
    SweepError,
    check_key,
    expand,
    grid,
    member_name,
    normalise,
    parse_vary,
    split_values,
    valid_keys,
)
from potentia.sweep.toml_text import dumps, literal

ROPE = builtin_text("rope")


def test_values_are_toml_literals_split_at_top_level_commas():
    assert parse_vary("rope.stiffness=500,1000,2e3") == ("rope.stiffness", [500, 1000, 2000.0])
    assert parse_vary("rope.end=[1, 0, 0],[2,0,0]") == ("rope.end", [[1, 0, 0], [2, 0, 0]])
    assert parse_vary("rope.fixed=\"both\",'start'") == ("rope.fixed", ["both", "start"])
    assert parse_vary("rope.material={density = 1000.0, radius = 1e-3}") == (
        "rope.material", [{"density": 1000.0, "radius": 1e-3}])  # fmt: skip
    assert parse_vary('simulation.integrator = "rk4"') == ("simulation.integrator", ["rk4"])
    assert split_values('"a,b",[1,[2,3]],{x = "}"}') == ['"a,b"', "[1,[2,3]]", '{x = "}"}']


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("rope.stiffness", "expected KEY=V1,V2"),
        ("=1,2", "expected KEY=V1,V2"),
        ("rope.stiffness=", "has no values"),
        ("rope.stiffness=1,,2", "an empty value"),
        ("rope.stiffness=1,", "an empty value"),
        ("rope.fixed=start", "is not a TOML literal"),
        ("rope.stiffness=1e", "is not a TOML literal"),
        ("rope.end=[1,2", "not closed"),
        ("rope.end=1]", "closes nothing"),
        ('rope.fixed="both', "not closed"),
        ("rope.stiffness=1\nx = 2", "spans lines"),
    ],
)
def test_bad_vary_syntax_is_one_line(text, words):
    with pytest.raises(SweepError) as err:
        parse_vary(text)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_a_bare_word_gets_a_hint_to_quote_it():
    with pytest.raises(SweepError, match=r"strings need quotes: rope.fixed='\"start\"'"):
        parse_vary("rope.fixed=start")


def test_keys_are_checked_against_the_scene_with_the_closest_one():
    data = normalise(tomllib.loads(ROPE))
    keys = valid_keys(data)
    for key in ("rope.stiffness", "simulation.dt", "rope.material.density", "scene.description", "rope.fixed"):
        assert key in keys
    assert not any(k.startswith(("hair.", "cloth.", "terms.")) for k in keys)  # not in the rope scene
    with pytest.raises(SweepError, match="'rope.stifness' names no key of built-in scene rope; did you mean "
                       "'rope.stiffness'"):  # fmt: skip
        check_key("rope.stifness", data, "built-in scene rope")
    with pytest.raises(SweepError, match="names no key"):
        check_key("cloth.stiffness", data, "built-in scene rope")  # another generator's table
    with pytest.raises(SweepError, match="--seeds"):
        check_key("simulation.seed", data, "built-in scene rope")


def test_terms_and_bodies_are_indexed_from_zero():
    text = (
        "[simulation]\nsteps = 2\n[particles]\npositions = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]\n"
        '[[terms]]\ntype = "Spring"\npairs = [[0, 1]]\nstiffness = 10.0\n'
    )
    keys = valid_keys(normalise(tomllib.loads(text)))
    assert "terms.0.stiffness" in keys and "terms.0.damping" in keys and "terms.1.stiffness" not in keys
    with pytest.raises(SweepError, match="did you mean 'terms.0.stiffness'"):
        check_key("terms.1.stiffness", normalise(tomllib.loads(text)), "s.toml")
    orbit = valid_keys(normalise(tomllib.loads(builtin_text("orbit"))))
    assert "orbit.bodies.0.mass" in orbit and "orbit.G" in orbit


def test_grid_zip_and_seeds():
    assert grid({"a": [1, 2], "b": [3, 4]}) == [{"a": 1, "b": 3}, {"a": 1, "b": 4}, {"a": 2, "b": 3}, {"a": 2, "b": 4}]
    assert grid({"a": [1, 2], "b": [3, 4]}, paired=True) == [{"a": 1, "b": 3}, {"a": 2, "b": 4}]
    assert grid({}) == [{}]
    with pytest.raises(SweepError, match="rope.stiffness has 2, rope.points has 3"):
        grid({"rope.stiffness": [1, 2], "rope.points": [3, 4, 5]}, paired=True)
    members = expand(ROPE, "built-in scene rope", {"rope.stiffness": [500.0, 1000.0]}, seeds=3)
    assert [(m.overrides["rope.stiffness"], m.seed) for m in members] == [
        (500.0, 0), (500.0, 1), (500.0, 2), (1000.0, 0), (1000.0, 1), (1000.0, 2)]  # fmt: skip
    for bad in (0, -1, 1.5, True):
        with pytest.raises(SweepError, match="--seeds must be an integer >= 1"):
            expand(ROPE, "built-in scene rope", {}, seeds=bad)
    with pytest.raises(SweepError, match="a value is given twice"):
        expand(ROPE, "built-in scene rope", {"rope.stiffness": [500.0, 500.0]})
    with pytest.raises(SweepError, match="no values"):
        expand(ROPE, "built-in scene rope", {"rope.stiffness": []})


def test_names_are_stable_readable_and_safe():
    assert member_name({"rope.stiffness": 2000}, 0) == "rope.stiffness=2000_seed=0"
    assert member_name({"rope.stiffness": 2000.0, "simulation.dt": 0.001}, 3) == (
        "rope.stiffness=2000.0_simulation.dt=0.001_seed=3")  # fmt: skip
    assert member_name({"rope.fixed": "start"}, 0) == "rope.fixed=start_seed=0"
    odd = [member_name({"rope.fixed": v}, 0) for v in ("a/b", "a b", "a:b", "../x", "é")]
    assert len(set(odd)) == len(odd)  # sanitised names keep a hash of the exact value
    for name in odd + [member_name({"scene.description": "x" * 500}, 0)]:
        assert len(name) <= MAX_NAME and "/" not in name and not name.startswith(".")
        assert all(c.isalnum() or c in "._=+-" for c in name)
    assert member_name({"scene.description": "x" * 500}, 0) != member_name({"scene.description": "x" * 501}, 0)
    assert member_name({"rope.end": [2.0, 0.0, 0.0]}, 1).startswith("rope.end=2.0-0.0-0.0_seed=1_")


@pytest.mark.parametrize("name", builtin_names())
def test_every_built_in_scene_round_trips_through_toml_text(name):
    data = tomllib.loads(builtin_text(name))
    assert tomllib.loads(dumps(data, header="a comment\nover two lines")) == data


def test_literals_read_back_to_the_same_bits():
    values = [0.1, 1 / 3, 1e-300, 5e-324, 1.7976931348623157e308, -0.0, 2**62, "tab\there \"q\" \\ é \x7f", True,
              [], {}, [[1.5, {"a": "b"}]], {"quoted key": 1}]  # fmt: skip
    for v in values:
        assert tomllib.loads(f"v = {literal(v)}")["v"] == v
    with pytest.raises(TypeError):
        literal(None)


def test_a_member_scene_is_the_base_with_its_overrides_and_seed():
    members = expand(ROPE, "built-in scene rope", {"rope.stiffness": [123.0], "simulation.dt": [0.01]}, seeds=2)
    m = members[1]
    scene = scene_from_text(m.text, label="built-in scene rope", base_dir=load_scene("rope").base_dir)
    spring = next(t for t in scene.system.terms if type(t).__name__ == "Spring")
    assert np.all(spring.stiffness == 123.0) and scene.dt == 0.01 and scene.seed == 1 and scene.name == "rope"
    assert m.text.startswith("# potentia sweep member rope.stiffness=123.0_simulation.dt=0.01_seed=1")
    assert tomllib.loads(f"v = {m.description}")["v"] == {"rope.stiffness": 123.0, "simulation.dt": 0.01, "seed": 1}
    nested = expand(ROPE, "built-in scene rope", {"rope.material.density": [1000.0]})[0]
    data = tomllib.loads(nested.text)
    assert data["rope"]["material"] == {"density": 1000.0}


def test_a_bad_value_for_a_member_is_left_to_the_member():
    (m,) = expand(ROPE, "built-in scene rope", {"rope.points": [-3]})  # the key exists: no refusal here
    with pytest.raises(Exception, match=r"\[rope\] points: must be >= 2"):
        scene_from_text(m.text, label="built-in scene rope", base_dir=load_scene("rope").base_dir)
