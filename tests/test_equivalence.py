"""Mean-square-equivalent MR currents (section 8) and the force constraints (39)-(40)."""

from __future__ import annotations

import pytest

from halfcar_gym.analysis.linearization import equivalent_linearization
from halfcar_gym.control import equivalence, hinf
from halfcar_gym.physics.params import MRDamperParams

CASES = [(speed, pd, noise) for speed in (5.0, 20.0) for pd in (0.0, 5.0) for noise in (True, False)]


@pytest.fixture(scope="module")
def solved():
    designs = {speed: hinf.design(speed) for speed in (5.0, 20.0)}
    return {case: (equivalence.equivalent_currents(case[0], case[1], measurement_noise=case[2],
                                                   controller=designs[case[0]]), designs[case[0]])
            for case in CASES}


@pytest.mark.parametrize("case", CASES)
def test_equivalent_currents_match_mean_square_forces(solved, case):
    speed, pd, noise = case
    e, design = solved[case]
    cl = hinf.closed_loop_rms(design, pd, measurement_noise=noise)
    target = (cl.rms["combined_front"], cl.rms["combined_rear"])
    assert e.target_rms == pytest.approx(target, rel=1e-9)
    lin = equivalent_linearization(speed, e.current_front, e.current_rear)
    got = (lin.rms["force_front"], lin.rms["force_rear"])
    imax = MRDamperParams().current_max
    for c, cur in enumerate(e.currents):
        assert 0.0 <= cur <= imax
        if not e.clipped[c]:
            assert got[c] == pytest.approx(target[c], rel=1e-4)
        elif e.clip_side[c] == "high":
            assert cur == imax and got[c] < target[c]
        else:
            assert e.clip_side[c] == "low" and cur == 0.0 and got[c] > target[c]


def test_mr_force_grows_with_own_current():
    """The bracket of the root search: at a fixed other current the rms force rises with the current."""
    for speed in (5.0, 20.0):
        for other in (0.0, 1.5):
            f = [equivalent_linearization(speed, i, other).rms["force_front"] for i in (0.0, 0.5, 1.0, 1.5)]
            r = [equivalent_linearization(speed, other, i).rms["force_rear"] for i in (0.0, 0.5, 1.0, 1.5)]
            assert all(x < y for x, y in zip(f, f[1:])) and all(x < y for x, y in zip(r, r[1:]))


def test_force_constraints_39_40_report():
    """Eqs. (39)-(40) with the paper's rho: the check agrees with the bounds computed here."""
    report = {}
    for speed in (5.0, 10.0, 15.0, 20.0):
        fc = equivalence.force_constraints(speed, 0.0)
        lo = equivalent_linearization(speed, 0.0, 0.0)
        hi = equivalent_linearization(speed, 1.5, 1.5)
        cl = hinf.closed_loop_rms(hinf.design(speed), 0.0)
        for c, key in enumerate(("front", "rear")):
            ms = cl.rms[f"combined_{key}"] ** 2
            inside = lo.rms[f"force_{key}"] ** 2 <= ms <= hi.rms[f"force_{key}"] ** 2
            assert fc.satisfied[c] == inside
            assert (fc.violation[c] == 0.0) == inside
        report[speed] = fc.satisfied
    print("Eqs. (39)-(40) satisfied (front, rear) by speed:", report)


def test_bad_speed():
    with pytest.raises(ValueError, match="speed"):
        equivalence.equivalent_currents(-1.0)


def test_the_road_driven_share_is_the_loop_without_measurement_noise():
    """matched_share="road" matches the mean square the road alone drives: the combined force of
    the same loop computed with the measurement noise switched off."""
    design = hinf.design(20.0)
    full = hinf.closed_loop_rms(design, 0.0)
    road = equivalence.equivalent_currents(20.0, closed_loop=full, matched_share="road")
    quiet = hinf.closed_loop_rms(design, 0.0, measurement_noise=False)
    assert road.target_rms == pytest.approx((quiet.rms["combined_front"], quiet.rms["combined_rear"]), rel=1e-9)
    assert all(r < f for r, f in zip(road.target_rms, (full.rms["combined_front"], full.rms["combined_rear"])))
    with pytest.raises(ValueError, match="matched_share"):
        equivalence.equivalent_currents(20.0, closed_loop=full, matched_share="noise")
