"""Bitwise reproducibility: independent of the thread count, and across checkpoint/restart."""
import numpy as np
import pytest

import dpm
from dpm import kernels as K
from dpm.chute import load_chute
from tests.dpm.conftest import random_packing


def _bed(threads, seed=1):
    sp = dpm.Species(diameter=1e-3, density=2500.0, collision_time=1e-4, restitution=0.6,
                     friction=0.5)
    rng = np.random.default_rng(seed)
    box = ((0, 0.03), (0, 0.01), (0, 0.012))
    sim = dpm.Simulation(sp, domain=box, periodic=(True, True, False),
                         gravity=(4.0, 0.0, -9.0), threads=threads)
    sim.SERIAL_BELOW = 0                  # force the parallel path even for this small bed
    sim.add_wall((0, 0, 1), (0, 0, 0))
    pos = random_packing(1000, ((0, 0.03), (0, 0.01), (0.0005, 0.0065)), sp.radius, rng)
    sim.add_particles(pos, velocities=rng.normal(0, 0.3, pos.shape))
    return sim


def _state(sim):
    return [sim.positions, sim.velocities, sim.angular_velocities, sim.forces]


def test_one_and_two_threads_are_bitwise_identical_on_a_bed(two_threads):
    a, b = _bed(1), _bed(2)
    assert a.istate[K.IState.N_BLOCKS] >= 3     # several force blocks: the colouring is exercised
    a.run(steps=600)
    b.run(steps=600)
    assert a.rebuilds > 2 and len(a.contacts()["i"]) > 50
    for x, y in zip(_state(a), _state(b)):
        np.testing.assert_array_equal(x, y)


def test_chute_benchmark_positions_bitwise_identical_for_1_and_2_threads(two_threads):
    runs = []
    for threads in (1, 2):
        sim = load_chute(threads=threads)
        sim.run(steps=1000)
        runs.append(sim.positions)
    np.testing.assert_array_equal(runs[0], runs[1])


def test_inner_skin_sets_the_cost_not_the_trajectory():
    """The force loop visits the same contacts in the same order whatever the inner skin; only
    how often the inner list is refreshed changes (dpm.jet.INNER_SKIN_D relies on this)."""
    runs = []
    for frac in (1 / 6, 1 / 2, 1.0):
        sim = _bed(None, seed=2)
        sim.set_inner_skin(frac * sim.skin)
        sim.run(steps=300)
        sim.set_inner_skin(0.25 * frac * sim.skin)        # mid-run, as a resumed jet does
        sim.run(steps=300)
        assert sim.rebuilds > 2 and len(sim.contacts()["i"]) > 50
        runs.append(_state(sim))
    for other in runs[1:]:
        for x, y in zip(runs[0], other):
            np.testing.assert_array_equal(x, y)
    with pytest.raises(dpm.ConfigError, match="inner_skin = 0.0 is not allowed"):
        sim.set_inner_skin(0.0)


def test_restart_from_state_dict_is_bitwise_identical():
    ref = _bed(None, seed=4)
    ref.run(steps=300)
    ref.run(steps=300)
    sim = _bed(None, seed=4)
    sim.run(steps=300)
    saved = {k: np.array(v) for k, v in sim.state_dict().items()}   # as if via a file
    del sim
    back = dpm.Simulation.from_state_dict(saved)
    back.SERIAL_BELOW = 0
    back.run(steps=300)
    assert back.time == ref.time and back.step_count == ref.step_count
    for x, y in zip(_state(ref), _state(back)):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(back.particle_ids, ref.particle_ids)


def test_add_and_remove_keep_contact_history():
    sp = dpm.Species(diameter=1e-3, density=2500.0, collision_time=1e-4, restitution=0.6,
                     friction=0.5)
    sim = dpm.Simulation(sp, domain=((-0.01, 0.01),) * 3, gravity=(0, 0, -9.81))
    sim.add_wall((0, 0, 1), (0, 0, 0))
    ids = sim.add_particles([[0, 0, 0.5e-3], [0.005, 0.005, 0.5e-3]],
                            velocities=[[0.01, 0, 0], [0, 0, 0]])
    sim.run(steps=200)                       # the first one slides: its wall spring is stretched
    spring = sim.contacts()["tangential_overlap"][sim.contacts()["i"] == ids[0]]
    assert np.linalg.norm(spring) > 0
    sim.remove_particles([ids[1]])
    new = sim.add_particles([[-0.005, -0.005, 0.005]])
    after = sim.contacts()
    np.testing.assert_array_equal(after["tangential_overlap"][after["i"] == ids[0]], spring)
    assert list(sim.particle_ids) == [ids[0], new[0]]
    with pytest.raises(ValueError, match="not in the simulation"):
        sim.remove_particles([ids[1]])


def test_chunked_runs_equal_one_long_run():
    # the second half kick is fused into the next drift inside a run; split runs must agree
    a, b = _bed(None, seed=9), _bed(None, seed=9)
    a.run(steps=120)
    for _ in range(40):
        b.run(steps=3)
    for x, y in zip(_state(a), _state(b)):
        np.testing.assert_array_equal(x, y)


def test_force_block_queue_counter_is_atomic():
    """The force loop's work queue (kernels._fetch_add): 20,000 increments from every thread
    hand out each ticket 0..19,999 exactly once (a lost update would repeat one and skip
    another) and leave the counter at 20,000."""
    from numba import njit, prange

    @njit(parallel=True)
    def draw(counter, tickets):
        for i in prange(tickets.shape[0]):
            tickets[i] = K._fetch_add(counter, 0, 1)

    counter = np.zeros(1, dtype=np.int64)
    tickets = np.full(20_000, -1, dtype=np.int64)
    draw(counter, tickets)
    assert counter[0] == 20_000
    assert np.array_equal(np.sort(tickets), np.arange(20_000))
