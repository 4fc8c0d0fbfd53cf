"""The cell-sorted Verlet list finds exactly the pairs a brute-force search finds."""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import dpm


def brute_force_pairs(pos, rad, fixed, box, periodic, skin):
    box = np.asarray(box, float)
    L = box[:, 1] - box[:, 0]
    d = pos[:, None, :] - pos[None, :, :]
    d = np.where(periodic, d - L * np.floor(d / L + 0.5), d)
    r2 = np.sum(d**2, axis=-1)
    reach = rad[:, None] + rad[None, :] + skin
    i, j = np.nonzero(np.triu(r2 < reach**2, k=1))
    keep = ~(fixed[i] & fixed[j])
    return np.stack([i[keep], j[keep]], axis=1)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(2, 120), seed=st.integers(0, 2**31 - 1),
       periodic=st.tuples(st.booleans(), st.booleans(), st.booleans()),
       shape=st.tuples(st.floats(2.5, 12), st.floats(2.5, 12), st.floats(2.5, 12)),
       poly=st.booleans(), frac_fixed=st.floats(0, 0.5))
def test_cell_list_equals_brute_force(n, seed, periodic, shape, poly, frac_fixed):
    sp = dpm.Species(diameter=1.0, density=1.0, collision_time=1.0, restitution=0.8, friction=0.3)
    rng = np.random.default_rng(seed)
    skin = 0.2
    box = np.array([[-1.0, -1.0 + s * (2 * 1.0 + skin) / 1.0] for s in shape])
    sim = dpm.Simulation(sp, domain=box, periodic=periodic, skin=skin)
    lo, hi = box[:, 0], box[:, 1]
    # overlaps allowed and some particles outside the box on open axes: clamped cells must
    # still find every pair
    span = hi - lo
    pos = lo - 0.3 * span * ~np.array(periodic) + rng.random((n, 3)) * span * (
        1 + 0.6 * ~np.array(periodic))
    pos = np.where(periodic, lo + np.mod(pos - lo, span), pos)
    rad = rng.uniform(0.25, 1.0, n) if poly else np.full(n, 0.5)
    fixed = rng.random(n) < frac_fixed
    sim.add_particles(pos, fixed=fixed, radii=rad)
    got = sim.neighbour_pairs()
    want = brute_force_pairs(pos, rad, fixed, box, np.array(periodic), skin)
    want = want[np.lexsort((want[:, 1], want[:, 0]))]
    np.testing.assert_array_equal(got, want)


def test_list_follows_motion_across_periodic_faces():
    # particles streaming through periodic faces: after many rebuilds the list still equals
    # the brute-force list at the last rebuild's positions (all pairs within reach now)
    sp = dpm.Species(diameter=1e-3, density=2500.0, collision_time=1e-4, restitution=0.9,
                     friction=0.3)
    rng = np.random.default_rng(5)
    box = ((0, 6e-3), (0, 5e-3), (0, 4e-3))
    sim = dpm.Simulation(sp, domain=box, periodic=(True, True, True))
    from tests.dpm.conftest import random_packing
    pos = random_packing(40, box, sp.radius, rng)
    sim.add_particles(pos, velocities=rng.normal(0, 0.5, (40, 3)) + [3.0, -2.0, 1.0])
    sim.run(steps=3000)
    assert sim.rebuilds > 20
    got = {tuple(p) for p in sim.neighbour_pairs()}
    x = sim.positions
    touching = brute_force_pairs(x, sim.radii, sim.fixed, box, np.array([True] * 3), 0.0)
    assert {tuple(p) for p in touching} <= got       # every current contact is listed
    assert np.all((x >= np.array(box)[:, 0]) & (x < np.array(box)[:, 1]))


