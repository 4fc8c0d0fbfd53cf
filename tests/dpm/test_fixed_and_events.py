"""Fixed particles and scenario events: what the jet's speed work must not change.

- the wall contact's lever arm is MercuryDPM's r - delta/2 (LAMMPS's r as an option);
- fixed particles sit in a static block the kernels never move, scan or integrate, and no
  pair of two fixed particles is ever listed;
- a removal keeps the Verlet list and the contact history (no rebuild), and the forces that
  follow equal those of a fresh rebuild;
- an insertion keeps the contact history of the particles already there; a free insertion
  extends the list without a rebuild and the run matches the rebuilt one to round-off;
- insertions into spare rows and removals compacted from the first removed row give bitwise
  the trajectory of fresh arrays;
- a short window of the thesis's own jet (preset thesis-steady) runs, and 1 and 2 threads give
  bitwise the same trajectory on it (the count-balanced force blocks are race-free).
"""
import numpy as np
import pytest

import dpm
from dpm import kernels as K
from dpm.runner import JetRun
from tests.dpm.conftest import random_packing


def _wall_torque_ratio(species, delta, vt=0.05):
    """|torque| / |tangential force| of one particle pressed delta into a wall while sliding."""
    r = species.radius
    sim = dpm.Simulation(species, domain=((0, 0.01), (0, 0.01), (-0.001, 0.01)))
    sim.add_wall((0, 0, 1), (0, 0, 0))
    sim.add_particles([[0.005, 0.005, r - delta]], velocities=[[vt, 0.0, 0.0]])
    c = sim.contacts()                     # forces at the state, no time step taken
    assert len(c["i"]) == 1 and c["j"][0] == -1
    ft = np.linalg.norm(c["ft"][0])
    assert ft > 0
    return np.linalg.norm(sim.trq[0]) / ft


@pytest.mark.parametrize("delta_over_r", [0.01, 0.05, 0.1])
def test_wall_lever_arm_is_mercury_contact_point(delta_over_r):
    # MercuryDPM (BaseWall::getInteractionWith): the contact point sits r - delta/2 from the
    # centre, as for a pair; the torque of the tangential force is that lever times |F_t|.
    # (The old convention, r - delta, is off by delta/2: 0.5-5 % here, far above round-off.)
    sp = dpm.Species(diameter=6e-4, density=1442.0, collision_time=4e-4, restitution=0.6,
                     friction=0.5, gt_over_gn=2 / 7)
    r, delta = sp.radius, delta_over_r * sp.radius
    assert _wall_torque_ratio(sp, delta) == pytest.approx(r - 0.5 * delta, rel=1e-12)


def test_wall_lever_arm_radius_option():
    # the thesis's pair constants in LAMMPS's form (damping per unit m_eff, 1/s)
    sp = dpm.SpringDashpot(diameter=6e-4, density=1442.0, kn=5.163, kt=1.475, gamma_n=2554.0,
                           gamma_t=730.0, friction=0.5, lever_arm="radius")
    assert _wall_torque_ratio(sp, 0.05 * sp.radius) == pytest.approx(sp.radius, rel=1e-12)


def _bed_on_base(seed=3, n_free=400, threads=None):
    """Free particles dropped on a dense layer of fixed ones (a small jet base)."""
    sp = dpm.Species(diameter=1e-3, density=2500.0, collision_time=1e-4, restitution=0.5,
                     friction=0.5)
    rng = np.random.default_rng(seed)
    box = ((0, 0.012), (0, 0.012), (-0.001, 0.02))
    gx = np.arange(0.0005, 0.012, 0.001)
    base = np.array([[x, y, 0.0] for x in gx for y in gx])          # touching: fixed-fixed
    free = random_packing(n_free, ((0, 0.012), (0, 0.012), (0.0012, 0.012)), sp.radius, rng)
    sim = dpm.Simulation(sp, domain=box, periodic=(True, True, False), gravity=(2.0, 0.0, -9.0),
                         threads=threads)
    sim.add_wall((0, 0, 1), (0, 0, -0.0005))
    vel = np.vstack([np.zeros((len(base), 3)), rng.normal(0.0, 0.3, (n_free, 3)) - [0, 0, 0.8]])
    sim.add_particles(np.vstack([base, free]), velocities=vel,
                      fixed=np.r_[np.ones(len(base), bool), np.zeros(n_free, bool)])
    return sim


