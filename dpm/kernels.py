"""numba kernels of the DPM solver: arrays and scalars in, arrays out.

Layout (structure of arrays, rows in the solver's current order, which is re-sorted by cell
at every neighbour-list rebuild for memory locality):

  particles  pos, vel, omg, ang, frc, trq, disp (n, 3); rad, mass, invm, invI (n); ids (n)
             invm = invI = 0 marks a fixed particle (infinite mass)
  walls      wall_n (W, 3) unit normals into the particles' side, wall_p (W,) = n . point;
             wht (n, W, 3) tangential springs of particle-wall contacts, wfc (n, W, 3) their
             last force on the particle (zero out of contact)
  pairs      a half Verlet list in CSR form: row a holds its neighbours b > a within
             r_a + r_b + skin (fixed-fixed pairs excluded), or, with per-particle shares
             (CellGrid.share_time > 0), within r_a + r_b + s_a + s_b, s = share (verlet_share
             of each free particle's speed at the rebuild, 0 for a fixed one); hist (cap, 3)
             the tangential spring of the pair as seen by a; pf (cap, 3) the last force on a
             and pdelta (cap,) the overlap, both zero out of contact
  blocks     block_start (m + 1): particle index ranges of m slabs of whole cell columns
             along the slowest cell axis. A pair's b lies in a's block or the next one (or,
             across a periodic seam, block 0 reaches the last block), so colouring blocks
             k mod 3 lets the force loop scatter to both particles of a pair with no two
             threads touching the same particle, in an order fixed by geometry alone: the
             result is race-free and bitwise independent of the number of threads.

  inner      in_k / in_b / in_count / in_start: the slots of the pairs within
             r_a + r_b + s_a + s_b and their partner rows, in CSR of their own (dense: the
             force loop streams them whatever the outer rows' length). s_i (in_skin) is particle i's
             share of the gap, set from its speed at the refresh (inner_share: a fast particle
             gets more room, a slow one less, so slow dense flow lists few pairs that do not
             touch); in_disp its displacement then. The list is refreshed from the outer list
             once any particle has moved its share since, so the force loop visits only pairs
             that can touch

The public kernels take these groups as named tuples (:class:`Particles`, :class:`Walls`,
:class:`NeighbourList`, :class:`CellGrid`, :class:`Scratch`, :class:`ContactLaw`), so two
arrays cannot be swapped by position, and index the state arrays by name:

istate  int64 slots named by :class:`IState`
fstate  float slots named by :class:`FState`
timers  cycle-counter ticks per phase, slots named by :class:`Timer`

Each parallel kernel reads the fields of its tuples into locals before its prange loops:
numba (0.68) silently drops writes made through a named tuple's array field inside a
prange loop (`p.frc[i, 0] = x` has no effect), while writes through a local bound to the same
array work.
"""

from __future__ import annotations

from enum import IntEnum
from typing import NamedTuple

import numpy as np
from llvmlite import ir
from numba import njit, prange, types
from numba.core import cgutils
from numba.extending import intrinsic


class IState(IntEnum):
    """Slots of the integer state array ``istate`` (int64, length :data:`ISTATE_LEN`)."""
    N_PAIRS = 0         # pair slots in use in the outer list
    LIST_ROWS = 1       # rows the outer list covers (the free count when it was built)
    PHASE = 2           # 1: a step is mid-way (kicked and drifted, forces not yet evaluated)
    NEED_REBUILD = 3    # 1: a particle has moved more than half the skin since the last rebuild
    REBUILDS = 4        # outer-list rebuilds so far
    NEEDED_CAP = 5      # pair slots an overflowed rebuild needs
    ROW_CAP = 6         # longest row the per-row scratch holds
    N_BLOCKS = 7        # force blocks (block_start has N_BLOCKS + 1 entries)


ISTATE_LEN = len(IState)


class FState(IntEnum):
    """Slots of the float state array ``fstate``."""
    MOVED = 0           # 0: the inner list is valid; inf: refresh it before the next forces
    INNER_SKIN = 1      # the inner list's largest pair gap, r_a + r_b + inner_skin [m]


class Timer(IntEnum):
    """Slots of ``timers``: cycle-counter ticks per phase."""
    NEIGHBOUR = 0
    FORCE = 1
    INTEGRATE = 2
    SERIAL = 3          # the serial part of the neighbour phase


class Status(IntEnum):
    """What :func:`rebuild` returns (and :func:`advance` leaves the caller to act on)."""
    OK = 0
    OVERFLOW = 1        # the pair arrays are too short: istate[NEEDED_CAP] slots are needed
    ROW_OVERFLOW = 2    # a row is longer than the scratch: istate[ROW_CAP] entries are needed


class Particles(NamedTuple):
    """Per-particle arrays, rows in the solver's order (free rows first, then the fixed block).

    pos [m], vel [m/s], omg [rad/s], ang [rad] (rotation angles), frc [N], trq [N m] (force
    and torque accumulators), disp [m] (displacement since the last rebuild): (n, 3) float64;
    rad [m], mass [kg], invm [1/kg], invI [1/(kg m^2)]: (n,) float64, invm = invI = 0 for a
    fixed particle; ids: (n,) int64 stable ids.
    """
    pos: np.ndarray
    vel: np.ndarray
    omg: np.ndarray
    ang: np.ndarray
    frc: np.ndarray
    trq: np.ndarray
    disp: np.ndarray
    rad: np.ndarray
    mass: np.ndarray
    invm: np.ndarray
    invI: np.ndarray    # noqa: N815 (the solver's name for 1 / I throughout)
    ids: np.ndarray


class Walls(NamedTuple):
    """Planar walls r . normal = offset and their contacts with every particle.

    normal: (W, 3) unit normals into the particles' side; offset: (W,) [m]; spring: (n, W, 3)
    tangential springs [m]; force: (n, W, 3) the last force on the particle [N].
    """
    normal: np.ndarray
    offset: np.ndarray
    spring: np.ndarray
    force: np.ndarray


class NeighbourList(NamedTuple):
    """The half Verlet list (CSR over the free rows) with its contact history, the inner list
    and the force blocks (module docs).

    start: (rows + 1,) int64 row starts; j: (cap,) int64 partner rows; hist: (cap, 3) tangential
    springs [m]; pf: (cap, 3) last force on the row's particle [N]; pdelta: (cap,) overlap [m];
    in_k: (cap,) int64 inner-list slots; in_b: (cap,) int64 their partner rows (j[in_k], so
    the force loop reaches a partner's position with one load, not two dependent ones), row a's
    at in_start[a]..in_start[a + 1]; in_tmp: (cap, 2) int64 their staging in the outer rows;
    in_count: (rows,) int64 inner pairs per row; in_skin: (rows,) each row's share of the
    inner gap [m]; in_disp: (rows, 3) its displacement at the refresh [m]; block_start:
    (n_blocks + 1,) int64 row ranges of the force blocks; share: (n,) each particle's share of
    the skin [m] when the grid's share_time > 0 (0 for a fixed particle; unused otherwise).
    """
    start: np.ndarray
    j: np.ndarray
    hist: np.ndarray
    pf: np.ndarray
    pdelta: np.ndarray
    in_k: np.ndarray
    in_b: np.ndarray
    in_count: np.ndarray
    in_start: np.ndarray
    in_tmp: np.ndarray
    in_skin: np.ndarray
    in_disp: np.ndarray
    block_start: np.ndarray
    share: np.ndarray


class CellGrid(NamedTuple):
    """The cell grid of the pair search and the box.

    box_lo, box_len: (3,) [m]; cell_size: (3,) [m]; ncell, stride: (3,) int64 cells per axis
    and cell-id strides; slow: the axis cut into force blocks; periodic: (3,) bool; skin:
    outer Verlet skin [m]. The fixed block is cell-sorted: fixed_col (columns + 1,) int64 holds
    the row starts of its cell columns (a column: the cells along the fast axis, the one with
    stride 1; column id = cell id // ncell[fast]), relative to its first row, and fixed_fc
    (fixed rows,) int64 each row's cell along the fast axis (ascending within a column).
    share_time [s]: 0 for one skin for all (a rebuild once a particle has moved skin / 2), else
    the time a particle's speed is given room for in its share (verlet_share).
    """
    box_lo: np.ndarray
    box_len: np.ndarray
    cell_size: np.ndarray
    ncell: np.ndarray
    stride: np.ndarray
    slow: int
    periodic: np.ndarray
    skin: float
    fixed_col: np.ndarray
    fixed_fc: np.ndarray
    share_time: float