def random_speeds_system(n, seed, frac_fixed, **sim_kw):
    """n unit spheres scattered in a 5^3 box (a fraction fixed), slow and fast ones (speeds
    ~0.01 and ~1), skin 0.4, inner skin 0.3, dt 0.02, lists built; sim_kw go to Simulation."""
    sp = dpm.Species(diameter=1.0, density=1.0, collision_time=1.0, restitution=0.8, friction=0.3)
    rng = np.random.default_rng(seed)
    box = np.array([[0.0, 5.0], [0.0, 5.0], [0.0, 5.0]])
    sim = dpm.Simulation(sp, domain=box, skin=0.4, inner_skin=0.3, timestep=0.02, **sim_kw)
    pos = rng.random((n, 3)) * 5.0
    fixed = rng.random(n) < frac_fixed
    vel = rng.normal(0.0, 1.0, (n, 3)) * rng.choice([0.01, 1.0], (n, 1))
    sim.add_particles(pos, velocities=vel, fixed=fixed)
    sim._refresh()
    return sim


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(2, 80), seed=st.integers(0, 2**31 - 1), frac_fixed=st.floats(0, 0.5))
def test_inner_list_is_the_pairs_within_the_speed_shares(n, seed, frac_fixed):
    # the inner list holds exactly the Verlet pairs whose gap is below s_a + s_b, each share s
    # from the particle's speed (dpm.kernels.inner_share; 0 for a fixed particle), and a
    # particle that moves more than its share flags the next refresh
    from dpm import kernels as K
    sim = random_speeds_system(n, seed, frac_fixed)
    nf = sim.n_free
    share = np.zeros(len(sim.ids))
    speed = np.linalg.norm(sim.vel[:nf], axis=1)
    share[:nf] = np.minimum(0.15, 0.3 / K.INNER_FLOOR + speed * K.INNER_STEPS * sim.dt)
    np.testing.assert_allclose(sim.in_skin[:nf], share[:nf], rtol=1e-15)
    a = np.repeat(np.arange(nf), sim.in_count[:nf])
    np.testing.assert_array_equal(np.diff(sim.in_start[:nf + 1]), sim.in_count[:nf])
    b = sim.in_b[:sim.in_start[nf]]
    # the dense inner rows are the outer rows' pairs, in their order
    np.testing.assert_array_equal(b, sim.nbr_j[sim.in_k[:sim.in_start[nf]]])
    assert np.all(np.diff(sim.in_k[:sim.in_start[nf]]) > 0)
    got = {(min(i, j), max(i, j)) for i, j in zip(a.tolist(), b.tolist())}
    gap = (np.linalg.norm(sim.pos[:, None] - sim.pos[None], axis=-1)
           - sim.rad[:, None] - sim.rad[None, :])
    i, j = np.nonzero(np.triu(gap < share[:, None] + share[None, :], k=1))
    keep = (i < nf) | (j < nf)
    assert got == set(zip(i[keep].tolist(), j[keep].tolist()))
    # a free particle displaced by more than its share: kick_drift counts it
    if nf:
        sim.disp[:nf] = sim.in_disp[:nf]
        sim.disp[0, 0] += 1.01 * sim.in_skin[0]
        parts, _, nl, grid = sim._kernel_args()
        stale = K.kick_drift(nf, parts, nl, grid, np.zeros(3), 0.0, sim.istate, False, False)
        assert stale == 1


def _insert_pairs_reference(lo, hi, pos, disp, share, rad, skin, shared, box_len, periodic):
    """kernels.insert_pairs's rows by an O(N) scan per new row: every b (not a, not a new
    row below a) within rc of a, in row order."""
    rows = []
    for a in range(lo, hi):
        dv = pos[a] - pos
        for c in range(3):
            if periodic[c]:
                dv[:, c] -= box_len[c] * np.round(dv[:, c] / box_len[c])
        if shared:
            rc = rad[a] + share[a] + rad + share + np.linalg.norm(disp, axis=1)
        else:
            rc = rad[a] + skin + rad
        ok = (dv**2).sum(axis=1) < rc**2
        b = np.arange(len(pos))
        ok &= (b != a) & ~((b >= lo) & (b < a))
        rows.append(b[ok])
    return rows


@pytest.mark.parametrize("with_shares", [False, True])
@pytest.mark.parametrize("periodic", [(True, True, False), (False, False, False)])
def test_insert_pairs_equals_a_scan(with_shares, periodic):
    # the kernel's cell grid over the new rows' box gives the rows a scan of every particle
    # gives, pair for pair and in the same order: a cluster of new rows whose box reaches
    # across the periodic x face, in a box whose y axis the cluster spans (one cell along it)
    from dpm import kernels as K
    rng = np.random.default_rng(7)
    r, skin = 0.5e-3, 0.4e-3
    box_len = np.array([0.05, 0.004, 0.02])
    n_old, k = 6000, 40
    old = rng.uniform(0, 1, (n_old, 3)) * box_len
    new = np.column_stack([rng.uniform(0.044, 0.0499, k),
                           rng.uniform(0, box_len[1], k), rng.uniform(0.008, 0.012, k)])
    pos = np.vstack([old, new])
    n = len(pos)
    rad = np.full(n, r) * rng.uniform(0.6, 1.0, n)
    vel = rng.normal(0, 0.5, (n, 3))
    share = np.where(np.arange(n) < n_old, rng.uniform(0, 0.5 * skin, n), 0.0)
    # an old particle has moved at most its share since the rebuild
    disp = rng.normal(0, 1, (n, 3))
    disp *= (share * rng.uniform(0, 1, n) / np.linalg.norm(disp, axis=1))[:, None]
    cap = 40 * k
    nbr_start = np.zeros(n + 1, dtype=np.int64)
    nbr_j = np.full(cap, -1, dtype=np.int64)
    hist, pf, pdelta = np.ones((cap, 3)), np.ones((cap, 3)), np.ones(cap)
    m = K.insert_pairs(n_old, n, pos, vel, disp, share, rad, skin, 2e-3 if with_shares else 0.0,
                       2 * r + skin, box_len, np.array(periodic), nbr_start, nbr_j, hist, pf,
                       pdelta, 0)
    assert m > 0
    ref = _insert_pairs_reference(n_old, n, pos, disp, share, rad, skin, with_shares, box_len,
                                  periodic)
    assert sum(len(x) for x in ref) == m
    for a, want in zip(range(n_old, n), ref):
        np.testing.assert_array_equal(nbr_j[nbr_start[a]:nbr_start[a + 1]], want)
    assert not hist[:m].any() and not pf[:m].any() and not pdelta[:m].any()