def test_fixed_block_is_static_and_never_paired_with_itself():
    sim = _bed_on_base()
    fixed_before = sim.positions[sim.fixed].copy()
    sim.run(steps=8000)
    assert sim.rebuilds > 3                          # the list was rebuilt on the way
    np.testing.assert_array_equal(sim.positions[sim.fixed], fixed_before)
    nf = sim.n_free
    assert np.all(sim.invm[:nf] > 0) and np.all(sim.invm[nf:] == 0)
    pairs = sim.neighbour_pairs()
    fixed_ids = set(sim.particle_ids[sim.fixed].tolist())
    both_fixed = [p for p in pairs.tolist() if p[0] in fixed_ids and p[1] in fixed_ids]
    assert both_fixed == []
    # and the free particles do rest on the base: free-fixed contacts exist
    c = sim.contacts()
    assert np.isin(c["j"], list(fixed_ids)).sum() + np.isin(c["i"], list(fixed_ids)).sum() > 20


def _history(sim):
    c = sim.contacts()
    key = [tuple(sorted(p)) for p in zip(c["i"].tolist(), c["j"].tolist())]
    sign = np.where(c["i"] < c["j"], 1.0, -1.0)[:, None]     # spring as seen by the lower id
    return {k: (h, d) for k, h, d in zip(key, sign * c["tangential_overlap"], c["overlap"])}


def test_removal_keeps_list_and_history_and_forces_match_a_fresh_rebuild():
    sim = _bed_on_base()
    sim.run(steps=2000)
    # an event refreshes the forces at the synchronised velocities, which re-applies the
    # Coulomb cap of sliding contacts; compare states both taken after such a refresh
    sim._stale = True
    before = _history(sim)
    pairs_before = {tuple(p) for p in sim.neighbour_pairs().tolist()}
    rebuilds = sim.rebuilds
    free_ids = sim.particle_ids[~sim.fixed]
    gone = set(free_ids[::7].tolist())
    sim.remove_particles(sorted(gone))
    after = _history(sim)                       # forces refreshed at the same state
    assert sim.rebuilds == rebuilds               # a removal needs no rebuild
    pairs_after = {tuple(p) for p in sim.neighbour_pairs().tolist()}
    assert pairs_after == {p for p in pairs_before if not (set(p) & gone)}
    kept = {k: v for k, v in before.items() if not (set(k) & gone)}
    assert kept.keys() == after.keys()
    for k, (h, d) in kept.items():
        # a second refresh at the same state re-caps a sliding spring to round-off
        np.testing.assert_allclose(after[k][0], h, rtol=1e-12, atol=0)
        assert after[k][1] == d
    # the refreshed forces equal those of a fresh rebuild of the same state (same pairs, same
    # springs; only the order of summation differs: round-off, 1e-12 of the largest force)
    forces = sim.forces
    sim._need_list = sim._stale = True
    fresh = sim.forces
    np.testing.assert_allclose(forces, fresh, rtol=0, atol=1e-12 * np.abs(fresh).max())


def _remove_pairs_numpy(keep, rows, start, nbr_j, hist, pdelta):
    """The pair-list compaction of a removal, written with NumPy masks (the reference)."""
    new_index = np.cumsum(keep) - 1
    npairs = start[rows]
    pair_i = np.repeat(np.arange(rows), np.diff(start[:rows + 1]))
    pair_j = nbr_j[:npairs]
    keep_pair = keep[pair_i] & keep[pair_j]
    n_rows = int(keep[:rows].sum())
    new_start = np.zeros(n_rows + 1, dtype=start.dtype)
    new_start[1:] = np.cumsum(np.bincount(new_index[pair_i[keep_pair]], minlength=n_rows))
    return (n_rows, new_start, new_index[pair_j[keep_pair]], hist[:npairs][keep_pair],
            pdelta[:npairs][keep_pair])


