"""Basal friction laws for the granular shallow-flow equations.

Every law is a frozen dataclass with the same call signature, ``law.mu(h, Fr)``: the basal
friction coefficient (dimensionless) as a function of the flow depth ``h`` [m] and the Froude
number ``Fr = |u| / sqrt(g h cos zeta)`` [1]. Angles are given in degrees.

The solver evaluates the coefficient inside numba kernels from ``law.kernel_args()``, a
``(kind, params)`` pair; ``mu`` here is the NumPy reference of the same formula.

The friction force per unit area is ``-mu rho g cos(zeta) h u/|u|``. The solver applies it so
that it can only slow a layer down, never reverse it within a step, and a layer whose driving
stress is below ``mu(h, 0) rho g cos(zeta) h`` stays at rest.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._validate import check_range

COULOMB, POULIQUEN, POULIQUEN_FORTERRE = 0, 1, 2


def _tan(deg: float) -> float:
    return math.tan(math.radians(deg))


@dataclass(frozen=True)
class Coulomb:
    """Coulomb friction ``mu = tan(delta)``.

    delta_deg: basal friction angle [deg], in [0, 90).
    """

    delta_deg: float

    def __post_init__(self):
        check_range("Coulomb.delta_deg", self.delta_deg, 0.0, 90.0, hi_open=True, units="deg")

    def mu(self, h, Fr):
        h = np.asarray(h, dtype=float)
        return np.full(np.broadcast(h, np.asarray(Fr)).shape, _tan(self.delta_deg))

    def kernel_args(self):
        return COULOMB, np.array([_tan(self.delta_deg)])


def pouliquen_mu(tan_d1, tan_d2, beta, L, gamma, h, Fr):
    """``tan d1 + (tan d2 - tan d1) / (1 + beta h / (L (Fr + gamma)))``, ``tan d1`` where
    ``Fr + gamma <= 0`` (:class:`Pouliquen`'s law as plain numbers, for fits over its
    parameters; h and L in the same units, e.g. both in particle diameters)."""
    h, Fr = np.broadcast_arrays(np.asarray(h, float), np.asarray(Fr, float))
    f = Fr + gamma
    with np.errstate(divide="ignore", invalid="ignore"):
        out = tan_d1 + (tan_d2 - tan_d1) / (1.0 + beta * h / (L * f))
    return np.where(f > 0.0, out, tan_d1)


@dataclass(frozen=True)
class Pouliquen:
    """Pouliquen (1999) rough-bed law ``mu = tan d1 + (tan d2 - tan d1) / (1 + beta h / (L Fr))``,
    with Weinhart et al. (2012)'s offset ``gamma``: ``Fr`` replaced by ``Fr + gamma``, i.e. the
    steady flow rule ``Fr = beta h / h_stop - gamma`` (``gamma = 0``: Pouliquen's own law).

    delta1_deg: angle at which a flowing layer comes to rest, the ``Fr -> 0`` limit [deg].
    delta2_deg: angle above which a layer accelerates without bound, the ``h -> 0`` limit [deg];
        ``delta1_deg <= delta2_deg < 90``.
    beta: dimensionless constant of the ``h_stop`` scaling (0.136 for glass beads) [1], > 0.
    L: characteristic depth of the ``h_stop(zeta)`` curve [m], > 0.
    gamma: offset of the flow rule [1], in [-1, 10]; where ``Fr + gamma <= 0`` mu = tan d1.
    """

    delta1_deg: float
    delta2_deg: float
    beta: float = 0.136
    L: float = 0.65e-3
    gamma: float = 0.0

    def __post_init__(self):
        check_range("Pouliquen.delta1_deg", self.delta1_deg, 0.0, 90.0, hi_open=True, units="deg")
        check_range("Pouliquen.delta2_deg", self.delta2_deg, self.delta1_deg, 90.0, hi_open=True,
                    units="deg")
        check_range("Pouliquen.beta", self.beta, 0.0, None, lo_open=True)
        check_range("Pouliquen.L", self.L, 0.0, None, lo_open=True, units="m")
        check_range("Pouliquen.gamma", self.gamma, -1.0, 10.0)

    def mu(self, h, Fr):
        return pouliquen_mu(_tan(self.delta1_deg), _tan(self.delta2_deg), self.beta, self.L,
                            self.gamma, h, Fr)

    def steady_froude(self, h, inclination_deg):
        """Froude number of steady uniform flow of depth ``h`` [m]: ``mu(h, Fr) = tan(zeta)``."""
        t1, t2, tz = _tan(self.delta1_deg), _tan(self.delta2_deg), _tan(inclination_deg)
        if not t1 < tz < t2:
            raise ValueError(f"inclination_deg = {inclination_deg!r} must lie strictly between "
                             f"delta1_deg = {self.delta1_deg} and delta2_deg = {self.delta2_deg} "
                             "for steady uniform flow")
        return self.beta * np.asarray(h, float) / self.L * (tz - t1) / (t2 - tz) - self.gamma

    def kernel_args(self):
        return POULIQUEN, np.array([_tan(self.delta1_deg), _tan(self.delta2_deg),
                                    self.beta, self.L, self.gamma])


@dataclass(frozen=True)
class PouliquenForterre:
    """Pouliquen & Forterre (2002) extended law with a static branch.

    For ``Fr >= beta``: the dynamic law ``mu_dyn(h, Fr)`` of :class:`Pouliquen`.
    For ``Fr = 0``: ``mu_start(h) = tan d3 + (tan d2 - tan d1) / (1 + h / L)``.
    For ``0 <= Fr < beta``: ``mu = (Fr/beta)**kappa (mu_dyn(h, beta) - mu_start(h)) + mu_start(h)``.

    delta1_deg, delta2_deg, beta, L: as in :class:`Pouliquen` ([deg], [deg], [1], [m]).
    delta3_deg: angle of the ``h_start`` curve, ``delta1_deg <= delta3_deg < 90`` [deg].
    kappa: exponent of the intermediate branch [1], > 0 (1e-3 as in Pouliquen & Forterre).
    """

    delta1_deg: float
    delta2_deg: float
    delta3_deg: float
    beta: float = 0.136
    L: float = 0.65e-3
    kappa: float = 1e-3

    def __post_init__(self):
        Pouliquen(self.delta1_deg, self.delta2_deg, self.beta, self.L)  # same checks
        check_range("PouliquenForterre.delta3_deg", self.delta3_deg, self.delta1_deg, 90.0,
                    hi_open=True, units="deg")
        check_range("PouliquenForterre.kappa", self.kappa, 0.0, None, lo_open=True)

    def mu(self, h, Fr):
        h, Fr = np.broadcast_arrays(np.asarray(h, float), np.asarray(Fr, float))
        t1, t2, t3 = _tan(self.delta1_deg), _tan(self.delta2_deg), _tan(self.delta3_deg)
        dyn = Pouliquen(self.delta1_deg, self.delta2_deg, self.beta, self.L)
        mu_dyn = dyn.mu(h, Fr)
        mu_beta = dyn.mu(h, np.full_like(Fr, self.beta))
        mu_start = t3 + (t2 - t1) / (1.0 + h / self.L)
        inter = (np.maximum(Fr, 0.0) / self.beta) ** self.kappa * (mu_beta - mu_start) + mu_start
        return np.where(Fr >= self.beta, mu_dyn, inter)

    def kernel_args(self):
        return POULIQUEN_FORTERRE, np.array([_tan(self.delta1_deg), _tan(self.delta2_deg),
                                             _tan(self.delta3_deg), self.beta, self.L, self.kappa])


FrictionLaw = Coulomb | Pouliquen | PouliquenForterre


def from_closure(path, particle_diameter_m: float | None = None) -> Pouliquen:
    """The friction law calibrated from DPM chute flows (``studies/closure.py``'s
    ``closure.json``, or ``granjet thin-friction``'s file of the same form) as the
    :class:`Pouliquen` law the solver runs: ``mu(h, Fr)`` and ``steady_froude(h,
    inclination_deg)``.

    The file's ``params`` hold Weinhart et al. (2012)'s form, ``Fr = beta h / h_stop - gamma``
    with ``h_stop = A d (tan d2 - tan zeta) / (tan zeta - tan d1)``; with ``L = A d`` that is
    ``mu = tan d1 + (tan d2 - tan d1) / (1 + beta h / (L (Fr + gamma)))``, the law returned
    (its held-out predictions are docs/closure.md's "gamma fit" column).

    particle_diameter_m [m]: the law of the same material made of particles of this diameter,
    L = A d (the law is one of h / d and Fr); None: the calibration's own d (``L_m``). A DPM
    run at another scale (the ``quick`` preset doubles d) meets its own law this way.

    Raises ConfigError naming the file and the key when the file is not a closure.
    """
    import json
    from pathlib import Path

    from granjet.errors import ConfigError

    p = Path(path)
    try:
        data = json.loads(p.read_text())
    except (OSError, ValueError) as e:
        raise ConfigError(f"closure path = {str(path)!r} is not a readable JSON file: {e}") from e
    if not isinstance(data, dict) or data.get("law") != "weinhart2012":
        raise ConfigError(f"closure path = {str(path)!r}: law = "
                          f"{data.get('law') if isinstance(data, dict) else None!r} is not "
                          "allowed: must be 'weinhart2012' (studies/closure.py)")
    if particle_diameter_m is not None:
        check_range("particle_diameter_m", particle_diameter_m, 0.0, None, lo_open=True,
                    units="m")
    try:
        q = data["params"]
        L = (float(q["L_m"]) if particle_diameter_m is None
             else float(q["A"]) * float(particle_diameter_m))
        return Pouliquen(delta1_deg=float(q["delta1_deg"]), delta2_deg=float(q["delta2_deg"]),
                         beta=float(q["beta"]), L=L, gamma=float(q["gamma"]))
    except (KeyError, TypeError) as e:
        raise ConfigError(f"closure path = {str(path)!r} lacks params.{e}: write it "
                          "with python studies/closure.py") from e
