"""Per-particle shares of the Verlet skin (Simulation(share_steps=...), kernels.verlet_share).

- the list holds exactly the pairs within r_a + r_b + s_a + s_b (s from each free particle's
  speed at the rebuild, 0 for a fixed one), and a particle that has moved its share flags the
  next rebuild;
- every touching pair is listed at every step, across rebuilds and free insertions, and the
  run follows the one-skin run to round-off (the same contacts, summed in another order);
- a few fast particles among slow ones: twice the skin with shares lists fewer pairs than
  one skin for all and rebuilds less often;
- a checkpoint keeps the shares (resumed bitwise), and one written before them resumes with
  one skin for all.
"""
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import dpm
from dpm import kernels as K
from tests.dpm.test_fixed_and_events import _bed_on_base, _brute_pairs, _free_spots
from tests.dpm.test_neighbours import random_speeds_system


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(2, 80), seed=st.integers(0, 2**31 - 1), frac_fixed=st.floats(0, 0.5))
def test_list_is_the_pairs_within_the_shares(n, seed, frac_fixed):
    sim = random_speeds_system(n, seed, frac_fixed, share_steps=5)
    nf = sim.n_free
    share = np.zeros(len(sim.ids))
    speed = np.linalg.norm(sim.vel[:nf], axis=1)
    share[:nf] = np.minimum(0.2, 0.4 / K.SHARE_FLOOR + speed * 5 * sim.dt)
    np.testing.assert_allclose(sim.share, share, rtol=1e-15)
    got = {tuple(p) for p in sim.neighbour_pairs().tolist()}
    gap = (np.linalg.norm(sim.pos[:, None] - sim.pos[None], axis=-1)
           - sim.rad[:, None] - sim.rad[None, :])
    i, j = np.nonzero(np.triu(gap < share[:, None] + share[None, :], k=1))
    keep = (i < nf) | (j < nf)
    ids = sim.ids
    want = {tuple(sorted((int(ids[a]), int(ids[b])))) for a, b in zip(i[keep], j[keep])}
    assert got == want
    # a free particle displaced by just under its share leaves the list valid, just over flags
    # the rebuild
    for frac, flagged in ((0.99, 0), (1.01, 1)):
        if not nf:
            break
        sim.disp[:nf] = 0.0
        sim.disp[0, 1] = frac * sim.share[0]
        sim.istate[K.IState.NEED_REBUILD] = 0
        parts, _, nl, grid = sim._kernel_args()
        K.kick_drift(nf, parts, nl, grid, np.zeros(3), 0.0, sim.istate, False, False)
        assert sim.istate[K.IState.NEED_REBUILD] == flagged


def _insert_free(sim, n):
    """Up to n free particles falling at 0.9 m/s at places in the bed that overlap nobody;
    their ids."""
    new = _free_spots(sim, n)
    return sim.add_particles(new, velocities=np.tile([0.0, 0.0, -0.9], (len(new), 1)))


def test_every_contact_is_listed_and_the_run_follows_one_skin():
    """A bed settled on a base goes on from one state with one skin and with shares (twice the
    skin), each list rebuilt there: at every step every touching pair is in the shared list,
    through rebuilds and a free insertion (kernels.insert_pairs, its partners' displacement
    counted), and the two runs agree to round-off (observed: 1e-18 m, 3e-15 m/s after 500
    steps; a contact missed for one step changes a velocity by ~1e-3 m/s here)."""
    bed = _bed_on_base(n_free=300)
    bed.run(steps=20000)                        # landed: a bed, most grains slow
    assert len(bed.contacts()["i"]) > 0.4 * bed.n_free
    state = bed.state_dict()
    runs = {}
    for shares in (False, True):
        sim = dpm.Simulation.from_state_dict(state)
        # both lists rebuilt at this step: later rebuilds, which re-sort the rows, are what
        # differs (a run rebuilt at another step differs by ~1e-9 m after 500 steps, the
        # order of summation amplified by the collisions)
        if shares:
            sim.set_verlet(2 * sim.skin, share_steps=150)
        else:
            sim.set_verlet(sim.skin)
        sim.run(steps=100)
        rebuilds = sim.rebuilds
        ids = _insert_free(sim, 8)
        if shares:
            assert sim.rebuilds == rebuilds and not sim._need_list     # no rebuild
            near_new, crossed = set(), 0
            for _ in range(400):
                touching = _brute_pairs(sim, 0.0)
                assert touching <= {tuple(p) for p in sim.neighbour_pairs().tolist()}
                near_new |= {p for p in touching if set(p) & set(ids.tolist())}
                before = sim.rebuilds
                sim.run(steps=1)
                crossed += sim.rebuilds > before
            assert crossed >= 1                  # the check spans a rebuild
            assert near_new                      # and contacts of the inserted particles
        else:
            sim.run(steps=400)
        runs[shares] = sim
    a, b = runs[False], runs[True]
    assert b.rebuilds < a.rebuilds
    np.testing.assert_array_equal(a.particle_ids, b.particle_ids)
    np.testing.assert_allclose(a.positions, b.positions, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.velocities, b.velocities, rtol=0, atol=1e-9)


