"""The Python layer of the DPM solver: validation, state, and the calls into the kernels.

The state is plain numpy arrays (see :mod:`dpm.kernels` for the layout). Rows are kept in
the solver's own order: the free particles first (rows < n_free, re-sorted by cell at each
neighbour rebuild), then the fixed ones (cell-sorted once, when fixed particles are added or
the cell grid changes; no kernel moves, scans or integrates them). Every public read-back is
in insertion order, i.e. sorted by the stable particle id.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import time as _time

import numba
import numpy as np

from granjet.errors import ConfigError

from . import kernels as K
from .species import Species, SpringDashpot, contact_parameters

_PARTICLE_3 = ("pos", "vel", "omg", "ang", "frc", "trq", "disp")
_PARTICLE_1 = ("rad", "mass", "invm", "invI", "share")
#: the per-particle row arrays
_ROWS = _PARTICLE_3 + _PARTICLE_1 + ("ids", "wht", "wfc")
_PAIR_SLOTS_PER_PARTICLE = 16      # initial pair capacity; grows on overflow


def _as_vec3(name, value):
    a = np.asarray(value, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} = {value!r} is not allowed: must be 3 finite numbers")
    return a


def _rows3(name, value, n):
    a = np.asarray(value, dtype=float)
    if a.ndim == 1 and a.shape == (3,) and n == 1:
        a = a[None, :]
    if a.shape != (n, 3):
        raise ConfigError(f"{name} has shape {a.shape}: must be ({n}, 3)")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} contains non-finite values: all entries must be finite")
    return np.ascontiguousarray(a)


class Simulation:
    """A DPM simulation of one species in a box, with planar walls and fixed particles.

    Parameters
    ----------
    species : Species or SpringDashpot
        Material and contact parameters.
    domain : ((x0, x1), (y0, y1), (z0, z1))
        Box, m. Periodic axes wrap at its faces; on other axes it only sizes the cell grid
        (particles outside it are still simulated; removing them is the scenario's job).
    periodic : (bool, bool, bool)
        Periodicity per axis. A periodic length must be at least two interaction ranges.
    gravity : 3 floats
        Body acceleration, m/s^2.
    timestep : float or None
        Time step, s; None uses ``species.timestep`` (t_c / 50). At most t_c / 10.
    skin : float or None
        Verlet-list skin, m; None uses 0.3 particle diameters. The list is rebuilt (cell
        search) when a particle has moved skin / 2.
    share_steps : float or None
        None or 0: one skin for all, as above. A positive number gives each free particle its
        own share s of the skin at each rebuild, skin / 8 plus what it covers in share_steps
        steps at its speed, at most skin / 2 (dpm.kernels.verlet_share); a pair is listed
        within r_a + r_b + s_a + s_b and the list is rebuilt once a particle has moved its
        share. Where a few particles are fast (a falling jet over a slow heap) the fast ones
        get the room and the list lasts longer; the contacts are the same either way.
    inner_skin : float or None
        Largest gap of the inner list, m, in (0, skin]; None uses skin / 6. The force loop
        visits only the pairs within r_a + r_b + s_a + s_b, each share s set from the
        particle's speed (dpm.kernels.inner_share, at most inner_skin / 2), refreshed from the
        Verlet list once a particle has moved its share.
    threads : int or None
        numba threads for the kernels; None keeps numba's current setting.
    angles : bool
        Integrate the particles' rotation angles (Pseudocode 1; written to Mercury .data).
        False saves memory traffic where nothing reads them (benchmarks); `angles` then stay 0.
    """

    def __init__(self, species, domain, periodic=(False, False, False), gravity=(0.0, 0.0, 0.0),
                 timestep=None, skin=None, threads=None, inner_skin=None, angles=True,
                 share_steps=None):
        if not isinstance(species, (Species, SpringDashpot)):
            raise ConfigError(f"species = {species!r} is not allowed: must be a dpm.Species or "
                             "dpm.SpringDashpot")
        self.species = species
        box = np.asarray(domain, dtype=float)
        if box.shape != (3, 2) or not np.all(np.isfinite(box)) or np.any(box[:, 1] <= box[:, 0]):
            raise ConfigError(f"domain = {domain!r} is not allowed: must be ((x0, x1), (y0, y1), "
                             "(z0, z1)) finite with x0 < x1, y0 < y1, z0 < z1")
        self.box = box
        per = tuple(bool(p) for p in periodic)
        if len(per) != 3:
            raise ConfigError(f"periodic = {periodic!r} is not allowed: must be 3 booleans")
        self.periodic = np.array(per, dtype=np.bool_)
        self.gravity = _as_vec3("gravity", gravity)
        dt = species.timestep if timestep is None else timestep
        t_c = species.collision_time
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and 0 < dt <= t_c / 10):
            raise ConfigError(f"timestep = {dt!r} is not allowed: must be in (0, t_c/10 = "
                             f"{t_c / 10:.6g}] s so that a collision spans at least 10 steps")
        self.dt = float(dt)
        # a wide Verlet skin makes cell searches rare; the inner list keeps the force loop short
        skin = 0.3 * species.diameter if skin is None else skin
        if not (isinstance(skin, (int, float)) and math.isfinite(skin) and skin > 0):
            raise ConfigError(f"skin = {skin!r} is not allowed: must be a finite number > 0 m")
        self.skin = float(skin)
        self._set_share_steps(share_steps)
        self.fstate = np.array([np.inf, np.nan])
        self.set_inner_skin(self.skin / 6.0 if inner_skin is None else inner_skin)
        if threads is not None and not (
            isinstance(threads, int) and 1 <= threads <= numba.config.NUMBA_NUM_THREADS
        ):
            raise ConfigError(f"threads = {threads!r} is not allowed: must be an integer in "
                             f"[1, {numba.config.NUMBA_NUM_THREADS}]")
        self.threads = threads
        self.track_angles = bool(angles)
        kn, kt, gn, gt, mu, mass_weighted, to_contact = contact_parameters(species)
        self._law = K.ContactLaw(kn=kn, kt=kt, gn=gn, gt=gt, mu=mu, mass_weighted=mass_weighted,
                                 to_contact=to_contact)
        self.time = 0.0
        self.step_count = 0
        self._next_id = 0
        self._walls_n = np.zeros((0, 3))
        self._walls_p = np.zeros(0)
        self.istate = np.zeros(K.ISTATE_LEN, dtype=np.int64)
        self.istate[K.IState.ROW_CAP] = 24
        self._zero3 = np.zeros(3)
        self._timers = np.zeros(len(K.Timer))
        self._py_timers: dict[str, float] = {}
        self._refresh_ticks = np.zeros(len(K.Timer))   # ticks of rebuilds in refreshes
        self._cal = np.zeros(2)         # (ticks, seconds) over kernel calls: tick -> second
        self._refresh_s = np.zeros(len(K.Timer))   # seconds in refreshes, per kernel phase
        self._block_start = np.zeros(2, dtype=np.int64)
        self._stale = True             # forces must be recomputed before the next step
        self._need_list = True         # ... and the neighbour list rebuilt first
        self.n_free = 0                # rows [0, n_free) free, [n_free, n) fixed
        self._scratch_cap = -1
        self._row_bufs: dict[str, np.ndarray] = {}     # spare-row buffers (_insert_rows)
        self._alloc_particles(0)
        self._alloc_pairs(0)
        self._grid_for(self.species.radius)

    # ------------------------------------------------------------------ allocation
    def _alloc_particles(self, n):
        for name in _PARTICLE_3:
            setattr(self, name, np.zeros((n, 3)))
        for name in _PARTICLE_1:
            setattr(self, name, np.zeros(n))
        self.ids = np.zeros(n, dtype=np.int64)
        self.wht = np.zeros((n, len(self._walls_p), 3))
        self.wfc = np.zeros((n, len(self._walls_p), 3))
        self.nbr_start = np.zeros(n + 1, dtype=np.int64)
        self.in_count = np.zeros(n, dtype=np.int64)
        self._alloc_scratch(n)

    def _alloc_scratch(self, n):
        """Scratch buffers of the rebuild for at least n free rows; grown by 25 % at a time so
        that insertions do not reallocate (kernels take the row count explicitly). The list's
        row starts and inner counts (state) are kept."""
        row_cap = int(self.istate[K.IState.ROW_CAP])
        if n <= self._scratch_cap and self._rows_j.shape[0] >= n * row_cap:
            return
        cap = max(n, int(1.25 * self._scratch_cap) + 16)
        self._scratch_cap = cap
        for name, width in (("nbr_start", cap + 1), ("in_count", cap), ("in_start", cap + 1)):
            old = getattr(self, name, None)
            new = np.zeros(width, dtype=np.int64)
            if old is not None:
                m = min(len(old), width)
                new[:m] = old[:m]
            setattr(self, name, new)
        # each refresh of the inner list sets them for every row (nothing to carry over)
        self.in_skin = np.zeros(cap)
        self.in_disp = np.zeros((cap, 3))
        self._rows_j = np.zeros(cap * int(self.istate[K.IState.ROW_CAP]), dtype=np.int64)
        self._cxyz = np.zeros((cap, 3), dtype=np.int64)
        self._cell = np.zeros(cap, dtype=np.int64)
        self._order = np.zeros(cap, dtype=np.int64)
        self._fcs = np.zeros(cap, dtype=np.int64)
        self._counts = np.zeros(cap + 1, dtype=np.int64)
        self._buf3 = np.zeros((cap, 3))
        self._buf1 = np.zeros(cap)
        self._bufi = np.zeros(cap, dtype=np.int64)
        self._bufw = np.zeros((cap, len(self._walls_p), 3))

    def _alloc_pairs(self, cap):
        self.nbr_j = np.zeros(cap, dtype=np.int64)
        self.in_k = np.zeros(cap, dtype=np.int64)
        self.in_b = np.zeros(cap, dtype=np.int64)
        self.in_tmp = np.zeros((cap, 2), dtype=np.int64)
        self.hist = np.zeros((cap, 3))
        self.pf = np.zeros((cap, 3))
        self.pdelta = np.zeros(cap)
        self._new_j = np.zeros(cap, dtype=np.int64)
        self._new_hist = np.zeros((cap, 3))
        self._new_delta = np.zeros(cap)

    def _grow_pairs(self, needed):
        cap = max(int(needed * 1.25) + 64, 2 * self.nbr_j.shape[0])
        old = {k: getattr(self, k) for k in ("nbr_j", "hist", "pf", "pdelta")}
        npairs = int(self.istate[K.IState.N_PAIRS])
        self._alloc_pairs(cap)
        for k, v in old.items():
            getattr(self, k)[:npairs] = v[:npairs]

    def _grid_for(self, rmax):
        """Cell grid: cells at least one interaction range wide, at most ~8 cells a particle."""
        reach = 2.0 * rmax + self.skin
        lengths = self.box[:, 1] - self.box[:, 0]
        for ax in range(3):
            if self.periodic[ax] and lengths[ax] < 2.0 * reach:
                raise ConfigError(
                    f"domain along {'xyz'[ax]} is {lengths[ax]:.6g} m: a periodic length "
                    f"must be at least 2 (2 r_max + skin) = {2 * reach:.6g} m")
        ncell = np.maximum(1, np.floor(lengths / reach)).astype(np.int64)
        limit = max(self.CELLS_PER_PARTICLE * len(self.rad), 4096)
        while np.prod(ncell) > limit:       # coarser cells beat a huge, mostly empty grid
            ncell = np.maximum(1, (ncell * 0.8).astype(np.int64))
        if (getattr(self, "ncell", None) is not None and np.array_equal(ncell, self.ncell)
                and reach == self._reach):
            return False                    # same grid: the fixed block stays sorted
        self.ncell = ncell
        # the axis with most cells is the slowest in the cell id: it is cut into force blocks
        slow = int(np.argmax(ncell))
        axes = [slow] + [a for a in range(3) if a != slow]
        stride = np.zeros(3, dtype=np.int64)
        stride[axes[2]] = 1
        stride[axes[1]] = ncell[axes[2]]
        stride[axes[0]] = ncell[axes[1]] * ncell[axes[2]]
        self._stride, self._slow = stride, slow
        ncol = int(ncell[slow])
        n_blocks = 1 if ncol < 3 else 3 * min(ncol // 3, 64)
        self._block_start = np.zeros(n_blocks + 1, dtype=np.int64)
        self.istate[K.IState.N_BLOCKS] = n_blocks
        self.cell_size = lengths / ncell
        self.box_len = lengths.copy()
        ncolumns = int(np.prod(ncell)) // int(ncell[self._fast_axis()])
        self._col_start = np.zeros(ncolumns + 1, dtype=np.int64)
        # _sort_fixed fills them
        self._fixed_col = np.zeros(ncolumns + 1, dtype=np.int64)
        self._fixed_fc = np.zeros(0, dtype=np.int64)
        self._reach = reach
        return True

    def _fast_axis(self):
        """The cell axis with stride 1, by the kernels' rule."""
        return int(K.fast_axis(self._stride))

    def _sort_fixed(self):
        """Cell-sort the fixed block (rows >= n_free) for the current grid and set its cell
        starts; renumbers the fixed rows, so pair-list references to them are remapped."""
        nf, n = self.n_free, len(self.ids)
        m = n - nf
        order = np.zeros(m, dtype=np.int64)
        start = np.zeros(int(np.prod(self.ncell)) + 1, dtype=np.int64)
        K.sort_block(self.pos[nf:], self.box[:, 0].copy(), self.cell_size, self.ncell,
                     self._stride, self.periodic, order, start)
        moved = not (m == 0 or np.array_equal(order, np.arange(m)))
        if moved:
            for name in _ROWS:
                arr = getattr(self, name)
                arr[nf:] = arr[nf:][order]
        # what the pair scan reads: the column starts (every ncell[fast]-th cell start) and
        # each fixed row's cell along the fast axis
        self._fixed_col = start[::int(self.ncell[self._fast_axis()])].copy()
        self._fixed_fc = np.zeros(m, dtype=np.int64)
        K.fast_cells(self.pos[nf:], self.box[:, 0].copy(), self.cell_size, self.ncell,
                     self._stride, self.periodic, self._fixed_fc)
        if not moved:
            return
        inverse = np.empty(m, dtype=np.int64)
        inverse[order] = np.arange(m)
        j = self.nbr_j[:int(self.istate[K.IState.N_PAIRS])]
        fx = j >= nf
        j[fx] = nf + inverse[j[fx] - nf]

    def _set_share_steps(self, share_steps):
        if share_steps is None:
            share_steps = 0.0
        if not (isinstance(share_steps, (int, float)) and math.isfinite(share_steps)
                and share_steps >= 0):
            raise ConfigError(f"share_steps = {share_steps!r} is not allowed: must be None or a "
                              "finite number >= 0 (steps)")
        self.share_steps = float(share_steps)
        self._share_time = self.share_steps * self.dt

    def set_verlet(self, skin, share_steps=None):
        """Set the Verlet list's skin [m] and per-particle shares (the constructor's `skin`,
        `share_steps`); the list is rebuilt before the next step. The contacts, and so the
        physics, are the same; the bits of a trajectory are not (the rebuilds, which re-sort
        the particles, come at other steps)."""
        if not (isinstance(skin, (int, float)) and math.isfinite(skin) and skin > 0):
            raise ConfigError(f"skin = {skin!r} is not allowed: must be a finite number > 0 m")
        inner = float(self.fstate[K.FState.INNER_SKIN])
        if inner > skin:
            raise ConfigError(f"skin = {skin!r} is not allowed: must be at least the inner skin "
                              f"{inner:.6g} m (set_inner_skin first)")
        self._set_share_steps(share_steps)
        self.skin = float(skin)
        rmax = float(self.rad.max()) if len(self.rad) else self.species.radius
        if self._grid_for(rmax):
            self._sort_fixed()
        self._need_list = True
        self._stale = True

    def set_inner_skin(self, inner_skin):
        """Set the inner list's largest gap, m, in (0, skin]; the next step refreshes it. It
        sets how often the list is refreshed, not the trajectory: the force loop visits the
        same contacts in the same order whatever it is."""
        if not (isinstance(inner_skin, (int, float)) and 0 < inner_skin <= self.skin):
            raise ConfigError(f"inner_skin = {inner_skin!r} is not allowed: must be in (0, skin = "
                              f"{self.skin:.6g}] m")
        self.fstate[K.FState.INNER_SKIN] = float(inner_skin)
        self.fstate[K.FState.MOVED] = np.inf

    # ------------------------------------------------------------------ building the system
    def add_particles(self, positions, velocities=None, angular_velocities=None, fixed=False,
                      radii=None):
        """Add particles; returns their stable ids (int64, increasing, never reused).

        positions, velocities, angular_velocities : (k, 3) arrays, m, m/s, rad/s
        fixed : bool or (k,) bools; fixed particles have infinite mass and never move
        radii : None (the species radius) or (k,) radii, m, each in (0, 2 species radius]
        """
        pos = np.asarray(positions, dtype=float)
        if pos.ndim != 2 or pos.shape[1] != 3:
            raise ConfigError(f"positions has shape {pos.shape}: must be (k, 3)")
        k = pos.shape[0]
        pos = _rows3("positions", pos, k)
        vel = np.zeros((k, 3)) if velocities is None else _rows3("velocities", velocities, k)
        omg = (np.zeros((k, 3)) if angular_velocities is None
               else _rows3("angular_velocities", angular_velocities, k))
        fix = np.broadcast_to(np.asarray(fixed, dtype=bool), (k,)).copy()
        if radii is None:
            rad = np.full(k, self.species.radius)
        else:
            rad = np.broadcast_to(np.asarray(radii, dtype=float), (k,)).copy()
            bad = ~np.isfinite(rad) | (rad <= 0) | (rad > 2 * self.species.radius)
            if np.any(bad):
                raise ConfigError(f"radii = {rad[bad][0]!r} is not allowed: must be in (0, "
                                 f"{2 * self.species.radius:.6g}] m")
        if k == 0:
            return np.zeros(0, dtype=np.int64)
        mass = self.species.density * (4.0 / 3.0) * np.pi * rad**3
        invm = np.where(fix, 0.0, 1.0 / mass)
        invI = np.where(fix, 0.0, 1.0 / (0.4 * mass * rad**2))
        vel[fix] = 0.0
        omg[fix] = 0.0
        new_ids = np.arange(self._next_id, self._next_id + k, dtype=np.int64)
        self._next_id += k
        zeros3 = np.zeros((k, 3))
        nw = self.wht.shape[1]
        add = dict(pos=pos, vel=vel, omg=omg, ang=zeros3, frc=zeros3, trq=zeros3, disp=zeros3,
                   rad=rad, mass=mass, invm=invm, invI=invI, share=np.zeros(k), ids=new_ids,
                   wht=np.zeros((k, nw, 3)), wfc=np.zeros((k, nw, 3)))
        nf, kf = self.n_free, int((~fix).sum())
        # rows: [old free, new free, old fixed, new fixed]; the list's rows (free only) stay
        # valid, its references to fixed rows shift by the new free count
        self._insert_rows(add, fix, nf, kf)
        if kf:
            with self._threads():
                K.shift_fixed_refs(self.nbr_j, int(self.istate[K.IState.N_PAIRS]), nf, kf)
        rows = int(self.istate[K.IState.LIST_ROWS])
        self.n_free = nf + kf
        n = len(self.ids)
        self._alloc_scratch(n)
        self.nbr_start[rows + 1:self.n_free + 1] = self.nbr_start[rows]
        if n > self.nbr_j.shape[0] // _PAIR_SLOTS_PER_PARTICLE:
            self._grow_pairs(max(n * _PAIR_SLOTS_PER_PARTICLE, int(self.istate[K.IState.N_PAIRS])))
        regrid = self._grid_for(float(self.rad.max()))
        if regrid or kf < k:
            self._sort_fixed()
        # free particles added to a valid list get their own rows' pairs (kernels.insert_pairs)
        # instead of a rebuild of the whole list: a jet's funnel is topped up every few steps
        if not (self._need_list or regrid or kf < k or rows != nf):
            self._need_list = not self._insert_pairs(nf, nf + kf)
        else:
            self._need_list = True
        self._stale = True
        return new_ids

    def _insert_pairs(self, lo, hi) -> bool:
        """The list rows of the free rows lo..hi-1 just inserted; False if it cannot be done
        (the caller rebuilds)."""
        for _ in range(2):
            # _grid_for has just set _reach = 2 r_max + skin for these rows
            m = K.insert_pairs(lo, hi, self.pos, self.vel, self.disp, self.share, self.rad,
                               self.skin, self._share_time, self._reach, self.box_len,
                               self.periodic, self.nbr_start, self.nbr_j, self.hist, self.pf,
                               self.pdelta, int(self.istate[K.IState.N_PAIRS]))
            if m >= 0:
                self.istate[K.IState.N_PAIRS] = m
                self.istate[K.IState.LIST_ROWS] = hi
                self.fstate[K.FState.MOVED] = np.inf       # the inner list must take them
                return True
            self._grow_pairs(2 * self.nbr_j.shape[0])
        return False

    def _insert_rows(self, add, fix, nf, kf):
        """Rows [old free, new free, old fixed, new fixed] of every row array. The arrays are
        prefix views of buffers with spare rows (grown by 25 % at a time), so an insertion
        moves only the fixed block, not the whole system into fresh arrays (page faults and
        all: add_particles took 26 ms an event at 166,000 rows, 5 ms now, both beside a run)."""
        n0 = len(self.ids)
        n1 = n0 + len(fix)
        bufs = self._row_bufs
        for name, val in add.items():
            old = getattr(self, name)
            buf = bufs.get(name)
            if (buf is None or buf.shape[0] < n1 or buf.shape[1:] != old.shape[1:]
                    or old.shape[0] != n0 or not old.flags.c_contiguous
                    or old.__array_interface__["data"][0] != buf.__array_interface__["data"][0]):
                buf = np.zeros((int(1.25 * n1) + 64,) + old.shape[1:], dtype=old.dtype)
                buf[:nf] = old[:nf]
                bufs[name] = buf
            # the fixed block moves up by kf rows (through a copy: the ranges overlap)
            buf[nf + kf:n1 - (len(fix) - kf)] = old[nf:].copy()
            buf[nf:nf + kf] = val[~fix]
            buf[n1 - (len(fix) - kf):n1] = val[fix]
            setattr(self, name, buf[:n1])

    def add_wall(self, normal, point):
        """Add an infinite planar wall through `point` (m) with unit `normal` pointing from the
        wall into the side where particles live (2.25)."""
        nrm = _as_vec3("normal", normal)
        length = np.linalg.norm(nrm)
        if length == 0:
            raise ConfigError("normal = (0, 0, 0) is not allowed: must be a non-zero vector")
        nrm = nrm / length
        pt = _as_vec3("point", point)
        self._walls_n = np.vstack([self._walls_n, nrm[None, :]])
        self._walls_p = np.append(self._walls_p, float(nrm @ pt))
        n = len(self.ids)
        self.wht = np.concatenate([self.wht, np.zeros((n, 1, 3))], axis=1)
        self.wfc = np.concatenate([self.wfc, np.zeros((n, 1, 3))], axis=1)
        self._bufw = np.zeros((max(self._scratch_cap, n), len(self._walls_p), 3))
        self._stale = True
        return len(self._walls_p) - 1

    def remove_particles(self, ids):
        """Delete particles by stable id; contacts among the others keep their history."""
        ids = np.asarray(ids, dtype=np.int64).ravel()
        if ids.size == 0:
            return
        kill = np.isin(self.ids, ids)
        if kill.sum() != np.unique(ids).size:
            missing = np.setdiff1d(ids, self.ids)
            raise ConfigError(f"ids {missing[:5].tolist()} are not in the simulation")
        self._remove(~kill)

    def remove_rows(self, rows):
        """Delete particles by their row in the solver's current order (the order of
        :meth:`free_state`), as remove_particles does by id; a scenario event that already has
        the rows skips the id search over the whole system."""
        rows = np.asarray(rows, dtype=np.int64).ravel()
        if rows.size == 0:
            return
        n = len(self.ids)
        if rows.min() < 0 or rows.max() >= n or np.unique(rows).size != rows.size:
            raise ConfigError(f"rows = {rows[:5].tolist()} are not allowed: must be distinct "
                             f"rows in [0, {n})")
        keep = np.ones(n, dtype=bool)
        keep[rows] = False
        self._remove(keep)

    def _remove(self, keep):
        """Delete the rows where keep is False; contacts among the others keep their history."""
        new_index = np.cumsum(keep) - 1
        nf = self.n_free
        removed_fixed = not keep[nf:].all()
        rows = int(self.istate[K.IState.LIST_ROWS])
        n_rows, m = K.remove_pairs(keep, new_index, rows, self.nbr_start, self.nbr_j, self.hist,
                                   self.pdelta, self.pf)
        self.istate[K.IState.N_PAIRS] = m
        self.istate[K.IState.LIST_ROWS] = n_rows
        first = int(np.argmin(keep))                  # the first row removed
        for name in _ROWS:
            a = np.ascontiguousarray(getattr(self, name))   # (no copy) so the reshape is a view
            k = K.compact_rows(keep, a.reshape(a.shape[0], -1), first)
            setattr(self, name, a[:k])
        self.n_free = int(keep[:nf].sum())
        # the kept free rows keep their (cell-sorted) order, so the force blocks stay valid
        # once their bounds are renumbered; only the inner list's slots must be rebuilt
        below = np.concatenate([[0], np.cumsum(keep[:nf])])
        self._block_start = below[np.minimum(self._block_start, nf)]
        self.fstate[K.FState.MOVED] = np.inf
        if removed_fixed:
            self._sort_fixed()
        self._stale = True

    # ------------------------------------------------------------------ running
    def _kernel_args(self):
        """The kernels' named groups over the current arrays (rebuilt per call: the arrays
        are reallocated as particles come and go)."""
        parts = K.Particles(pos=self.pos, vel=self.vel, omg=self.omg, ang=self.ang, frc=self.frc,
                            trq=self.trq, disp=self.disp, rad=self.rad, mass=self.mass,
                            invm=self.invm, invI=self.invI, ids=self.ids)
        walls = K.Walls(normal=self._walls_n, offset=self._walls_p, spring=self.wht,
                        force=self.wfc)
        nl = K.NeighbourList(start=self.nbr_start, j=self.nbr_j, hist=self.hist, pf=self.pf,
                             pdelta=self.pdelta, in_k=self.in_k, in_b=self.in_b,
                             in_count=self.in_count, in_start=self.in_start,
                             in_tmp=self.in_tmp, in_skin=self.in_skin,
                             in_disp=self.in_disp, block_start=self._block_start,
                             share=self.share)
        grid = K.CellGrid(box_lo=self.box[:, 0].copy(), box_len=self.box_len,
                          cell_size=self.cell_size, ncell=self.ncell, stride=self._stride,
                          slow=self._slow, periodic=self.periodic, skin=self.skin,
                          fixed_col=self._fixed_col, fixed_fc=self._fixed_fc,
                          share_time=self._share_time)
        return parts, walls, nl, grid

    def _scratch(self):
        return K.Scratch(cxyz=self._cxyz, cell=self._cell, order=self._order,
                         col_start=self._col_start, fcs=self._fcs, counts=self._counts,
                         rows_j=self._rows_j,
                         new_j=self._new_j, new_hist=self._new_hist, new_delta=self._new_delta,
                         buf3=self._buf3, buf1=self._buf1, bufi=self._bufi, bufw=self._bufw)

    def _grow(self, status):
        if status == K.Status.ROW_OVERFLOW:
            self.istate[K.IState.ROW_CAP] = int(self.istate[K.IState.ROW_CAP] * 1.5) + 4
            self._rows_j = np.zeros(max(self._scratch_cap, 1) * int(self.istate[K.IState.ROW_CAP]),
                                    dtype=np.int64)
        else:
            self._grow_pairs(int(self.istate[K.IState.NEEDED_CAP]))

    def _rebuild(self):
        while self._need_list:
            parts, walls, nl, grid = self._kernel_args()
            status = K.rebuild(self.n_free, parts, walls, nl, grid, self._scratch(), self.istate,
                               self._refresh_ticks)
            if status == K.Status.OK:
                self._need_list = False
                break
            self._grow(status)
        parts, _, nl, grid = self._kernel_args()
        K.inner_rebuild(self.n_free, parts, nl, grid, self.fstate[K.FState.INNER_SKIN], self.dt)
        self.fstate[K.FState.MOVED] = 0.0

    def _refresh(self):
        """After particles or walls changed: rebuild the list if it is invalid (insertion; a
        removal keeps it), refresh the inner list, and evaluate forces at the current state
        without stretching the tangential springs (no time passes)."""
        with self._threads():
            t0 = _time.perf_counter()
            self._rebuild()
            t1 = _time.perf_counter()
            self._forces(update=False)
            self._refresh_s[K.Timer.NEIGHBOUR] += t1 - t0
            self._refresh_s[K.Timer.FORCE] += _time.perf_counter() - t1
        self._stale = False

    def _forces(self, update):
        parts, walls, nl, grid = self._kernel_args()
        K.clear_forces(self.n_free, self.frc, self.trq)
        K.pair_forces(self.n_free, parts, nl, grid, self._law, self.dt, update)
        K.wall_forces(self.n_free, parts, walls, self._law, self._zero3, self.dt, update)

    #: cap on the cell grid, in cells per particle: the counting sort visits every cell, but
    #: cells coarser than the interaction range multiply the candidates of every pair scan
    CELLS_PER_PARTICLE = 64

    #: below this many particles the kernels run on one thread: a parallel region costs
    #: microseconds (milliseconds on a loaded machine), more than such a step's work
    SERIAL_BELOW = 4000

    @contextlib.contextmanager
    def _threads(self):
        want = 1 if self.n_free < self.SERIAL_BELOW else self.threads
        if want is None:
            yield
            return
        before = numba.get_num_threads()
        numba.set_num_threads(want)
        try:
            yield
        finally:
            numba.set_num_threads(before)

    def _advance(self, nsteps):
        done_total = 0
        with self._threads():
            while done_total < nsteps:
                tick0, sec0 = K.read_ticks(), _time.perf_counter()
                parts, walls, nl, grid = self._kernel_args()
                row_cap = int(self.istate[K.IState.ROW_CAP])
                done = K.advance(nsteps - done_total, self.n_free, parts, walls, nl, grid,
                                 self._scratch(), self._law, self.gravity, self._zero3, self.dt,
                                 self.track_angles, self.fstate, self.istate, self._timers)
                self._cal += (K.read_ticks() - tick0, _time.perf_counter() - sec0)
                done_total += done
                if done_total < nsteps:                  # a rebuild overflowed mid-step
                    # the rebuild raises ROW_CAP only for a row overflow (to the longest row)
                    self._grow(K.Status.ROW_OVERFLOW
                               if self.istate[K.IState.ROW_CAP] > row_cap else K.Status.OVERFLOW)
        self.step_count += nsteps
        self.time = self.step_count * self.dt

    def run(self, duration=None, steps=None, progress=False):
        """Advance by `steps` time steps, or by `duration` seconds (rounded to whole steps).

        progress : show a tqdm bar (simulated time, particles, particle-steps/s).
        """
        if (duration is None) == (steps is None):
            raise ConfigError("give exactly one of duration (s) or steps")
        if steps is None:
            if not (isinstance(duration, (int, float)) and math.isfinite(duration)
                    and duration >= 0):
                raise ConfigError(f"duration = {duration!r} is not allowed: must be a finite "
                                 "number >= 0 s")
            steps = int(round(duration / self.dt))
        if not (isinstance(steps, (int, np.integer)) and steps >= 0):
            raise ConfigError(f"steps = {steps!r} is not allowed: must be an integer >= 0")
        steps = int(steps)
        if steps == 0:
            return self
        if self._stale:
            self._refresh()
        if not progress:
            self._advance(steps)
            return self
        from tqdm.auto import tqdm
        chunk = max(1, steps // 200)
        t0 = _time.perf_counter()
        with tqdm(total=steps, unit="step", desc="dpm", dynamic_ncols=True) as bar:
            done = 0
            while done < steps:
                m = min(chunk, steps - done)
                self._advance(m)
                done += m
                wall = _time.perf_counter() - t0
                bar.set_postfix(t=f"{self.time:.4g}s", N=self.n_particles,
                                ps_per_s=f"{self.n_particles * done / max(wall, 1e-12):.3g}")
                bar.update(m)
        return self

    # ------------------------------------------------------------------ reading back
    @property
    def n_particles(self) -> int:
        return len(self.ids)

    def _sorted(self, arr):
        return arr[np.argsort(self.ids, kind="stable")].copy()

    @property
    def positions(self):
        """(N, 3) centres, m, insertion order."""
        return self._sorted(self.pos)

    @property
    def velocities(self):
        """(N, 3) velocities, m/s, insertion order."""
        return self._sorted(self.vel)

    @property
    def angular_velocities(self):
        """(N, 3) angular velocities, rad/s, insertion order."""
        return self._sorted(self.omg)

    @property
    def angles(self):
        """(N, 3) integrated rotation angles (Pseudocode 1), rad, insertion order."""
        return self._sorted(self.ang)

    @property
    def fixed(self):
        """(N,) True for fixed (infinite-mass) particles, insertion order."""
        return self._sorted(self.invm == 0.0)

    @property
    def radii(self):
        """(N,) radii, m."""
        return self._sorted(self.rad)

    @property
    def masses(self):
        """(N,) masses, kg (fixed particles report their material mass)."""
        return self._sorted(self.mass)

    @property
    def particle_ids(self):
        """(N,) stable ids in insertion order."""
        return np.sort(self.ids)

    @property
    def forces(self):
        """(N, 3) total contact force on each particle at the current state, N (on fixed
        particles summed from their contacts: the kernels keep no force on them)."""
        if self._stale:
            self._refresh()
        f = self.frc.copy()
        nf, npairs = self.n_free, int(self.istate[K.IState.N_PAIRS])
        j = self.nbr_j[:npairs]
        on = j >= nf
        np.subtract.at(f, j[on], self.pf[:npairs][on])
        return self._sorted(f)

    def free_state(self):
        """(ids, positions, velocities) of the free particles in the solver's current row
        order (views: read them before the next step or change of particles). For scenario
        events that need no id order; avoids sorting the whole system."""
        nf = self.n_free
        return self.ids[:nf], self.pos[:nf], self.vel[:nf]

    @property
    def walls(self):
        """List of (unit normal, offset p) with the wall being r . n = p."""
        return [(self._walls_n[w].copy(), float(self._walls_p[w]))
                for w in range(len(self._walls_p))]

    def kinetic_energy(self):
        """Translational + rotational kinetic energy of the free particles, J."""
        free = self.invm > 0
        m = self.mass[free]
        inertia = 0.4 * m * self.rad[free] ** 2
        return float(0.5 * np.sum(m * np.sum(self.vel[free] ** 2, axis=1))
                     + 0.5 * np.sum(inertia * np.sum(self.omg[free] ** 2, axis=1)))

    def potential_energy(self):
        """Elastic energy of the normal and tangential springs plus gravitational energy
        (zero at the origin) of the free particles, J."""
        if self._stale:
            self._refresh()
        npairs = int(self.istate[K.IState.N_PAIRS])
        d = self.pdelta[:npairs]
        h = self.hist[:npairs]
        kn, kt = self._law.kn, self._law.kt
        e = 0.5 * kn * np.sum(d**2) + 0.5 * kt * np.sum(h**2)
        if len(self._walls_p):
            free = self.invm > 0
            dist = self.pos @ self._walls_n.T - self._walls_p[None, :]
            dw = np.where(free[:, None], np.maximum(self.rad[:, None] - dist, 0.0), 0.0)
            e += 0.5 * kn * np.sum(dw**2) + 0.5 * kt * np.sum(self.wht**2)
        free = self.invm > 0
        e -= float(np.sum(self.mass[free] * (self.pos[free] @ self.gravity)))
        return float(e)

    def momentum(self):
        """Total linear momentum of the free particles, kg m/s."""
        free = self.invm > 0
        return (self.mass[free, None] * self.vel[free]).sum(axis=0)

    def angular_momentum(self, about=None):
        """Total angular momentum (orbital + spin) of the free particles about `about`
        (default: their centre of mass), kg m^2/s. Meaningful without periodic wrapping."""
        free = self.invm > 0
        m = self.mass[free]
        x = self.pos[free]
        c = (m[:, None] * x).sum(0) / m.sum() if about is None else _as_vec3("about", about)
        orbital = np.cross(x - c, m[:, None] * self.vel[free]).sum(axis=0)
        spin = ((0.4 * m * self.rad[free] ** 2)[:, None] * self.omg[free]).sum(axis=0)
        return orbital + spin

    def neighbour_pairs(self):
        """(M, 2) ids of the pairs in the Verlet list (smaller id first), sorted."""
        if self._stale:
            self._refresh()
        npairs = int(self.istate[K.IState.N_PAIRS])
        rows = int(self.istate[K.IState.LIST_ROWS])
        a = self.ids[np.repeat(np.arange(rows), np.diff(self.nbr_start[:rows + 1]))]
        b = self.ids[self.nbr_j[:npairs]]
        pairs = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)
        return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]

    def contacts(self):
        """Active contacts at the current state, one row each (see the module docs of dpm)."""
        if self._stale:
            self._refresh()
        npairs = int(self.istate[K.IState.N_PAIRS])
        rows = int(self.istate[K.IState.LIST_ROWS])
        pair_i = np.repeat(np.arange(rows), np.diff(self.nbr_start[:rows + 1]))
        pair_j = self.nbr_j[:npairs]
        on = self.pdelta[:npairs] > 0
        a, b = pair_i[on], pair_j[on]
        dx = self.pos[a] - self.pos[b]
        dx -= np.where(self.periodic, self.box_len * np.floor(dx / self.box_len + 0.5), 0.0)
        nrm = dx / np.linalg.norm(dx, axis=1)[:, None]
        delta = self.pdelta[:npairs][on]
        force = self.pf[:npairs][on]
        out = dict(i=self.ids[a], j=self.ids[b],
                   point=self.pos[a] - (self.rad[a] - 0.5 * delta)[:, None] * nrm,
                   overlap=delta, normal=nrm, force=force,
                   tangential_overlap=self.hist[:npairs][on])
        if len(self._walls_p):
            dist = self.pos @ self._walls_n.T - self._walls_p[None, :]
            free = self.invm > 0
            pw, w = np.nonzero((self.rad[:, None] - dist > 0) & free[:, None])
            if len(pw):
                lev = dist[pw, w]
                nw = self._walls_n[w]
                wall = dict(i=self.ids[pw], j=-1 - w.astype(np.int64),
                            point=self.pos[pw] - lev[:, None] * nw, overlap=self.rad[pw] - lev,
                            normal=nw, force=self.wfc[pw, w], tangential_overlap=self.wht[pw, w])
                out = {k: np.concatenate([out[k], wall[k]]) for k in out}
        nrm = out["normal"]
        fn = np.sum(out["force"] * nrm, axis=1)
        out["fn"] = fn
        out["ft"] = out["force"] - fn[:, None] * nrm
        return out

    # ------------------------------------------------------------------ profiling
    @property
    def timings(self):
        """Wall seconds per phase: neighbour, force, integrate (kernels) and any phases the
        scenario timed with :meth:`timer`."""
        per_tick = self._cal[1] / self._cal[0] if self._cal[0] > 0 else 0.0
        sec = self._timers * per_tick + self._refresh_s
        t = {"neighbour": float(sec[K.Timer.NEIGHBOUR]), "force": float(sec[K.Timer.FORCE]),
             "integrate": float(sec[K.Timer.INTEGRATE]),
             "neighbour_serial": float(sec[K.Timer.SERIAL])}
        t.update(self._py_timers)
        return t

    @contextlib.contextmanager
    def timer(self, phase):
        """Time a block of scenario work (e.g. 'boundaries', 'output') into `timings`."""
        t0 = _time.perf_counter()
        try:
            yield
        finally:
            self._py_timers[phase] = self._py_timers.get(phase, 0.0) + _time.perf_counter() - t0

    def reset_timings(self):
        self._timers[:] = 0.0
        self._cal[:] = 0.0
        self._refresh_s[:] = 0.0
        self._py_timers.clear()

    @property
    def rebuilds(self) -> int:
        """Neighbour-list rebuilds so far."""
        return int(self.istate[K.IState.REBUILDS])

    # ------------------------------------------------------------------ checkpointing
    _STATE_ARRAYS = (_PARTICLE_3 + _PARTICLE_1 + ("ids", "wht", "wfc", "nbr_start", "nbr_j",
                     "hist", "pf", "pdelta", "istate", "_walls_n", "_walls_p",
                     "_timers", "_cal", "_refresh_s", "_block_start", "in_k",
                     "in_count", "fstate"))
    #: layout of the rows in a checkpoint: 2 = free block first, fixed block cell-sorted
    LAYOUT = 2

    def state_dict(self):
        """Everything needed to continue bitwise identically, as a dict of numpy arrays."""
        # the row and pair arrays have spare capacity (grown in steps): only what is in use is
        # copied (a copy of the whole capacity first cost GBs at the kinetic jet's size)
        npairs = int(self.istate[K.IState.N_PAIRS])
        in_use = dict(nbr_start=self.n_free + 1, in_count=self.n_free, nbr_j=npairs,
                      hist=npairs, pf=npairs, pdelta=npairs, in_k=npairs)
        d = {f"a_{k}": np.array(getattr(self, k)[:in_use[k]] if k in in_use
                                else getattr(self, k)) for k in self._STATE_ARRAYS}
        d["pair_capacity"] = np.array(self.nbr_j.shape[0], dtype=np.int64)
        d["species_kind"] = np.array(type(self.species).__name__)
        for f in dataclasses.fields(self.species):
            v = getattr(self.species, f.name)
            d[f"species_{f.name}"] = np.array(v) if isinstance(v, str) else np.array(
                np.nan if v is None else v, dtype=float)
        d["box"] = self.box.copy()
        d["periodic"] = self.periodic.copy()
        d["gravity"] = self.gravity.copy()
        d["scalars"] = np.array([self.dt, self.skin, self.time, self.fstate[K.FState.INNER_SKIN],
                                 self.share_steps], dtype=float)
        d["counters"] = np.array([self.step_count, self._next_id, int(self._stale),
                                  -1 if self.threads is None else self.threads,
                                  int(self.track_angles), self.n_free, int(self._need_list),
                                  self.LAYOUT], dtype=np.int64)
        return d

    @classmethod
    def from_state_dict(cls, d):
        """Rebuild a Simulation saved by :meth:`state_dict`."""
        kind = str(d["species_kind"])
        species_cls = {"Species": Species, "SpringDashpot": SpringDashpot}[kind]
        kw = {}
        for f in dataclasses.fields(species_cls):
            raw = np.asarray(d[f"species_{f.name}"])
            if raw.dtype.kind in "US":
                kw[f.name] = str(raw)
                continue
            v = float(raw)
            kw[f.name] = None if (f.name == "timestep_hint" and math.isnan(v)) else v
        species = species_cls(**kw)
        # a checkpoint from before per-particle shares has 4 scalars (one skin for all)
        sc = [float(x) for x in d["scalars"]] + [0.0]
        dt, skin, t, inner_skin, share_steps = sc[:5]
        counters = [int(x) for x in d["counters"]]
        if len(counters) < 8 or counters[7] != cls.LAYOUT:
            raise ConfigError("this checkpoint was written by an older granjet (particle rows "
                             "interleaved, layout 1); it cannot be resumed by this version "
                             f"(layout {cls.LAYOUT}): start the run again")
        step_count, next_id, stale, threads, angles, n_free, need_list = counters[:7]
        sim = cls(species, domain=d["box"], periodic=tuple(bool(p) for p in d["periodic"]),
                  gravity=d["gravity"], timestep=dt, skin=skin,
                  threads=None if threads < 0 else threads, inner_skin=inner_skin,
                  angles=bool(angles), share_steps=share_steps)
        rad = np.asarray(d["a_rad"])
        sim.rad = rad
        sim._grid_for(float(rad.max()) if len(rad) else species.radius)   # as when saved
        for k in cls._STATE_ARRAYS:
            if k == "share" and "a_share" not in d:       # written before per-particle shares
                sim.share = np.zeros(len(rad))
                continue
            setattr(sim, k, np.array(d[f"a_{k}"]))
        n = len(sim.ids)
        sim.n_free, sim._need_list = n_free, bool(need_list)
        # the cell grid follows this version's sizing rule, which may differ from the one that
        # wrote the checkpoint: sort the fixed block for it (a no-op when it already is)
        sim._sort_fixed()
        sim._scratch_cap = -1
        sim._alloc_scratch(n)           # keeps the saved row starts and inner counts
        cap = int(d["pair_capacity"])
        for k in ("nbr_j", "hist", "pf", "pdelta", "in_k"):     # back to the saved capacity
            a = getattr(sim, k)
            full = np.zeros((cap,) + a.shape[1:], dtype=a.dtype)
            full[:len(a)] = a
            setattr(sim, k, full)
        sim.in_b = sim.nbr_j[sim.in_k]      # the inner list's partners (not saved: derived)
        sim.in_tmp = np.zeros((cap, 2), dtype=np.int64)
        # the inner list's shares are not saved: refresh it (its timing is not in the trajectory)
        sim.fstate[K.FState.MOVED] = np.inf
        sim._new_j = np.zeros(cap, dtype=np.int64)
        sim._new_hist = np.zeros((cap, 3))
        sim._new_delta = np.zeros(cap)
        sim.step_count, sim._next_id, sim._stale, sim.time = step_count, next_id, bool(stale), t
        return sim

