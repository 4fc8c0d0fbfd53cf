"""Johnson & Gray's (2011) regime at their reference inclination, with their model option
(swe.jg2011: glass-bead Pouliquen-Forterre law, inviscid impact, Outflow sides; docs/jg2011.md).

Johnson & Gray's teardrop at 26.7 deg is 0.26 m long and 0.06 m wide (docs/design.md section 2).
The test runs 4 mm cells (the study's are 2 mm: a length differs by a few cells between the two)
and asks for the class and for the sizes within a factor 2 of theirs: a qualitative check that
the regime is theirs, not a fit."""
import math

import numpy as np
import pytest

import swe
from studies.jg2011 import JG2011, classify


@pytest.fixture(scope="module")
def teardrop_case():
    sc = swe.jg2011(26.7, 0.05, cell_size_m=4e-3)
    sol = sc.solve(8.0, n_out=2, steady_tol=0.02, steady_interval=0.1, progress=False)
    stag = (sc.impact_x + sc.impact_radius + sc.grid.dx, sc.impact_y)
    return sol, classify(sol.fields, stag)


def test_jg2011_jet_reaches_a_steady_teardrop_at_26_7_deg(teardrop_case):
    sol, (level, m, r) = teardrop_case
    assert sol.steady_time is not None
    assert level is not None and r["regime"] == "teardrop"
    assert m.end_width_ratio < 0.5


def test_jg2011_teardrop_sizes_are_johnson_and_grays_within_a_factor_two(teardrop_case):
    _, (_, m, _) = teardrop_case
    length, width = JG2011["teardrop_length_26.7deg_m"], JG2011["width_m"]
    assert length / 2 < m.length_end_m < 2 * length
    assert width / 2 < m.max_width_m < 2 * width
    # inside, the fast thin sheet: J&G's depths, ~1 mm inside and ~14 mm outside, are a jump
    # of ratio 14; half of it, r = 7, needs Fr1 = sqrt(r (r + 1) / 2) = 5.3 ahead of a normal
    # jump (the stationary-jump relation, docs/design.md section 2)
    r7 = 0.5 * JG2011["depth_outside_m"] / JG2011["depth_inside_m"]
    f = teardrop_case[0].fields.isel(time=-1)
    jc = int(np.argmin(np.abs(f.y.values - m.stagnation_y_m)))
    row = f.Fr.values[jc]
    xs = f.x.values
    inside = (xs > m.stagnation_x_m + 0.25 * m.length_end_m) & \
        (xs < m.stagnation_x_m + 0.5 * m.length_end_m)
    assert math.isfinite(row[inside].min()) and row[inside].min() > math.sqrt(r7 * (r7 + 1) / 2)