@pytest.mark.parametrize("where", ["anywhere", "last rows", "one late partner"])
def test_remove_pairs_kernel_matches_a_numpy_compaction(where):
    # anywhere: 20 % of the free and fixed particles, the first row too (the compaction
    # starts at row 0); the last rows (as a jet's plate end): the rows before them are only
    # renumbered; one late partner: one free particle whose own row is late but which is a
    # partner in earlier rows
    sim = _bed_on_base()
    sim.run(steps=500)
    rows = int(sim.istate[K.IState.LIST_ROWS])
    rng = np.random.default_rng(3)
    if where == "anywhere":
        keep = rng.random(len(sim.ids)) > 0.2
        keep[0] = False
    else:
        keep = np.ones(len(sim.ids), dtype=bool)
        if where == "last rows":
            keep[rows - rows // 20:rows] = False
            keep[rows + 3] = False                  # and a fixed particle
        else:
            j = sim.nbr_j[:int(sim.istate[K.IState.N_PAIRS])]
            keep[int(j[j < rows].max())] = False     # the last free row that is a partner
        firsts = [a for a in range(rows) if not keep[a] or not keep[
            sim.nbr_j[sim.nbr_start[a]:sim.nbr_start[a + 1]]].all()]
        assert firsts[0] > rows // 2                # most rows are only renumbered
    start, j, hist, delta = (a.copy() for a in (sim.nbr_start, sim.nbr_j, sim.hist, sim.pdelta))
    pf = sim.pf.copy()
    ref = _remove_pairs_numpy(keep, rows, start, j, hist, delta)
    n_rows, m = K.remove_pairs(keep, np.cumsum(keep) - 1, rows, start, j, hist, delta, pf)
    assert (n_rows, m) == (ref[0], len(ref[2]))
    assert 0 < m < sim.istate[K.IState.N_PAIRS]
    np.testing.assert_array_equal(start[:n_rows + 1], ref[1])
    assert np.all(start[n_rows:] == m)
    np.testing.assert_array_equal(j[:m], ref[2])
    np.testing.assert_array_equal(hist[:m], ref[3])
    np.testing.assert_array_equal(delta[:m], ref[4])
    assert np.all(pf[:m] == 0.0)
    assert np.count_nonzero(ref[4]) > 0             # contacts with history were kept


def test_insertion_keeps_the_history_of_the_particles_already_there():
    sim = _bed_on_base()
    sim.run(steps=2000)
    sim._stale = True                       # as an event's refresh does (see above)
    before = _history(sim)
    new = sim.add_particles([[0.006, 0.006, 0.0185], [0.003, 0.009, 0.0185]])
    after = _history(sim)
    for k, (h, d) in before.items():
        np.testing.assert_allclose(after[k][0], h, rtol=1e-12, atol=0)
        assert after[k][1] == d
    assert not (set(new.tolist()) & {i for k in after for i in k})   # in the air: no contact


def _brute_pairs(sim, reach):
    """Id pairs (lower first) of particles closer than r_a + r_b + reach (x, y periodic),
    leaving out fixed-fixed pairs, by brute force."""
    pos, rad, ids, fixed = sim.positions, sim.radii, sim.particle_ids, sim.fixed
    d = pos[:, None, :] - pos[None, :, :]
    for ax in (0, 1):
        length = sim.box[ax, 1] - sim.box[ax, 0]
        d[..., ax] -= length * np.round(d[..., ax] / length)
    close = np.linalg.norm(d, axis=2) < rad[:, None] + rad[None, :] + reach
    close &= ~(fixed[:, None] & fixed[None, :])
    a, b = np.nonzero(np.triu(close, 1))
    return {tuple(sorted((int(ids[i]), int(ids[j])))) for i, j in zip(a, b)}


def _free_spots(sim, n, seed=11):
    """Up to n (at least 4) positions in _bed_on_base's box that overlap no particle nor each
    other, drawn from a fixed seed: (k, 3)."""
    rng = np.random.default_rng(seed)
    pos, dmax = sim.positions, 2 * sim.radii.max()
    spots = []
    for c in rng.random((4000, 3)) * [0.011, 0.011, 0.008] + [0.0005, 0.0005, 0.001]:
        if (np.all(np.linalg.norm(pos - c, axis=1) > dmax * 1.0001)
                and all(np.linalg.norm(c - q) > dmax * 1.0001 for q in spots)):
            spots.append(c)
        if len(spots) == n:
            break
    assert len(spots) >= 4
    return np.array(spots)


def test_free_insertion_extends_the_list_without_a_rebuild():
    """Free particles inserted into a valid list get their own rows (kernels.insert_pairs),
    no rebuild: right after it the list holds every pair within r_a + r_b + skin of a new
    particle and keeps the old ones; at every step up to the next rebuild every touching pair
    is listed; and the run follows the one whose insertion rebuilt the list, to round-off."""
    runs = {}
    for rebuild in (False, True):
        sim = _bed_on_base(n_free=300)
        sim.run(steps=1500)
        listed_before = {tuple(p) for p in sim.neighbour_pairs().tolist()}
        free_new = _free_spots(sim, 8)              # the same in both runs
        rebuilds = sim.rebuilds
        if rebuild:
            sim._need_list = True                   # the reference: a full rebuild
        ids = sim.add_particles(free_new)
        listed = {tuple(p) for p in sim.neighbour_pairs().tolist()}
        if not rebuild:
            assert sim.rebuilds == rebuilds         # no rebuild for a free insertion
            assert listed_before <= listed
            near_new = {p for p in _brute_pairs(sim, sim.skin) if set(p) & set(ids.tolist())}
            assert near_new <= listed
            assert near_new                          # the test does insert beside neighbours
            n_checked = 0
            while sim.rebuilds == rebuilds:
                touching = _brute_pairs(sim, 0.0)
                assert touching <= {tuple(p) for p in sim.neighbour_pairs().tolist()}
                sim.run(steps=1)
                n_checked += 1
            assert n_checked > 3
            sim.run(steps=400 - n_checked)
        else:
            sim.run(steps=400)
        runs[rebuild] = sim
    a, b = runs[False], runs[True]
    np.testing.assert_array_equal(a.particle_ids, b.particle_ids)
    # the same physics; only the order of summation differs (the rows are sorted otherwise)
    np.testing.assert_allclose(a.positions, b.positions, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.velocities, b.velocities, rtol=0, atol=1e-6)


def _insert_rows_concatenate(self, add, fix, nf, kf):
    """The insertion as fresh arrays, [old free, new free, old fixed, new fixed] (the
    reference for the spare-row buffers of Simulation._insert_rows)."""
    for name, val in add.items():
        old = getattr(self, name)
        setattr(self, name, np.ascontiguousarray(np.concatenate(
            [old[:nf], val[~fix], old[nf:], val[fix]])))


def test_events_in_spare_rows_match_fresh_arrays(monkeypatch):
    # insertions and removals, alternated, each followed by steps: the spare-row buffers (and
    # the removal's compaction from the first removed row) give bitwise the trajectory of
    # fresh concatenated arrays
    def history(sim, reference):
        if reference:
            monkeypatch.setattr(sim, "_insert_rows",
                                _insert_rows_concatenate.__get__(sim))
        rng = np.random.default_rng(5)
        sim.run(steps=300)
        out = []
        for _ in range(6):
            xy = rng.random((12, 2)) * 0.011 + 0.0005
            new = np.c_[xy, np.full(12, 0.0185)]
            sim.add_particles(new[::2])
            sim.add_particles(new[1::2] + [0, 0, -0.002], fixed=rng.random() < 0.3)
            sim.run(steps=150)
            free = sim.particle_ids[~sim.fixed]
            sim.remove_particles(rng.choice(free, 9, replace=False))
            sim.run(steps=150)
            out.append((sim.particle_ids.copy(), sim.positions.copy(), sim.velocities.copy(),
                        sim.angular_velocities.copy()))
        return out
    got = history(_bed_on_base(n_free=200), reference=False)
    want = history(_bed_on_base(n_free=200), reference=True)
    for g, w in zip(got, want):
        for a, b in zip(g, w):
            np.testing.assert_array_equal(a, b)


def test_compact_rows_from_the_first_removed_row_matches_boolean_indexing():
    rng = np.random.default_rng(2)
    for n, w in ((1, 3), (50, 3), (400, 6)):
        a = rng.random((n, w))
        keep = rng.random(n) > 0.3
        keep[rng.integers(n)] = False
        want = a[keep].copy()
        m = K.compact_rows(keep, a, int(np.argmin(keep)))
        assert m == len(want)
        np.testing.assert_array_equal(a[:m], want)


def test_rebuild_matches_brute_force_pairs_with_fixed_block():
    sim = _bed_on_base(n_free=200)
    sim.run(steps=6000)
    sim._need_list = sim._stale = True
    _ = sim.forces                               # rebuild now: the list is exact at this state
    pairs = {tuple(p) for p in sim.neighbour_pairs().tolist()}
    x, r, ids, fixed = sim.positions, sim.radii, sim.particle_ids, sim.fixed
    d = x[:, None, :] - x[None, :, :]
    for ax in (0, 1):                                     # periodic x and y
        d[..., ax] -= sim.box_len[ax] * np.round(d[..., ax] / sim.box_len[ax])
    dist = np.linalg.norm(d, axis=-1)
    reach = r[:, None] + r[None, :] + sim.skin
    i, j = np.nonzero(np.triu(dist < reach, 1) & ~(fixed[:, None] & fixed[None, :]))
    brute = {(int(ids[a]), int(ids[b])) for a, b in zip(i, j)}
    assert pairs == brute
    assert sum(fixed[np.searchsorted(ids, a)] != fixed[np.searchsorted(ids, b)]
               for a, b in brute) > 100                  # many free-fixed pairs among them


@pytest.fixture(scope="module")
def thesis_window(tmp_path_factory):
    """The thesis's jet, preset thesis-steady with its writers off, for 0.002 s (10 events)."""
    def run(threads, name):
        cfg = dpm.load_config(preset="thesis-steady", overrides=[
            "run.duration=0.002", f"run.threads={threads}", "checkpoint.interval=0",
            "checkpoint.wall_interval=0"] + [f"output.{k}_interval=0" for k in
                                             ("data", "fstat", "ene", "snapshot", "vtk")])
        out = tmp_path_factory.mktemp(name)
        serial_below = dpm.Simulation.SERIAL_BELOW
        dpm.Simulation.SERIAL_BELOW = 0       # the parallel kernels even for a few particles
        try:
            r = JetRun.start(cfg, out)
            summary = r.run(progress=False)
            r.close()
        finally:
            dpm.Simulation.SERIAL_BELOW = serial_below
        return r.sim, summary
    return run


def test_thesis_steady_window_runs(thesis_window):
    sim, summary = thesis_window(1, "thesis1")
    assert summary["steps"] == 250 and summary["events"] == 10
    assert summary["particles_fixed"] > 70000          # the rough base and the funnel
    assert summary["counters"]["inserted"] == summary["particles_free"]   # nothing left yet
    assert sim.n_free == summary["particles_free"] > 1000
    assert np.all(sim.invm[sim.n_free:] == 0)


def test_thesis_steady_window_is_bitwise_thread_independent(thesis_window, two_threads):
    a, _ = thesis_window(1, "thesis_t1")
    b, _ = thesis_window(2, "thesis_t2")
    for get in ("positions", "velocities", "angular_velocities"):
        np.testing.assert_array_equal(getattr(a, get), getattr(b, get))
    assert int(a.istate[K.IState.REBUILDS]) == int(b.istate[K.IState.REBUILDS])


def test_removal_by_row_is_removal_by_id():
    # the jet's event removes by the rows of free_state (no id search): the same state, bitwise
    def run(by_rows):
        sim = _bed_on_base(n_free=200)
        rng = np.random.default_rng(11)
        sim.run(steps=300)
        for _ in range(3):
            ids, _, _ = sim.free_state()
            rows = np.sort(rng.choice(len(ids), 7, replace=False))
            if by_rows:
                sim.remove_rows(rows)
            else:
                sim.remove_particles(ids[rows].copy())
            sim.run(steps=100)
        return sim.particle_ids, sim.positions, sim.velocities, sim.angular_velocities
    for a, b in zip(run(True), run(False)):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("rows", [[-1], [5, 5], [10**6]])
def test_removal_by_row_names_bad_rows(rows):
    sim = _bed_on_base(n_free=50)
    n = sim.n_particles
    with pytest.raises(dpm.ConfigError, match="rows = .* not allowed"):
        sim.remove_rows(rows)
    assert sim.n_particles == n


def test_a_row_overflow_mid_run_grows_the_rows_not_the_pairs():
    # a rebuild inside the step loop whose longest row exceeds the row scratch: the scratch
    # grows (with room to spare) and the pair arrays keep their size; the trajectory is the
    # one that had the room from the start
    from dpm import kernels as K
    runs = []
    for squeeze in (False, True):
        sim = _bed_on_base(n_free=300)
        sim.run(steps=200)
        cap, rebuilds = sim.nbr_j.shape[0], sim.rebuilds
        if squeeze:
            sim.istate[K.IState.ROW_CAP] = 2            # shorter than the bed's rows
        sim.run(steps=1500)
        assert sim.rebuilds > rebuilds + 2
        lengths = np.diff(sim.nbr_start[:sim.n_free + 1])
        assert sim.istate[K.IState.ROW_CAP] >= lengths.max()
        if squeeze:
            assert sim.istate[K.IState.ROW_CAP] > lengths.max()     # room for the next one
            assert sim.nbr_j.shape[0] == cap
        runs.append(sim)
    np.testing.assert_array_equal(runs[0].positions, runs[1].positions)
    np.testing.assert_array_equal(runs[0].velocities, runs[1].velocities)