class Scratch(NamedTuple):
    """Work arrays of a rebuild (contents undefined between calls; sized by the caller).

    cxyz: (cap, 3) int64; cell, order: (cap,) int64; col_start: (columns + 1,) int64 row starts
    of the free rows' cell columns; fcs: (cap,) int64 the sorted rows' cells along the fast
    axis; counts: (cap + 1,) int64; rows_j: (cap * row_cap,) int64; new_j: (pair cap,) int64;
    new_hist: (pair cap, 3); new_delta: (pair cap,); buf3: (cap, 3); buf1: (cap,); bufi: (cap,)
    int64; bufw: (cap, W, 3).
    """
    cxyz: np.ndarray
    cell: np.ndarray
    order: np.ndarray
    col_start: np.ndarray
    fcs: np.ndarray
    counts: np.ndarray
    rows_j: np.ndarray
    new_j: np.ndarray
    new_hist: np.ndarray
    new_delta: np.ndarray
    buf3: np.ndarray
    buf1: np.ndarray
    bufi: np.ndarray
    bufw: np.ndarray


class ContactLaw(NamedTuple):
    """The linear spring-dashpot contact (dpm.species.contact_parameters).

    kn [N/m], kt [N/m]: normal and tangential stiffness; gn, gt: dashpots [kg/s] (or [1/s] when
    mass_weighted: multiplied by the reduced mass); mu: Coulomb friction [1]; to_contact:
    lever arms r - delta/2 (MercuryDPM) rather than r (LAMMPS).
    """
    kn: float
    kt: float
    gn: float
    gt: float
    mu: float
    mass_weighted: bool
    to_contact: bool



# ---------------------------------------------------------------- a cacheable clock in nopython
@intrinsic
def _ticks(typingctx):
    """The CPU's cycle counter (llvm.readcyclecounter); dpm.Simulation converts ticks to
    seconds by calibrating against time.perf_counter around each kernel call."""
    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.IntType(64), [])
        fn = builder.module.declare_intrinsic("llvm.readcyclecounter", fnty=fnty)
        return builder.call(fn, [])
    return types.int64(), codegen


@intrinsic
def _fetch_add(typingctx, counter, index, value):
    """Atomically add ``value`` to ``counter[index]`` (int64) and return the old value: a
    work queue for the parallel loops (numba's CPU target has no atomics of its own)."""
    if not (isinstance(counter, types.Array) and counter.dtype == types.int64):
        return None
    sig = types.int64(counter, types.intp, types.int64)

    def codegen(context, builder, signature, args):
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [args[1]])
        return builder.atomic_rmw("add", ptr, args[2], "monotonic")
    return sig, codegen


@njit(cache=True)
def read_ticks():
    """The cycle counter, for calibrating ticks against wall seconds."""
    return _ticks()


# ---------------------------------------------------------------- small geometry helpers
#: most work items of the open-axis pair scan (each restarts its column windows)
SCAN_CHUNKS = 256

#: inner_share: a particle's share of the inner gap is inner_skin / INNER_FLOOR plus what it
#: covers in INNER_STEPS steps at its speed, at most inner_skin / 2 (so a pair's gap is at most
#: inner_skin, as with one skin for all)
INNER_FLOOR = 16.0
INNER_STEPS = 10.0

#: verlet_share: with per-particle shares, a free particle's share of the skin is
#: skin / SHARE_FLOOR plus what it covers in share_time at its speed, at most skin / 2
SHARE_FLOOR = 8.0


@njit(cache=True, inline="always")
def verlet_share(speed, skin, share_time):
    """A free particle's share s of the Verlet skin [m]: a pair is listed while its gap is below
    s_a + s_b (a fixed partner's s is 0), and the list lasts until some particle has moved its
    own share, so a slow particle gets little room and a fast one up to half the skin."""
    return min(0.5 * skin, skin / SHARE_FLOOR + speed * share_time)


@njit(cache=True, inline="always")
def fast_axis(stride):
    """The cell axis with stride 1 (the last such: an axis of one cell can share it)."""
    fast = 0
    for ax in range(3):
        if stride[ax] == 1:
            fast = ax
    return fast


@njit(cache=True, inline="always")
def _min_image(d, length, periodic):
    # positions on periodic axes are kept in [lo, lo + L), so |d| < L: one shift suffices
    # (a compare instead of a division and a floor in the innermost loops)
    if periodic:
        if d > 0.5 * length:
            return d - length
        if d < -0.5 * length:
            return d + length
    return d


@njit(cache=True, inline="always")
def _cell_coord(x, lo, cs, nc, periodic):
    c = int(np.floor((x - lo) / cs))
    if periodic:
        c = c % nc
    if c < 0:
        c = 0
    elif c >= nc:
        c = nc - 1           # clamping is 1-Lipschitz, so neighbours stay within one cell
    return c


@njit(cache=True, inline="always")
def _neighbour_cells(c, nc, periodic):
    """Distinct cells within one of cell c along one axis: (count, c0, c1, c2)."""
    if periodic and nc < 3:
        return nc, 0, 1, 2
    if periodic:
        return 3, (c - 1) % nc, c, (c + 1) % nc
    lo = c - 1 if c > 0 else c
    hi = c + 1 if c + 1 < nc else c
    return hi - lo + 1, lo, lo + 1, lo + 2


@njit(cache=True, inline="always")
def _pick(k, c0, c1, c2):
    if k == 0:
        return c0
    if k == 1:
        return c1
    return c2


