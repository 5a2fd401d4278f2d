"""The strand solver's lanes: strands of unequal length, groups with and without a uniform layout, lane independence.

The pass solves strands in groups of ``_band.LANES``, sorted by length; a group whose strands have their
springs and bends at the same places runs them on every lane at once (``_strand_lanes``), any other
group strand by strand into its lanes. Both must give the general path's answer, and a strand's result
must not depend on its group, its lane or the thread count.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest

import potentia as pt
from potentia.integrators import _band
from potentia.integrators import strands as strand_module
from potentia.integrators.implicit import ImplicitEuler

H = 1.0 / 240.0


def shapes(lengths, seed=0):
    """One polyline per length: a root on a sphere of radius 0.1 m, growing out 0.2 m with a random wobble."""
    rng = np.random.default_rng(seed)
    out = []
    for P in lengths:
        n = rng.standard_normal(3)
        n[2] = abs(n[2]) + 0.5
        n /= np.linalg.norm(n)
        t = np.linspace(0.0, 0.2, P)[:, None]
        wobble = 0.004 * np.sin(40.0 * t + rng.uniform(0, 6.3)) * rng.standard_normal(3)
        out.append(0.1 * n + t * n + wobble)
    return out


def hair(polylines):
    """Strands from polylines: springs, curly-at-rest bends, the head, gravity and drag; two fixed points each."""
    x = np.concatenate(polylines)
    starts = np.cumsum([0] + [len(p) for p in polylines])
    pairs = np.concatenate(
        [np.stack([np.arange(a, b - 1), np.arange(a + 1, b)], 1) for a, b in zip(starts, starts[1:], strict=False)]
    )
    triples = np.concatenate(
        [
            np.stack([np.arange(a, b - 2), np.arange(a + 1, b - 1), np.arange(a + 2, b)], 1)
            for a, b in zip(starts, starts[1:], strict=False)
        ]
    )
    fixed = np.zeros(len(x), dtype=bool)
    fixed[starts[:-1]] = fixed[starts[:-1] + 1] = True
    s = pt.ParticleSystem(x, masses=np.full(len(x), 1e-4), fixed=fixed)
    s.add(pt.Spring(pairs, 50.0, 0.01))
    s.add(pt.BendSpring.at_rest(triples, 2e-4, x))
    s.add(pt.Sphere([0.0, 0.0, 0.0], 0.1, 200.0, 0.02))
    s.add(pt.Gravity())
    s.add(pt.Drag(2e-5))
    s.v = 0.3 * np.random.default_rng(1).standard_normal(x.shape) * ~fixed[:, None]
    return s, starts


def run(system, steps, solver="strands"):
    sim = pt.Simulator(system, H, integrator="implicit_euler", solver=solver)
    sim.step(steps)
    assert sim.integrator.last_solver == solver
    return sim


def relative(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


def unequal_lengths():
    """A model of mixed lengths: runs of equal lengths (uniform groups) and lengths from 3 to 25 (mixed groups)."""
    rng = np.random.default_rng(3)
    return [6] * 70 + [16] * 140 + list(rng.integers(3, 26, size=40))


def test_strands_of_unequal_length_agree_with_the_general_path():
    polylines = shapes(unequal_lengths())
    (a, _), (b, _) = hair(polylines), hair(polylines)
    sa = run(a, 40)
    run(b, 40, solver="banded")
    uniform = sa.integrator._plan.uniform
    assert uniform.any() and not uniform.all()  # both kinds of group were solved
    assert np.abs(a.x - hair(polylines)[0].x).max() > 1e-3  # the strands moved
    assert relative(a.x, b.x) <= 1e-10
    assert relative(a.v, b.v) <= 1e-10


def test_the_lanes_give_the_per_strand_answer(monkeypatch):
    """Springs and bends on every lane at once against the same strands evaluated one by one, over 100 steps."""
    polylines = shapes([12] * 130)
    (a, _), (b, _) = hair(polylines), hair(polylines)
    sa = run(a, 100)
    assert sa.integrator._plan.uniform.all()
    monkeypatch.setattr(strand_module, "uniform_groups", lambda offsets, order, groups, families: np.zeros(
        len(groups) - 1, dtype=bool))  # fmt: skip
    sb = run(b, 100)
    assert not sb.integrator._plan.uniform.any()
    assert relative(a.x, b.x) <= 1e-12
    assert relative(a.v, b.v) <= 1e-12


def test_a_strand_has_the_same_bits_in_any_group_and_lane():
    """Strands 60 … 69 of a groom of 70 (lanes 60 … 63 of one group, 0 … 5 of the next) and on their own (0 … 9)."""
    polylines = shapes([10] * 70)
    (a, starts), (b, _) = hair(polylines), hair(polylines[60:])
    mine = slice(starts[60], starts[70])
    b.v = a.v[mine]  # the same start
    run(a, 30)
    run(b, 30)
    assert np.array_equal(a.x[mine], b.x) and np.array_equal(a.v[mine], b.v)


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two threads to compare thread counts")
def test_bit_identical_on_any_thread_count_over_several_groups():
    def advance(threads):
        s, _ = hair(shapes(unequal_lengths()))
        integ = ImplicitEuler(solver="strands")
        before = numba.get_num_threads()
        numba.set_num_threads(threads)
        try:
            for _ in range(15):
                s._commit(*integ.advance(s, H))
        finally:
            numba.set_num_threads(before)
        return s.x, s.v

    (x1, v1), (x2, v2) = advance(1), advance(2)
    assert np.array_equal(x1, x2) and np.array_equal(v1, v2)


def test_uniform_groups_compares_lengths_and_places():
    # four strands of 3 particles in one group; pairs (0, 1), (1, 2) of each, counted from the strand's first
    offsets = np.array([0, 3, 6, 9, 12])
    order, groups = np.arange(4), np.array([0, 4])
    k = np.array([0, 1, 3, 4, 6, 7, 9, 10])
    l = k + 1
    starts = np.array([0, 2, 4, 6, 8])
    kinds = np.zeros(8, dtype=np.int64)
    assert strand_module.uniform_groups(offsets, order, groups, [(starts, (k, l), kinds)]).tolist() == [True]
    moved = l.copy()
    moved[5] = 6  # strand 2's second pair joins its particles 1 and 0: another place
    assert strand_module.uniform_groups(offsets, order, groups, [(starts, (k, moved), kinds)]).tolist() == [False]
    powered = kinds.copy()
    powered[3] = 1  # a power law, not a spring: the lanes take springs only
    assert strand_module.uniform_groups(offsets, order, groups, [(starts, (k, l), powered)]).tolist() == [False]
    longer = np.array([0, 3, 6, 9, 13])
    assert strand_module.uniform_groups(longer, order, groups, []).tolist() == [False]
    # two groups: only the one with the odd strand fails
    assert strand_module.uniform_groups(offsets, order, np.array([0, 2, 4]), [(starts, (k, moved), kinds)]).tolist() == [
        True, False]  # fmt: skip


def test_strand_groups_sort_by_length_and_fill_the_lanes():
    lengths = np.array([5, 3, 5, 9, 3] * 30)
    offsets = np.concatenate([[0], np.cumsum(lengths)])
    order, groups = strand_module.strand_groups(offsets, _band.LANES)
    assert sorted(order.tolist()) == list(range(len(lengths)))
    assert (np.diff(lengths[order]) >= 0).all()  # by length
    assert (np.diff(groups)[:-1] == _band.LANES).all() and 0 < groups[-1] - groups[-2] <= _band.LANES


def test_elastic_rods_on_the_lanes_give_the_per_strand_answer(monkeypatch):
    """ElasticRod's bends and twists on every lane at once against strand by strand (human hair, 130 strands).

    Human hair's stretch springs are stiff (about 660 N/m for these segments): a segment length that rounds one
    ulp (3.5e-18 m) the other way moves its force by about 2e-15 N against forces up to 3e-3 N, so the two
    evaluation orders agree to about 1e-12 of the largest force, not to 1e-16, and the steps to what that gives.
    The groom itself turns a start moved by one ulp into a larger difference over the same steps (after 100
    steps: 4.2e-10 in x, against 1.6e-10 between the two orders): the orders differ by rounding alone.
    """
    from potentia.scenes import generators

    def groom():
        s = generators.hair(strands=130, points=12, curl=0.01, material=pt.StrandMaterial()).system()
        s.add(pt.Gravity())
        s.v = 0.3 * np.random.default_rng(4).standard_normal(s.x.shape) * ~s.fixed[:, None]
        return s

    a, b = groom(), groom()
    sa = run(a, 30)
    assert sa.integrator._plan.uniform.all()
    monkeypatch.setattr(strand_module, "uniform_groups", lambda offsets, order, groups, families: np.zeros(
        len(groups) - 1, dtype=bool))  # fmt: skip
    run(b, 30)
    assert np.abs(a.x - groom().x).max() > 1e-3  # the strands moved
    assert relative(a.x, b.x) <= 1e-10  # seen: 1.8e-11
    assert relative(a.v, b.v) <= 1e-9  # seen: 1.1e-10
    # the groom's own response to rounding: every free coordinate of the start moved by one ulp, on the lanes
    monkeypatch.undo()
    c = groom()
    x = c.x.copy()
    free = ~c.fixed
    x[free] = np.nextafter(x[free], np.inf)
    c.x = x
    run(c, 30)
    assert relative(a.x, b.x) <= 10.0 * relative(a.x, c.x)  # seen: 1.8e-11 against 1.1e-10
    assert relative(a.v, b.v) <= 10.0 * relative(a.v, c.v)  # seen: 1.1e-10 against 3.5e-10
