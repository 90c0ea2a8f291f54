"""The MR damper is defined once (halfcar_gym.physics.damper): a changed damper reaches every
consumer, and they agree with each other on it."""

import re
from pathlib import Path

import numpy as np
import pytest

from halfcar_gym.analysis.sensitivity import RoadProblem
from halfcar_gym.control import mpc
from halfcar_gym.physics import damper, kernels
from halfcar_gym.physics.metrics import weight_vector
from halfcar_gym.physics.params import MRDamperParams, VehicleParams
from halfcar_gym.physics.simulator import HalfCarBatch
from halfcar_gym.support.reproducible import weighted_sum

#: every coefficient of the paper's damper moved
CHANGED = MRDamperParams(k1=2000.0, k2=3000.0, alpha_a=6000.0, alpha_b=900.0, c1_a=250.0, c1_b=800.0,
                         c2_a=3000.0, c2_b=2500.0, beta=20.0, gamma=600.0, a_bw=120.0, current_max=2.0)
SPEED = 12.0


def test_the_kernel_the_mpc_and_the_inverse_model_read_one_changed_damper():
    """The force of the MPC's damper model is the kernel's for a damper unlike the paper's, and the
    inverse model returns a current whose force is the one asked."""
    d = CHANGED
    dv = damper.damper_vector(d)
    p = kernels.pack_params(VehicleParams(), d, MRDamperParams())
    rng = np.random.default_rng(3)
    for _ in range(40):
        e, de = rng.normal(0, 0.02), rng.normal(0, 0.3)
        y1, z = rng.normal(0, 0.01), rng.uniform(-0.05, 0.05)
        for cur in (0.0, 0.7, d.current_max):
            x = np.zeros(12)
            x[0], x[1], x[8], x[9] = e, de, y1, z           # front corner at stroke e over a wheel at rest
            uf, _ = kernels.rhs(x, 0.0, 0.0, p, kernels.SEMI_ACTIVE, cur, 0.0, np.zeros(12))
            assert mpc.damper_force(e, de, y1, z, cur, dv) == pytest.approx(uf, rel=1e-12, abs=1e-9)
        lo, hi = mpc.force_band(e, de, y1, z, dv)
        target = rng.uniform(lo, hi)
        cur = mpc.current_for_force(target, e, de, y1, z, dv)
        assert 0.0 <= cur <= d.current_max
        assert mpc.damper_force(e, de, y1, z, cur, dv) == pytest.approx(target, abs=1e-6 * (1 + abs(target)))


def test_the_rational_form_is_the_force_at_every_current():
    """The inverse model's N(I) / D(I), read off the force at three currents, gives the force at others."""
    dv = damper.damper_vector(CHANGED)
    rng = np.random.default_rng(4)
    for _ in range(40):
        e, de, y1, z = rng.normal(0, 0.02), rng.normal(0, 0.3), rng.normal(0, 0.01), rng.uniform(-0.05, 0.05)
        n0, n1, n2, d0, d1 = damper.rational_form(de, y1, z, dv)
        for cur in rng.uniform(0.0, 2.0, 5):
            f = mpc.damper_force(e, de, y1, z, cur, dv)
            g = (n0 + n1 * cur + n2 * cur * cur) / (d0 + d1 * cur)
            assert -dv[1] * e - g == pytest.approx(f, rel=1e-9, abs=1e-9)


def test_the_adjoints_forward_pass_is_the_kernel_for_a_changed_damper():
    """The bound's J (exact model) equals the batch kernel's for the changed damper, and differs
    from the paper damper's on the same road and currents."""
    cars = HalfCarBatch(2, min_speed=SPEED, damper_front=CHANGED, damper_rear=CHANGED)
    cars.reset(SPEED, [np.random.default_rng(11) for _ in range(2)])
    road, i0, lag = cars.road_buffer()
    kw = dict(road=road[0].copy(), i0=i0, lag=float(lag[0]), x0=cars.state[0].copy(), n_steps=30, n_transient=5)
    prob = RoadProblem.half_car(**kw, damper_front=CHANGED, damper_rear=CHANGED)
    u = np.random.default_rng(1).uniform(0.0, 1.5, (2, 30, 2))
    acc = np.zeros((2, 8))
    for t in range(30):
        res = cars.step(np.ascontiguousarray(u[:, t]))
        if t >= 5:
            acc += res.mean_square
    direct = weighted_sum(acc / 25, weight_vector())
    for k in range(2):
        assert prob.J(u[k], smooth=False) == pytest.approx(direct[k], rel=1e-12)
    assert abs(RoadProblem.half_car(**kw).J(u[0], smooth=False) / direct[0] - 1) > 1e-3


def test_the_damper_equations_are_written_once():
    """Eq. (13)'s rate of z and Eq. (9)'s force appear in physics/damper.py and nowhere else."""
    root = Path(damper.__file__).resolve().parents[1]
    rate = re.compile(r"-\s*gamma\s*\*.*-\s*beta\s*\*.*\+\s*a_bw\s*\*\s*v\b")
    force = re.compile(r"k2\s*\*\s*\(yw\s*-\s*yb\)")
    found = [str(path.relative_to(root)) for path in root.rglob("*.py")
             for line in path.read_text().splitlines() if rate.search(line) or force.search(line)]
    assert found and set(found) == {"physics/damper.py"}, found