# ---------------------------------------------------------------- neighbour list
@njit(cache=True, parallel=True)
def _assign_cells(nf, pos, box_lo, cell_size, ncell, stride, slow, periodic, cxyz, cell, order,
                  col_start, fcs, block_start, timers):
    """Sort the free particles (rows < nf) by linear cell id (slowest axis has the largest
    stride) and cut them into force blocks.

    A stable two-digit radix sort (the slab along the slow axis, then the rest): O(nf) plus
    the two digit ranges, never a pass over the whole grid, so the grid can be as fine as the
    interaction range. col_start: the sorted rows' starts per cell column (the cells along
    the fast axis, stride 1), fcs: each sorted row's cell along the fast axis. The per-column
    table is ncell[fast] times smaller than a per-cell one (thesis jet: 0.5 MB for 67,000
    columns instead of 94 MB for 5.9 million cells) and needs no clearing pass over the cells.

    Blocks: m = len(block_start) - 1 ranges of whole columns holding about nf / m particles
    each (the flow can fill a small part of the plate), every block at least one column
    wide, so a pair's b lies in a's block or the next one (or across a periodic seam, block
    0 reaches the last). block_start[k] is the first new row of block k."""
    n = nf
    for i in prange(n):
        lin = 0
        for ax in range(3):
            c = _cell_coord(pos[i, ax], box_lo[ax], cell_size[ax], ncell[ax], periodic[ax])
            cxyz[i, ax] = c
            lin += c * stride[ax]
        cell[i] = lin
    t0 = _ticks()                   # the sort is the serial part of a rebuild
    ss = stride[slow]
    ncol = ncell[slow]
    cnt = np.zeros(ss + 1, dtype=np.int64)
    for i in range(n):
        cnt[cell[i] % ss + 1] += 1
    for d in range(ss):
        cnt[d + 1] += cnt[d]
    tmp = np.empty(n, dtype=np.int64)
    for i in range(n):
        d = cell[i] % ss
        tmp[cnt[d]] = i
        cnt[d] += 1
    cnt2 = np.zeros(ncol + 1, dtype=np.int64)
    for i in range(n):
        cnt2[cell[i] // ss + 1] += 1
    for d in range(ncol):
        cnt2[d + 1] += cnt2[d]
    for q in range(n):
        i = tmp[q]
        d = cell[i] // ss
        order[cnt2[d]] = i
        cnt2[d] += 1
    nfast = ncell[fast_axis(stride)]
    ncolumns = col_start.shape[0] - 1
    for c in range(ncolumns + 1):
        col_start[c] = 0
    for q in range(n):
        c = cell[order[q]]
        fcs[q] = c % nfast
        col_start[c // nfast + 1] += 1
    for c in range(ncolumns):
        col_start[c + 1] += col_start[c]
    # count-balanced blocks of whole columns: targets, then at least one column each
    m = block_start.shape[0] - 1
    bcol = np.empty(m + 1, dtype=np.int64)
    bcol[0] = 0
    bcol[m] = ncol
    for k in range(1, m):
        bcol[k] = cell[order[(k * n) // m]] // ss if n > 0 else 0
    for k in range(1, m):
        bcol[k] = max(bcol[k], bcol[k - 1] + 1)
    for k in range(m - 1, 0, -1):
        bcol[k] = min(bcol[k], bcol[k + 1] - 1)
    q = 0
    for k in range(m + 1):
        while q < n and cell[order[q]] // ss < bcol[k]:
            q += 1
        block_start[k] = q
    block_start[m] = n
    timers[Timer.SERIAL] += _ticks() - t0


@njit(cache=True)
def sort_block(pos, box_lo, cell_size, ncell, stride, periodic, order, cell_start):
    """Stable counting sort of a block of particles (the fixed ones) by linear cell id:
    order[i] is the block row that goes to place i, cell_start (ncells + 1) the start of
    each cell in the sorted block."""
    m = pos.shape[0]
    cell = np.empty(m, dtype=np.int64)
    for i in range(m):
        lin = 0
        for ax in range(3):
            lin += _cell_coord(pos[i, ax], box_lo[ax], cell_size[ax], ncell[ax],
                               periodic[ax]) * stride[ax]
        cell[i] = lin
    cell_start[:] = 0
    for i in range(m):
        cell_start[cell[i] + 1] += 1
    for c in range(cell_start.shape[0] - 1):
        cell_start[c + 1] += cell_start[c]
    cursor = cell_start[:-1].copy()
    for i in range(m):
        order[cursor[cell[i]]] = i
        cursor[cell[i]] += 1


@njit(cache=True)
def fast_cells(pos, box_lo, cell_size, ncell, stride, periodic, out):
    """out[i]: the cell of pos[i] along the fast axis (the one with stride 1)."""
    fast = fast_axis(stride)
    for i in range(pos.shape[0]):
        out[i] = _cell_coord(pos[i, fast], box_lo[fast], cell_size[fast], ncell[fast],
                             periodic[fast])


@njit(cache=True, inline="always")
def _first_at_least(fc, s, e, v):
    """The first row q in [s, e) with fc[q] >= v (fc ascending over [s, e)), else e."""
    if e - s <= 8:                  # most columns hold a few particles: a linear scan
        while s < e and fc[s] < v:
            s += 1
        return s
    while s < e:
        m = (s + e) // 2
        if fc[m] < v:
            s = m + 1
        else:
            e = m
    return s


@njit(cache=True, inline="always")
def _window(fc, s, e, lo, hi):
    """The rows [b0, b1) of [s, e) with lo <= fc <= hi (fc ascending over [s, e))."""
    b0 = _first_at_least(fc, s, e, lo)
    return b0, _first_at_least(fc, b0, e, hi + 1)


@njit(cache=True, inline="always")
def _slide(fc, b0, b1, e, lo, hi):
    """_window(fc, b0, e, lo, hi) for bounds lo, hi no lower than those that gave [b0, b1):
    both ends only move forward."""
    while b0 < e and fc[b0] < lo:
        b0 += 1
    b1 = max(b0, b1)
    while b1 < e and fc[b1] <= hi:
        b1 += 1
    return b0, b1


@njit(cache=True, inline="always")
def _scan_range(b0, b1, k, base, rowcap, rows_j, xa, ya, za, ra_skin, pos, rad, share, shared,
                lx, ly, lz, px, py, pz):
    """Append the particles b0 <= b < b1 within reach of a (ra_skin + r_b, plus b's share if
    shared) to a's row; returns the count."""
    for b in range(b0, b1):
        dx = _min_image(xa - pos[b, 0], lx, px)
        dy = _min_image(ya - pos[b, 1], ly, py)
        dz = _min_image(za - pos[b, 2], lz, pz)
        rc = ra_skin + rad[b] + share[b] if shared else ra_skin + rad[b]
        if dx * dx + dy * dy + dz * dz < rc * rc:
            if k < rowcap:
                rows_j[base + k] = b
            k += 1
    return k


@njit(cache=True, parallel=True)
def _scan_pairs(nf, pos, rad, order, cxyz, col_start, fcs, fixed_col, fixed_fc, box_len, ncell,
                stride, periodic, skin, share, shared, rowcap, rows_j, counts):
    """Neighbours of every free particle a within r_a + r_b + skin when the fast cell axis is
    periodic (an open one: _scan_pairs_open): the free b > a, then every fixed b (rows >= nf;
    fixed particles have no rows of their own, so no fixed-fixed pair is ever looked at). The
    free arrays are already in the new (cell-sorted) order, so a cell column's particles are
    contiguous and ascending in their fast-axis cell (col_start, fcs); cxyz is still indexed
    by the old numbering (new a is old order[a]). In each of the 9 neighbour columns the rows
    of each of the (up to 3, wrapping) neighbour cells along the fast axis are found. Free b:
    columns and cells with a smaller id hold only smaller indices, so every range starts after
    a. Fixed b: the static fixed block, cell-sorted with its own column starts and fast-axis
    cells (fixed_col, fixed_fc, relative to nf). Reach: r_a + r_b + skin, or r_a + r_b + s_a + s_b
    with the shares (s_b = 0 for a fixed b) if shared. Writes at most rowcap per row; counts
    holds the true count."""
    n = nf
    fast = fast_axis(stride)
    ax1 = (fast + 1) % 3
    ax2 = (fast + 2) % 3
    nfast = ncell[fast]
    cs1 = stride[ax1] // nfast          # column-id strides
    cs2 = stride[ax2] // nfast
    lx, ly, lz = box_len[0], box_len[1], box_len[2]
    px, py, pz = periodic[0], periodic[1], periodic[2]
    for a in prange(n):
        oa = order[a]
        k = 0
        base = a * rowcap
        xa, ya, za = pos[a, 0], pos[a, 1], pos[a, 2]
        ra_skin = rad[a] + share[a] if shared else rad[a] + skin
        m1, u0, u1, u2 = _neighbour_cells(cxyz[oa, ax1], ncell[ax1], periodic[ax1])
        m2, w0, w1, w2 = _neighbour_cells(cxyz[oa, ax2], ncell[ax2], periodic[ax2])
        mq, q0, q1, q2 = _neighbour_cells(cxyz[oa, fast], nfast, True)
        for i1 in range(m1):
            c1 = _pick(i1, u0, u1, u2) * cs1
            for i2 in range(m2):
                col = c1 + _pick(i2, w0, w1, w2) * cs2
                s0, e0 = col_start[col], col_start[col + 1]
                if e0 > a + 1:
                    for i3 in range(mq):
                        c = _pick(i3, q0, q1, q2)
                        b0, b1 = _window(fcs, max(s0, a + 1), e0, c, c)
                        k = _scan_range(b0, b1, k, base, rowcap, rows_j, xa, ya, za, ra_skin,
                                        pos, rad, share, shared, lx, ly, lz, px, py, pz)
                s0, e0 = fixed_col[col], fixed_col[col + 1]
                if e0 > s0:
                    for i3 in range(mq):
                        c = _pick(i3, q0, q1, q2)
                        b0, b1 = _window(fixed_fc, s0, e0, c, c)
                        k = _scan_range(nf + b0, nf + b1, k, base, rowcap, rows_j, xa, ya, za,
                                        ra_skin, pos, rad, share, False, lx, ly, lz, px, py, pz)
        counts[a] = k


@njit(cache=True, parallel=True)
def _scan_pairs_open(nf, pos, rad, order, cxyz, col_start, fcs, fixed_col, fixed_fc, box_len,
                     ncell, stride, periodic, skin, share, shared, rowcap, rows_j, counts,
                     nchunks):
    """The pair scan of _scan_pairs for an open (non-periodic) fast axis, where a particle's
    three neighbour cells along it are one range of its column, with the column searches
    shared: the particles of one cell column come in a run of rows,
    ascending in their fast-axis cell, and so do the windows (cells c - 1 .. c + 1) they need
    in each of their 9 neighbour columns. The windows are searched for the first particle of
    a run and slid forward for the others. nchunks contiguous chunks of rows (each starts a
    run afresh) are the parallel work items."""
    n = nf
    fast = fast_axis(stride)
    ax1 = (fast + 1) % 3
    ax2 = (fast + 2) % 3
    nfast = ncell[fast]
    cs1 = stride[ax1] // nfast
    cs2 = stride[ax2] // nfast
    lx, ly, lz = box_len[0], box_len[1], box_len[2]
    px, py, pz = periodic[0], periodic[1], periodic[2]
    for t in prange(nchunks):
        r0 = (t * n) // nchunks
        r1 = ((t + 1) * n) // nchunks
        cols = np.empty(9, dtype=np.int64)
        flo = np.empty(9, dtype=np.int64)       # free window [flo, fhi) per column
        fhi = np.empty(9, dtype=np.int64)
        xlo = np.empty(9, dtype=np.int64)       # fixed window, relative to nf
        xhi = np.empty(9, dtype=np.int64)
        nst = 0
        cur = -1
        for a in range(r0, r1):
            oa = order[a]
            c1a = cxyz[oa, ax1]
            c2a = cxyz[oa, ax2]
            cf = fcs[a]
            lo = max(cf - 1, 0)
            hi = min(cf + 1, nfast - 1)
            col_a = c1a * cs1 + c2a * cs2
            if col_a != cur:
                cur = col_a
                m1, u0, u1, u2 = _neighbour_cells(c1a, ncell[ax1], periodic[ax1])
                m2, w0, w1, w2 = _neighbour_cells(c2a, ncell[ax2], periodic[ax2])
                nst = 0
                for i1 in range(m1):
                    c1 = _pick(i1, u0, u1, u2) * cs1
                    for i2 in range(m2):
                        col = c1 + _pick(i2, w0, w1, w2) * cs2
                        cols[nst] = col
                        flo[nst], fhi[nst] = _window(fcs, col_start[col], col_start[col + 1],
                                                     lo, hi)
                        xlo[nst], xhi[nst] = _window(fixed_fc, fixed_col[col],
                                                     fixed_col[col + 1], lo, hi)
                        nst += 1
            else:
                for j in range(nst):
                    col = cols[j]
                    flo[j], fhi[j] = _slide(fcs, flo[j], fhi[j], col_start[col + 1], lo, hi)
                    xlo[j], xhi[j] = _slide(fixed_fc, xlo[j], xhi[j], fixed_col[col + 1], lo,
                                            hi)
            k = 0
            base = a * rowcap
            xa, ya, za = pos[a, 0], pos[a, 1], pos[a, 2]
            ra_skin = rad[a] + share[a] if shared else rad[a] + skin
            for j in range(nst):
                k = _scan_range(max(flo[j], a + 1), fhi[j], k, base, rowcap, rows_j, xa, ya, za,
                                ra_skin, pos, rad, share, shared, lx, ly, lz, px, py, pz)
            for j in range(nst):
                k = _scan_range(nf + xlo[j], nf + xhi[j], k, base, rowcap, rows_j, xa, ya, za,
                                ra_skin, pos, rad, share, False, lx, ly, lz, px, py, pz)
            counts[a] = k


@njit(cache=True, parallel=True)
def _compact_pairs(nf, order, inv, rowcap, rows_j, new_start, new_j, new_hist, new_delta,
                   old_start, old_j, old_hist, old_delta, list_rows):
    """Rows into CSR (sorted by b within a row), then the contact history of the old list
    (old numbering) carried to the new slots: only the pairs in contact are looked up (a
    fraction of the list; looking up every new pair in the old rows was a cache miss each).
    A free pair lives in row min(a, b), its spring as seen by that row's particle (sign
    flipped when the roles swap); a pair with a fixed b (b >= nf, never renumbered by a
    rebuild) lives in a's row. The overlap is carried too, so a contact that ends right
    after the rebuild still has its spring cleared. inv: scratch for the inverse order."""
    n = nf
    for a in prange(n):
        s = new_start[a]
        m = new_start[a + 1] - s
        base = a * rowcap
        for q in range(m):              # insertion sort: rows are short
            v = rows_j[base + q]
            r = q - 1
            while r >= 0 and new_j[s + r] > v:
                new_j[s + r + 1] = new_j[s + r]
                r -= 1
            new_j[s + r + 1] = v
        for k in range(s, s + m):
            new_hist[k, 0] = 0.0
            new_hist[k, 1] = 0.0
            new_hist[k, 2] = 0.0
            new_delta[k] = 0.0
    for a in prange(n):
        inv[order[a]] = a
    # every old pair maps to one new slot: the parallel writes never collide
    for o in prange(list_rows):
        na = inv[o]
        for p in range(old_start[o], old_start[o + 1]):
            d = old_delta[p]
            if d == 0.0 and old_hist[p, 0] == 0.0 and old_hist[p, 1] == 0.0 \
                    and old_hist[p, 2] == 0.0:
                continue
            ob = old_j[p]
            nb = inv[ob] if ob < nf else ob
            if nb < na:
                row, other, sgn = nb, na, -1.0
            else:
                row, other, sgn = na, nb, 1.0
            for k in range(new_start[row], new_start[row + 1]):
                if new_j[k] == other:
                    new_hist[k, 0] = sgn * old_hist[p, 0]
                    new_hist[k, 1] = sgn * old_hist[p, 1]
                    new_hist[k, 2] = sgn * old_hist[p, 2]
                    new_delta[k] = d
                    break


@njit(cache=True, parallel=True)
def _permute2(a, order, buf):
    """a[i, :] <- a[order[i], :] for a 2-D array, through buf (explicit loops: a row slice
    assignment costs several times more)."""
    n = order.shape[0]
    w = a.shape[1]
    for i in prange(n):
        j = order[i]
        for c in range(w):
            buf[i, c] = a[j, c]
    for i in prange(n):
        for c in range(w):
            a[i, c] = buf[i, c]


@njit(cache=True, parallel=True)
def _permute(a, order, buf):
    """a[i] <- a[order[i]] for a 1-D array, through buf."""
    n = order.shape[0]
    for i in prange(n):
        buf[i] = a[order[i]]
    for i in prange(n):
        a[i] = buf[i]


@njit(cache=True)
def _permute_particles(order, pos, vel, omg, ang, rad, mass, invm, invI, ids, wht, wfc, buf3, buf1,
                       bufi, bufw):
    """The free block's per-particle state arrays (rows < len(order)) into the order
    new[i] = old[order[i]]. Forces are left: a force evaluation always follows."""
    for arr in (pos, vel, omg, ang):
        _permute2(arr, order, buf3)
    for arr in (rad, mass, invm, invI):
        _permute(arr, order, buf1)
    _permute(ids, order, bufi)
    nw3 = wht.shape[1] * 3
    if nw3 > 0:
        n = wht.shape[0]
        bw = bufw.reshape(bufw.shape[0], nw3)
        _permute2(wht.reshape(n, nw3), order, bw)
        _permute2(wfc.reshape(n, nw3), order, bw)


@njit(cache=True, parallel=True)
def rebuild(nf, parts, walls, nl, grid, scratch, istate, timers):
    """Re-sort the free particles (rows < nf) by cell and rebuild the Verlet list of their
    rows, carrying contact history. The fixed block (rows >= nf) is static and already
    cell-sorted (grid.fixed_col): nothing of it is moved, sorted or scanned from its side.

    Returns Status.OK, or Status.OVERFLOW / Status.ROW_OVERFLOW (istate[IState.NEEDED_CAP] /
    istate[IState.ROW_CAP] say what is needed) with the particles back in their old order and
    the old list untouched, so the caller can grow and call again.
    """
    pos, vel, omg, ang, disp = parts.pos, parts.vel, parts.omg, parts.ang, parts.disp
    rad, mass, invm, invI, ids = parts.rad, parts.mass, parts.invm, parts.invI, parts.ids
    wht, wfc = walls.spring, walls.force
    nbr_start, nbr_j, hist, pf, pdelta = nl.start, nl.j, nl.hist, nl.pf, nl.pdelta
    block_start = nl.block_start
    box_lo, box_len, cell_size, ncell = grid.box_lo, grid.box_len, grid.cell_size, grid.ncell
    stride, slow, periodic, skin = grid.stride, grid.slow, grid.periodic, grid.skin
    fixed_col, fixed_fc = grid.fixed_col, grid.fixed_fc
    cxyz, cell, order = scratch.cxyz, scratch.cell, scratch.order
    col_start, fcs = scratch.col_start, scratch.fcs
    counts, rows_j, new_j = scratch.counts, scratch.rows_j, scratch.new_j
    new_hist, new_delta = scratch.new_hist, scratch.new_delta
    buf3, buf1, bufi, bufw = scratch.buf3, scratch.buf1, scratch.bufi, scratch.bufw
    n = nf
    rowcap = istate[IState.ROW_CAP]
    new_blocks = np.empty(block_start.shape[0], dtype=np.int64)
    _assign_cells(nf, pos, box_lo, cell_size, ncell, stride, slow, periodic, cxyz, cell, order,
                  col_start, fcs, new_blocks, timers)
    _permute_particles(order[:nf], pos, vel, omg, ang, rad, mass, invm, invI, ids, wht, wfc, buf3,
                       buf1, bufi, bufw)
    share, share_time = nl.share, grid.share_time
    shared = share_time > 0.0
    if shared:
        # each particle's share from its speed now (fixed rows keep their 0); after an
        # overflow the caller rebuilds again before the list is used, so none is kept
        for i in prange(n):
            sp = np.sqrt(vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2)
            share[i] = verlet_share(sp, skin, share_time)
    fast = fast_axis(stride)
    if periodic[fast]:
        _scan_pairs(nf, pos, rad, order, cxyz, col_start, fcs, fixed_col, fixed_fc, box_len,
                    ncell, stride, periodic, skin, share, shared, rowcap, rows_j, counts)
    else:
        _scan_pairs_open(nf, pos, rad, order, cxyz, col_start, fcs, fixed_col, fixed_fc,
                         box_len, ncell, stride, periodic, skin, share, shared, rowcap, rows_j,
                         counts, min(max(n // 512, 1), SCAN_CHUNKS))
    t0 = _ticks()
    total = 0
    longest = 0
    for a in range(n):
        total += counts[a]
        longest = max(longest, counts[a])
    status = Status.OK
    if longest > rowcap:
        istate[IState.ROW_CAP] = longest
        status = Status.ROW_OVERFLOW
    elif total > nbr_j.shape[0]:
        istate[IState.NEEDED_CAP] = total
        status = Status.OVERFLOW
    if status != Status.OK:
        # put the particles back in the old order: the old list still refers to it
        for a in range(n):
            counts[order[a]] = a
        _permute_particles(counts[:n], pos, vel, omg, ang, rad, mass, invm, invI, ids, wht, wfc,
                           buf3, buf1, bufi, bufw)
        return status
    # counts -> row starts, in place (counts has n + 1 entries)
    acc = 0
    for a in range(n):
        c = counts[a]
        counts[a] = acc
        acc += c
    counts[n] = acc
    timers[Timer.SERIAL] += _ticks() - t0
    _compact_pairs(nf, order, bufi, rowcap, rows_j, counts, new_j, new_hist, new_delta, nbr_start,
                   nbr_j, hist, pdelta, istate[IState.LIST_ROWS])
    for a in range(n + 1):
        nbr_start[a] = counts[a]
    for k in prange(total):
        nbr_j[k] = new_j[k]
        hist[k, 0] = new_hist[k, 0]
        hist[k, 1] = new_hist[k, 1]
        hist[k, 2] = new_hist[k, 2]
        pdelta[k] = new_delta[k]
        pf[k, 0] = 0.0
        pf[k, 1] = 0.0
        pf[k, 2] = 0.0
    for i in prange(n):
        disp[i, 0] = 0.0
        disp[i, 1] = 0.0
        disp[i, 2] = 0.0
    block_start[:] = new_blocks
    istate[IState.N_PAIRS] = total
    istate[IState.LIST_ROWS] = n
    istate[IState.NEED_REBUILD] = 0
    istate[IState.REBUILDS] += 1
    return Status.OK


@njit(cache=True, parallel=True)
def shift_fixed_refs(j, npairs, nf, kf):
    """Pair partners that are fixed rows (>= nf) move up by kf: kf free rows were inserted
    before the fixed block (one pass, in place)."""
    for k in prange(npairs):
        if j[k] >= nf:
            j[k] += kf


@njit(cache=True)
def compact_rows(keep, a, first):
    """Move the kept rows (keep[i] true) of the 2-d array a to its front, in order, in place;
    returns their count. first: the first row not kept (the rows before it stay where they
    are: the jet removes at the plate's end, the last free rows, so only those after them
    and the fixed block move). In place, not a fresh array: on a busy machine the page faults
    of new arrays cost more than the copy."""
    m = first
    for i in range(first, a.shape[0]):
        if keep[i]:
            if m != i:
                for c in range(a.shape[1]):
                    a[m, c] = a[i, c]
            m += 1
    return m


@njit(cache=True, parallel=True)
def remove_pairs(keep, new_index, rows, start, nbr_j, hist, pdelta, pf):
    """Drop from the pair list every pair with a removed particle (keep[i] false), in place:
    the kept pairs keep their order and history, their partners are renumbered by new_index
    (the kept particle's new row) and their last force is cleared (the caller refreshes it).
    rows: the list's rows before the removal. Returns (kept rows, kept pairs); start is
    rewritten for the kept rows and padded with the pair count up to its end.

    The rows before the first one that loses a pair (or is removed) keep every slot where it
    is: they are only renumbered, in parallel; the compaction starts there (a jet removes
    rows at the plate's end, the last ones in cell order)."""
    hit = np.zeros(rows, dtype=np.bool_)
    for a in prange(rows):
        if not keep[a]:
            hit[a] = True
        else:
            for k in range(start[a], start[a + 1]):
                if not keep[nbr_j[k]]:
                    hit[a] = True
                    break
    r0 = rows
    for a in range(rows):
        if hit[a]:
            r0 = a
            break
    for k in prange(start[r0]):
        nbr_j[k] = new_index[nbr_j[k]]
        for c in range(3):
            pf[k, c] = 0.0
    m = start[r0]
    r = r0
    for a in range(r0, rows):
        s0, s1 = start[a], start[a + 1]      # read before row r <= a is rewritten
        if not keep[a]:
            continue
        start[r] = m
        for k in range(s0, s1):
            b = nbr_j[k]
            if keep[b]:
                nbr_j[m] = new_index[b]
                for c in range(3):
                    hist[m, c] = hist[k, c]
                    pf[m, c] = 0.0
                pdelta[m] = pdelta[k]
                m += 1
        r += 1
    for i in range(r, start.shape[0]):
        start[i] = m
    return r, m


@njit(cache=True)
def insert_pairs(lo, hi, pos, vel, disp, share, rad, skin, share_time, reach, box_len, periodic,
                 nbr_start, nbr_j, hist, pf, pdelta, npairs):
    """The Verlet-list rows of free particles just appended as rows lo..hi-1 (the list of the
    rows before them valid): every particle within r_a + r_b + skin of a new one, found
    among those within reach of the new ones' bounding box (one pass over all rows: far less
    than a rebuild), appended to the list's end, history zero. A new-new pair is kept once, in the
    lower row. Valid until the next rebuild: a new particle starts with no displacement and
    an old one has at most skin / 2 left, so a pair left out cannot close its skin first.
    reach: the grid's interaction range 2 r_max + skin [m], the bounding box's margin.
    With per-particle shares (share_time > 0) the new particles get their shares (verlet_share)
    and a pair is listed within r_a + r_b + s_a + s_b + |d_b|, d_b the old particle's
    displacement since the rebuild: b may move s_b + |d_b| from where it is before its share
    is spent, the new a s_a (the margin then 2 r_max + 1.5 skin).
    Returns the new pair count, or -1 when nbr_j is too short (nothing is then in use)."""
    n = pos.shape[0]
    lx, ly, lz = box_len[0], box_len[1], box_len[2]
    px, py, pz = periodic[0], periodic[1], periodic[2]
    cap = nbr_j.shape[0]
    # candidates: the particles within reach of the new ones' bounding box (one cheap pass;
    # the new particles of an event lie close together, e.g. in a funnel's fill region)
    lo_c = np.empty(3)
    hi_c = np.empty(3)
    for c in range(3):
        lo_c[c] = np.inf
        hi_c[c] = -np.inf
    for a in range(lo, hi):
        for c in range(3):
            lo_c[c] = min(lo_c[c], pos[a, c])
            hi_c[c] = max(hi_c[c], pos[a, c])
    shared = share_time > 0.0
    if shared:
        for a in range(lo, hi):
            sp = np.sqrt(vel[a, 0] ** 2 + vel[a, 1] ** 2 + vel[a, 2] ** 2)
            share[a] = verlet_share(sp, skin, share_time)
    mid = 0.5 * (lo_c + hi_c)
    margin = reach + 0.5 * skin if shared else reach     # bounds every pair's rc below
    half = 0.5 * (hi_c - lo_c) + margin
    cand = np.empty(n, dtype=np.int64)
    u = np.empty((n, 3))           # a candidate's min-image offset from mid (its grid place)
    nc = 0
    for b in range(n):
        ux = _min_image(pos[b, 0] - mid[0], lx, px)
        uy = _min_image(pos[b, 1] - mid[1], ly, py)
        uz = _min_image(pos[b, 2] - mid[2], lz, pz)
        if abs(ux) <= half[0] and abs(uy) <= half[1] and abs(uz) <= half[2]:
            cand[nc] = b
            u[nc, 0] = ux
            u[nc, 1] = uy
            u[nc, 2] = uz
            nc += 1
    # the candidates in cells of side >= margin over the box (the kinetic case's funnel holds
    # ~10^5 of them: a test of each against every new particle took 16 ms an event, the
    # cells 1.5 ms). One cell along a periodic axis the box nearly spans, where offsets from mid
    # need not be a pair's min image; elsewhere a pair closer than margin is in neighbouring
    # cells. Each row is then sorted: its pairs in row order, as a scan of the candidates
    # gives them (the force sums' order, so the trajectory, unchanged).
    ncell = np.empty(3, dtype=np.int64)
    side = np.empty(3)
    for c in range(3):
        span = 2.0 * half[c]
        wraps = periodic[c] and span + 2.0 * margin >= box_len[c]
        ncell[c] = 1 if wraps else max(1, int(span / margin))
    while ncell[0] * ncell[1] * ncell[2] > 2 * nc + 64:
        for c in range(3):
            ncell[c] = max(1, ncell[c] // 2)
    for c in range(3):
        side[c] = 2.0 * half[c] / ncell[c]
    nxyz = ncell[0] * ncell[1] * ncell[2]
    cstart = np.zeros(nxyz + 1, dtype=np.int64)
    ccell = np.empty(nc, dtype=np.int64)
    for q in range(nc):
        ix = _cell_coord(u[q, 0], -half[0], side[0], ncell[0], False)
        iy = _cell_coord(u[q, 1], -half[1], side[1], ncell[1], False)
        iz = _cell_coord(u[q, 2], -half[2], side[2], ncell[2], False)
        ccell[q] = (ix * ncell[1] + iy) * ncell[2] + iz
        cstart[ccell[q] + 1] += 1
    for k in range(nxyz):
        cstart[k + 1] += cstart[k]
    fill = cstart[:-1].copy()
    items = np.empty(nc, dtype=np.int64)
    for q in range(nc):
        items[fill[ccell[q]]] = cand[q]
        fill[ccell[q]] += 1
    m = npairs
    for a in range(lo, hi):
        nbr_start[a] = m
        xa, ya, za = pos[a, 0], pos[a, 1], pos[a, 2]
        ra = rad[a] + share[a] if shared else rad[a] + skin
        cx = _cell_coord(_min_image(xa - mid[0], lx, px), -half[0], side[0], ncell[0], False)
        cy = _cell_coord(_min_image(ya - mid[1], ly, py), -half[1], side[1], ncell[1], False)
        cz = _cell_coord(_min_image(za - mid[2], lz, pz), -half[2], side[2], ncell[2], False)
        for ix in range(max(cx - 1, 0), min(cx + 2, ncell[0])):
            for iy in range(max(cy - 1, 0), min(cy + 2, ncell[1])):
                for iz in range(max(cz - 1, 0), min(cz + 2, ncell[2])):
                    k = (ix * ncell[1] + iy) * ncell[2] + iz
                    for q in range(cstart[k], cstart[k + 1]):
                        b = items[q]
                        if b == a or (lo <= b < a):
                            continue
                        dx = _min_image(xa - pos[b, 0], lx, px)
                        dy = _min_image(ya - pos[b, 1], ly, py)
                        dz = _min_image(za - pos[b, 2], lz, pz)
                        if shared:
                            rc = ra + rad[b] + share[b] + np.sqrt(
                                disp[b, 0] ** 2 + disp[b, 1] ** 2 + disp[b, 2] ** 2)
                        else:
                            rc = ra + rad[b]
                        if dx * dx + dy * dy + dz * dz < rc * rc:
                            if m >= cap:
                                return -1
                            nbr_j[m] = b
                            m += 1
        # the row in row order (insertion sort: a new particle has a few partners)
        for p in range(nbr_start[a] + 1, m):
            b = nbr_j[p]
            q = p - 1
            while q >= nbr_start[a] and nbr_j[q] > b:
                nbr_j[q + 1] = nbr_j[q]
                q -= 1
            nbr_j[q + 1] = b
        for p in range(nbr_start[a], m):
            for c in range(3):
                hist[p, c] = 0.0
                pf[p, c] = 0.0
            pdelta[p] = 0.0
    nbr_start[hi] = m
    return m


# ---------------------------------------------------------------- forces
@njit(cache=True, inline="always")
def _contact(dx, dy, dz, rsum, ra, rb, va, vb, wa, wb, meff, h, kn, kt, gn, gt, mu,
             mass_weighted, dt, update, to_contact):
    """One contact: linear spring-dashpot normal force (2.7), tangential spring with history
    (2.21-2.23), stretched by v_t dt, projected into the current tangent plane (the contact
    rotates) and capped by Coulomb (2.24).

    (dx, dy, dz) = x_a - x_b; va, wa (vb, wb) velocity and angular velocity of a (b). Lever
    arms la, lb (centre -> contact): r - delta/2 (the thesis's branch vector) if to_contact,
    else the radii (LAMMPS gran/hooke/history). Returns the force on a, -(n x f), la, lb and
    the overlap; the new spring is written into h.
    """
    r = np.sqrt(dx * dx + dy * dy + dz * dz)
    nx, ny, nz = dx / r, dy / r, dz / r
    delta = rsum - r
    gnn = gn * meff if mass_weighted else gn
    gtt = gt * meff if mass_weighted else gt
    vrx = va[0] - vb[0]
    vry = va[1] - vb[1]
    vrz = va[2] - vb[2]
    vn = vrx * nx + vry * ny + vrz * nz
    la = ra - 0.5 * delta if to_contact else ra
    lb = rb - 0.5 * delta if to_contact else rb
    wx = la * wa[0] + lb * wb[0]
    wy = la * wa[1] + lb * wb[1]
    wz = la * wa[2] + lb * wb[2]
    vtx = vrx - (wy * nz - wz * ny) - vn * nx
    vty = vry - (wz * nx - wx * nz) - vn * ny
    vtz = vrz - (wx * ny - wy * nx) - vn * nz
    fn = kn * delta - gnn * vn
    hx, hy, hz = h[0], h[1], h[2]
    if update:
        hx += vtx * dt
        hy += vty * dt
        hz += vtz * dt
    stretched = hx != 0.0 or hy != 0.0 or hz != 0.0
    hn = hx * nx + hy * ny + hz * nz
    hx -= hn * nx
    hy -= hn * ny
    hz -= hn * nz
    ftx = -kt * hx - gtt * vtx
    fty = -kt * hy - gtt * vty
    ftz = -kt * hz - gtt * vtz
    ft2 = ftx * ftx + fty * fty + ftz * ftz
    fmax = mu * abs(fn)
    if ft2 > fmax * fmax and not stretched:
        # a contact with no spring yet, evaluated with no time passing (a refresh, the start
        # of a run): no tangential force rather than a capped dashpot, as LAMMPS's
        # gran/hooke/history does (its shrmag == 0 branch), so both codes start alike
        ftx = 0.0
        fty = 0.0
        ftz = 0.0
    elif ft2 > fmax * fmax:
        s = fmax / np.sqrt(ft2)
        ftx *= s
        fty *= s
        ftz *= s
        if kt > 0.0:        # slip: the spring holds what the Coulomb force allows
            hx = -(ftx + gtt * vtx) / kt
            hy = -(fty + gtt * vty) / kt
            hz = -(ftz + gtt * vtz) / kt
    h[0] = hx
    h[1] = hy
    h[2] = hz
    fx = fn * nx + ftx
    fy = fn * ny + fty
    fz = fn * nz + ftz
    cx = -(ny * ftz - nz * fty)
    cy = -(nz * ftx - nx * ftz)
    cz = -(nx * fty - ny * ftx)
    return fx, fy, fz, cx, cy, cz, la, lb, delta


@njit(cache=True, inline="always")
def _end_contact(k, hist, pf, pdelta):
    for c in range(3):
        hist[k, c] = 0.0
        pf[k, c] = 0.0
    pdelta[k] = 0.0


@njit(cache=True, inline="always")
def inner_share(speed, inner_skin, dt):
    """A particle's share s of the inner gap [m]: a pair is listed while its gap is below
    s_a + s_b, and the list lasts until some particle has moved its share."""
    return min(0.5 * inner_skin, inner_skin / INNER_FLOOR + speed * (INNER_STEPS * dt))


@njit(cache=True, parallel=True)
def inner_rebuild(nf, parts, nl, grid, inner_skin, dt):
    """The inner list: the slots of the (outer) Verlet list whose pair is within
    r_a + r_b + s_a + s_b (s = inner_share of each free particle's speed, 0 for a fixed one),
    found row by row into the start of each outer row (in_tmp), then packed densely (in_k, in_b
    from in_start), in the same order. Only these can touch before some particle has
    moved its share, when kick_drift flags the next refresh (pairs outside the outer list are
    the outer list's business). A pair dropped while it still held a contact has its history
    cleared, so no contact outlives its separation. Rows: the free particles (< nf)."""
    pos, vel, rad, disp = parts.pos, parts.vel, parts.rad, parts.disp
    nbr_start, nbr_j, hist, pf, pdelta = nl.start, nl.j, nl.hist, nl.pf, nl.pdelta
    in_k, in_b, in_count, in_start, in_tmp = nl.in_k, nl.in_b, nl.in_count, nl.in_start, nl.in_tmp
    in_skin, in_disp = nl.in_skin, nl.in_disp
    box_len, periodic = grid.box_len, grid.periodic
    n = nf
    lx, ly, lz = box_len[0], box_len[1], box_len[2]
    px, py, pz = periodic[0], periodic[1], periodic[2]
    for a in prange(n):
        sp = np.sqrt(vel[a, 0] ** 2 + vel[a, 1] ** 2 + vel[a, 2] ** 2)
        in_skin[a] = inner_share(sp, inner_skin, dt)
        for c in range(3):
            in_disp[a, c] = disp[a, c]
    for a in prange(n):
        xa, ya, za = pos[a, 0], pos[a, 1], pos[a, 2]
        ra = rad[a] + in_skin[a]
        m = 0
        s0 = nbr_start[a]
        for k in range(s0, nbr_start[a + 1]):
            b = nbr_j[k]
            dx = _min_image(xa - pos[b, 0], lx, px)
            dy = _min_image(ya - pos[b, 1], ly, py)
            dz = _min_image(za - pos[b, 2], lz, pz)
            rc = ra + rad[b] + (in_skin[b] if b < n else 0.0)   # a fixed b never moves
            if dx * dx + dy * dy + dz * dz < rc * rc:
                in_tmp[s0 + m, 0] = k
                in_tmp[s0 + m, 1] = b
                m += 1
            elif pdelta[k] != 0.0:
                _end_contact(k, hist, pf, pdelta)
        in_count[a] = m
    acc = 0
    for a in range(n):
        in_start[a] = acc
        acc += in_count[a]
    in_start[n] = acc
    for a in prange(n):
        s0 = nbr_start[a]
        d0 = in_start[a]
        for q in range(in_count[a]):
            in_k[d0 + q] = in_tmp[s0 + q, 0]
            in_b[d0 + q] = in_tmp[s0 + q, 1]


@njit(cache=True)
def _force_block(nf, lo, hi, parts, nl, grid, law, dt, update):
    pos, vel, omg, rad, invm = parts.pos, parts.vel, parts.omg, parts.rad, parts.invm
    frc, trq = parts.frc, parts.trq
    hist, pf, pdelta = nl.hist, nl.pf, nl.pdelta
    in_k, in_b, in_start = nl.in_k, nl.in_b, nl.in_start
    box_len, periodic = grid.box_len, grid.periodic
    kn, kt, gn, gt, mu = law.kn, law.kt, law.gn, law.gt, law.mu
    mass_weighted, to_contact = law.mass_weighted, law.to_contact
    # scalars hoisted out of the loops: with frc written inside, LLVM cannot prove the
    # parameter arrays unchanged and would reload them for every pair
    lx, ly, lz = box_len[0], box_len[1], box_len[2]
    px, py, pz = periodic[0], periodic[1], periodic[2]
    for a in range(lo, hi):
        ra = rad[a]
        xa, ya, za = pos[a, 0], pos[a, 1], pos[a, 2]
        # a's force and torque summed in registers in the order they were summed into frc[a]
        # (the row's other writes go to its partners b != a, and no other thread has a): the
        # same bits, without a store-to-load chain through memory per contact
        fax, fay, faz = frc[a, 0], frc[a, 1], frc[a, 2]
        tax, tay, taz = trq[a, 0], trq[a, 1], trq[a, 2]
        for q in range(in_start[a], in_start[a + 1]):
            b = in_b[q]
            k = in_k[q]
            dx = _min_image(xa - pos[b, 0], lx, px)
            dy = _min_image(ya - pos[b, 1], ly, py)
            dz = _min_image(za - pos[b, 2], lz, pz)
            rsum = ra + rad[b]
            if dx * dx + dy * dy + dz * dz >= rsum * rsum:
                if pdelta[k] != 0.0:     # the contact just ended: its history ends with it
                    _end_contact(k, hist, pf, pdelta)
                continue
            meff = 1.0 / (invm[a] + invm[b])
            fx, fy, fz, cx, cy, cz, la, lb, delta = _contact(
                dx, dy, dz, rsum, ra, rad[b], vel[a], vel[b], omg[a], omg[b], meff, hist[k],
                kn, kt, gn, gt, mu, mass_weighted, dt, update, to_contact)
            fax += fx
            fay += fy
            faz += fz
            tax += la * cx
            tay += la * cy
            taz += la * cz
            if b < nf:        # a fixed b never moves: its force and torque are not kept
                frc[b, 0] -= fx
                frc[b, 1] -= fy
                frc[b, 2] -= fz
                trq[b, 0] += lb * cx
                trq[b, 1] += lb * cy
                trq[b, 2] += lb * cz
            pf[k, 0] = fx
            pf[k, 1] = fy
            pf[k, 2] = fz
            pdelta[k] = delta
        frc[a, 0] = fax
        frc[a, 1] = fay
        frc[a, 2] = faz
        trq[a, 0] = tax
        trq[a, 1] = tay
        trq[a, 2] = taz


@njit(cache=True, parallel=True)
def pair_forces(nf, parts, nl, grid, law, dt, update):
    """Add the contact force of every pair of the inner list to both particles (parts.frc,
    parts.trq accumulate); update: stretch the tangential springs by one step dt [s]."""
    block_start = nl.block_start
    m = block_start.shape[0] - 1
    ncolour = 3 if m >= 3 else 1
    # the blocks of a colour are handed out one at a time from a counter: the first iteration
    # a thread runs takes blocks until none is left, so a thread that the OS deschedules holds
    # up one block, not a fixed share of them (the later iterations find the queue empty).
    # Which thread runs a block does not change its result.
    counter = np.zeros(ncolour, dtype=np.int64)
    for colour in range(ncolour):
        nb = (m - colour + ncolour - 1) // ncolour
        for _w in prange(nb):
            while True:
                q = _fetch_add(counter, colour, 1)
                if q >= nb:
                    break
                blk = colour + ncolour * q
                # the tuples are passed on, not read, inside the prange loop (module docs)
                _force_block(nf, block_start[blk], block_start[blk + 1], parts, nl, grid, law,
                             dt, update)
    # rows inserted since the last rebuild (insert_pairs) lie after the blocks, anywhere in
    # space: one thread, after every block
    if block_start[m] < nf:
        _force_block(nf, block_start[m], nf, parts, nl, grid, law, dt, update)


@njit(cache=True, parallel=True)
def wall_forces(nf, parts, walls, law, zero3, dt, update):
    """Planar-wall contacts (2.25-2.26) of the free particles (rows < nf) added to
    parts.frc / parts.trq; zero3: a (3,) zero array (the wall's velocity)."""
    pos, vel, omg, rad, invm = parts.pos, parts.vel, parts.omg, parts.rad, parts.invm
    frc, trq = parts.frc, parts.trq
    wall_n, wall_p, wht, wfc = walls.normal, walls.offset, walls.spring, walls.force
    kn, kt, gn, gt, mu = law.kn, law.kt, law.gn, law.gt, law.mu
    mass_weighted, to_contact = law.mass_weighted, law.to_contact
    n = nf
    nw = wall_n.shape[0]
    for p in prange(n):
        im = invm[p]
        if im == 0.0:
            continue
        rp = rad[p]
        for w in range(nw):
            nx, ny, nz = wall_n[w, 0], wall_n[w, 1], wall_n[w, 2]
            dist = pos[p, 0] * nx + pos[p, 1] * ny + pos[p, 2] * nz - wall_p[w]
            if dist >= rp:
                for c in range(3):
                    wht[p, w, c] = 0.0
                    wfc[p, w, c] = 0.0
                continue
            # the wall acts as a fixed point at the foot of the normal: separation dist,
            # overlap delta = r - dist, m_eff = m; lever arm r - delta/2 as for a pair
            # (MercuryDPM BaseWall::getInteractionWith) or r (LAMMPS), so ra = r either way
            d = max(dist, 1e-9 * rp)       # keep the normal's sign for a centre behind it
            fx, fy, fz, cx, cy, cz, la, lb, delta = _contact(
                d * nx, d * ny, d * nz, rp, rp, 0.0, vel[p],
                zero3, omg[p], zero3, 1.0 / im, wht[p, w], kn, kt, gn, gt, mu, mass_weighted, dt,
                update, to_contact)
            wfc[p, w, 0] = fx
            wfc[p, w, 1] = fy
            wfc[p, w, 2] = fz
            frc[p, 0] += fx
            frc[p, 1] += fy
            frc[p, 2] += fz
            trq[p, 0] += la * cx
            trq[p, 1] += la * cy
            trq[p, 2] += la * cz


# ---------------------------------------------------------------- integration (Pseudocode 1)
@njit(cache=True, parallel=True)
def kick_drift(nf, parts, nl, grid, g, dt, istate, fuse, angles):
    """Half kick with the current forces, drift, and clear the force accumulators; flags a
    rebuild when any particle has moved more than half the skin since the last one (more than
    its share, nl.share, when grid.share_time > 0).

    fuse: first finish the previous step with its second half kick (same forces), as two
    separate additions, so the result is bitwise that of the unfused sequence.
    angles: integrate the rotation angles (only output needs them; they cost memory traffic).
    Rows: the free particles (< nf); fixed rows are never touched (their frc stays 0).
    Returns how many particles have moved more than their share of the inner gap since the
    inner list was built (nl.in_skin, nl.in_disp): the list must be refreshed if any."""
    pos, vel, omg, ang, frc, trq = parts.pos, parts.vel, parts.omg, parts.ang, parts.frc, parts.trq
    disp, mass, invm, invI = parts.disp, parts.mass, parts.invm, parts.invI
    in_skin, in_disp, share = nl.in_skin, nl.in_disp, nl.share
    box_lo, box_len, periodic = grid.box_lo, grid.box_len, grid.periodic
    half_skin = 0.5 * grid.skin
    shared = grid.share_time > 0.0
    n = nf
    hdt = 0.5 * dt
    thr2 = half_skin * half_skin
    stale = 0
    for i in prange(n):
        im = invm[i]
        if im != 0.0:
            ii = invI[i]
            for c in range(3):
                dv = (hdt * im) * (frc[i, c] + mass[i] * g[c])
                dw = hdt * trq[i, c] * ii
                v = vel[i, c]
                w = omg[i, c]
                if fuse:
                    v += dv
                    w += dw
                v += dv
                w += dw
                vel[i, c] = v
                omg[i, c] = w
                step = v * dt
                pos[i, c] += step
                disp[i, c] += step
                if angles:
                    ang[i, c] += w * dt
                if periodic[c]:
                    x = pos[i, c] - box_lo[c]
                    if x < 0.0 or x >= box_len[c]:
                        x -= box_len[c] * np.floor(x / box_len[c])
                        if x >= box_len[c]:      # -tiny wraps to exactly L in floating point
                            x = 0.0
                        pos[i, c] = box_lo[c] + x
            d2 = disp[i, 0] ** 2 + disp[i, 1] ** 2 + disp[i, 2] ** 2
            if d2 > (share[i] * share[i] if shared else thr2):
                istate[IState.NEED_REBUILD] = 1     # every writer writes 1: the race is benign
            ex = disp[i, 0] - in_disp[i, 0]
            ey = disp[i, 1] - in_disp[i, 1]
            ez = disp[i, 2] - in_disp[i, 2]
            if ex * ex + ey * ey + ez * ez > in_skin[i] * in_skin[i]:
                stale += 1
        for c in range(3):
            frc[i, c] = 0.0
            trq[i, c] = 0.0
    return stale


@njit(cache=True, parallel=True)
def kick(nf, parts, g, dt):
    """The second half kick of Pseudocode 1 on its own (at the end of advance); free rows."""
    vel, omg, frc, trq = parts.vel, parts.omg, parts.frc, parts.trq
    mass, invm, invI = parts.mass, parts.invm, parts.invI
    n = nf
    hdt = 0.5 * dt
    for i in prange(n):
        im = invm[i]
        if im == 0.0:
            continue
        ii = invI[i]
        for c in range(3):
            vel[i, c] += (hdt * im) * (frc[i, c] + mass[i] * g[c])
            omg[i, c] += hdt * trq[i, c] * ii


@njit(cache=True, parallel=True)
def clear_forces(nf, frc, trq):
    n = nf
    for i in prange(n):
        for c in range(3):
            frc[i, c] = 0.0
            trq[i, c] = 0.0


# ---------------------------------------------------------------- the step loop
@njit(cache=True)
def advance(nsteps, nf, parts, walls, nl, grid, scratch, law, g, zero3, dt, angles, fstate,
            istate, timers):
    """Advance up to `nsteps` velocity-Verlet steps with no Python in the loop.

    nf: free rows; g: (3,) gravity [m/s^2]; zero3: (3,) zeros; dt [s]; angles: integrate the
    rotation angles. Returns the number of whole steps done, with the velocities synchronised
    (full step). If the pair list overflows during a rebuild it returns early with
    istate[IState.PHASE] = 1 (the step is mid-way: kicked and drifted); the caller grows the
    arrays and calls again, which finishes that step first.
    """
    done = 0
    pending_kick = False       # the last step's second half kick, fused into the next drift
    while done < nsteps:
        if istate[IState.PHASE] == 0:
            t0 = _ticks()
            if kick_drift(nf, parts, nl, grid, g, dt, istate, pending_kick, angles) > 0:
                fstate[FState.MOVED] = np.inf
            timers[Timer.INTEGRATE] += _ticks() - t0
            pending_kick = False
            istate[IState.PHASE] = 1
        if istate[IState.NEED_REBUILD] != 0:
            t0 = _ticks()
            status = rebuild(nf, parts, walls, nl, grid, scratch, istate, timers)
            timers[Timer.NEIGHBOUR] += _ticks() - t0
            if status != Status.OK:
                return done
            fstate[FState.MOVED] = np.inf          # a new outer list needs a new inner one
        if fstate[FState.MOVED] != 0.0:
            t0 = _ticks()
            inner_rebuild(nf, parts, nl, grid, fstate[FState.INNER_SKIN], dt)
            fstate[FState.MOVED] = 0.0
            timers[Timer.NEIGHBOUR] += _ticks() - t0
        t0 = _ticks()
        pair_forces(nf, parts, nl, grid, law, dt, True)
        if walls.normal.shape[0] > 0:
            wall_forces(nf, parts, walls, law, zero3, dt, True)
        timers[Timer.FORCE] += _ticks() - t0
        pending_kick = True
        istate[IState.PHASE] = 0
        done += 1
    if pending_kick:
        t0 = _ticks()
        kick(nf, parts, g, dt)
        timers[Timer.INTEGRATE] += _ticks() - t0
    return done