def test_a_fast_few_among_slow_particles_list_fewer_pairs_and_rebuild_less():
    """A loose lattice of slow particles and a few fast ones: one skin S for all against
    shares of 2 S. The fast ones get the room (a rebuild when they have moved S, not S / 2),
    the slow ones less than S / 2 each (fewer pairs)."""
    sp = dpm.Species(diameter=1.0, density=1.0, collision_time=1.0, restitution=0.8, friction=0.3)
    rng = np.random.default_rng(4)
    g = np.arange(0.6, 14.0, 1.25)
    pos = np.array([[x, y, z] for x in g for y in g for z in g[:4]])
    vel = rng.normal(0.0, 1e-3, pos.shape)
    vel[:6] = rng.normal(0.0, 1.0, (6, 3))
    out = {}
    for skin, steps in ((0.3, None), (0.6, 10)):
        sim = dpm.Simulation(sp, domain=((0, 14.4), (0, 14.4), (0, 14.4)),
                             periodic=(True, True, True), timestep=0.02, skin=skin,
                             inner_skin=0.3, share_steps=steps)
        sim.add_particles(pos, velocities=vel)
        pairs = len(sim.neighbour_pairs())
        sim.run(steps=400)
        out[steps] = pairs, sim.rebuilds
    (p1, r1), (p2, r2) = out[None], out[10]
    assert p2 < p1
    assert r2 <= 0.6 * r1


def test_an_insertion_counts_how_far_its_partner_has_moved():
    """A particle inserted beside one that has moved most of its share since the rebuild: the
    pair is listed within r_a + r_b + s_a + s_b + |d_b| (b may still move s_b + |d_b| from
    where it is before a rebuild), not just s_a + s_b."""
    sp = dpm.Species(diameter=1.0, density=1.0, collision_time=1.0, restitution=0.8, friction=0.3)
    sim = dpm.Simulation(sp, domain=((0, 10), (0, 10), (0, 10)), timestep=0.02, skin=0.8,
                         inner_skin=0.3, share_steps=10)
    sim.add_particles([[2.0, 5.0, 5.0], [8.0, 5.0, 5.0]])       # at rest, far apart
    sim._refresh()
    s = sim.share[0]
    assert s == 0.8 / K.SHARE_FLOOR
    moved = 0.9 * s                              # b = row 0 moves towards the new particle
    sim.pos[0, 0] += moved
    sim.disp[0, 0] += moved
    gap = 2 * s + 0.5 * moved                    # beyond s_a + s_b, within s_a + s_b + |d_b|
    new = sim.add_particles([[sim.pos[0, 0] + 1.0 + gap, 5.0, 5.0]])
    assert not sim._need_list                    # listed by kernels.insert_pairs
    listed = {tuple(p) for p in sim.neighbour_pairs().tolist()}
    assert tuple(sorted((int(sim.ids[0]), int(new[0])))) in listed


def test_checkpoint_keeps_the_shares_and_an_older_one_has_one_skin():
    sim = _bed_on_base(n_free=200)
    sim.set_verlet(2 * sim.skin, share_steps=25)
    sim.run(steps=600)
    d = sim.state_dict()
    copy = dpm.Simulation.from_state_dict(d)
    assert copy.share_steps == 25 and copy.skin == sim.skin
    np.testing.assert_array_equal(copy.share, sim.share)
    sim.run(steps=300)
    copy.run(steps=300)
    np.testing.assert_array_equal(copy.positions, sim.positions)
    # written before the shares: 4 scalars and no share array
    old = dict(d)
    old["scalars"] = d["scalars"][:4]
    del old["a_share"]
    legacy = dpm.Simulation.from_state_dict(old)
    assert legacy.share_steps == 0
    np.testing.assert_array_equal(legacy.share, 0.0)
    legacy.run(steps=50)
