"""Linear state-space models of the half car, assembled from its equations of motion.

Two models of the paper (sections 4.2 and 5.1), written as

    dx/dt = F x + G u + D1 w(t) + D2 w(t - t_w),        y = C x + D u,

with the road states of Eqs. (2)-(3) appended to the vehicle states, ``w`` white noise of
intensity ``Q = 2 sigma^2 alpha_r V`` [m^2 s^-1] and ``t_w = (a + b) / V`` [s]:

* :func:`active_model`: Eqs. (21)-(24), passive springs and dampers C_f, C_r plus two actuator
  forces ``u`` [N]; 8 vehicle states + h_f, h_r.  This model is exactly linear.
* :func:`semi_active_model`: Eqs. (4)-(11) with the Bouc-Wen law replaced by its equivalent
  linear form, Eqs. (14)-(15), ``dz/dt = -C_h v - K_h z``; 12 vehicle states + h_f, h_r.

Nothing is transcribed from Appendix A.  The matrices are built in code from the generalised
coordinates ``q = [y_c, theta, y_f, y_r]``, the mass matrix ``diag(M, I, m_f, m_r)`` and the
corner vectors ``T_f = [1, a, -1, 0]``, ``T_r = [1, -b, 0, -1]`` (suspension deflection
``T . q``; a force ``f`` pushing the body up at a corner has generalised force ``T f``).  Every
force is written as a linear form (a row acting on the state vector) and the accelerations
follow from ``q'' = M^-1 (sum of generalised forces)``.

State order (as in :mod:`halfcar_gym.physics.kernels`, then the road)::

    active       0 y_c 1 dy_c 2 theta 3 dtheta 4 y_f 5 dy_f 6 y_r 7 dy_r 8 h_f 9 h_r
    semi-active  the same 8, then 8 y_1f 9 z_1f 10 y_1r 11 z_1r 12 h_f 13 h_r

Outputs: one row per name of :data:`halfcar_gym.physics.metrics.METRIC_NAMES` (the ``force_*`` rows are
the MR damper force on the body for the semi-active model and the actuator force for the
active one); the active model adds ``combined_front`` / ``combined_rear``, the actuator force
plus the passive damper force on the body, ``u_f - C_f (dy_c + a dtheta - dy_f)`` (the combined
force of Eqs. (39)-(40) with the physical sign of the damper force).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from halfcar_gym.physics.metrics import METRIC_NAMES
from halfcar_gym.physics.params import MRDamperParams, RoadParams, VehicleParams, check_real

__all__ = [
    "LinearModel",
    "BoucWenCoefficients",
    "SemiActiveFamily",
    "active_model",
    "semi_active_family",
    "semi_active_model",
    "VEHICLE_STATES",
    "DAMPER_STATES",
    "ROAD_STATES",
    "COMBINED_FORCE_NAMES",
]

VEHICLE_STATES: tuple[str, ...] = ("y_c", "dy_c", "theta", "dtheta", "y_f", "dy_f", "y_r", "dy_r")
DAMPER_STATES: tuple[str, ...] = ("y_1f", "z_1f", "y_1r", "z_1r")
ROAD_STATES: tuple[str, ...] = ("h_f", "h_r")
COMBINED_FORCE_NAMES: tuple[str, ...] = ("combined_front", "combined_rear")

_POS = (0, 2, 4, 6)     # state index of each generalised coordinate
_VEL = (1, 3, 5, 7)     # and of its rate


@dataclass(frozen=True, eq=False)
class LinearModel:
    """``dx/dt = F x + G u + D1 w(t) + D2 w(t - delay)``, ``y = C x + D u`` (SI units).

    Attributes
    ----------
    F : (n, n) system matrix [s^-1 etc.].
    G : (n, m) control matrix (m = 0 when there is no control input).
    D1, D2 : (n,) excitation vectors of the front and the delayed rear road input.
    C, D : (p, n), (p, m) output matrices, one row per ``output_names`` entry.
    state_names, input_names, output_names : labels.
    speed : V [m s^-1]; delay : t_w = (a + b) / V [s];
    noise_intensity : Q = 2 sigma^2 alpha_r V of the white noise w [m^2 s^-1].
    kind : "active", "semi-active" or "closed-loop".
    """

    F: np.ndarray
    G: np.ndarray
    D1: np.ndarray
    D2: np.ndarray
    C: np.ndarray
    D: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    speed: float
    delay: float
    noise_intensity: float
    kind: str = "active"

    @property
    def n_states(self) -> int:
        """Number of states n."""
        return self.F.shape[0]

    def output_index(self, name: str) -> int:
        """Row of output ``name`` in C."""
        try:
            return self.output_names.index(name)
        except ValueError:
            raise ValueError(f"unknown output {name!r}; choose from {self.output_names}") from None

    def state_index(self, name: str) -> int:
        """Index of state ``name``."""
        try:
            return self.state_names.index(name)
        except ValueError:
            raise ValueError(f"unknown state {name!r}; choose from {self.state_names}") from None

    def replace(self, **changes) -> LinearModel:
        """A copy with some fields changed (e.g. ``delay=0.0`` to drop the wheelbase delay)."""
        return dataclasses.replace(self, **changes)

    def closed_loop(self, gain: np.ndarray) -> LinearModel:
        """The model under state feedback ``u = -gain x``: F - G K, C - D K, no inputs."""
        k = np.asarray(gain, dtype=float)
        m = self.G.shape[1]
        if k.shape != (m, self.n_states):
            raise ValueError(f"gain must have shape ({m}, {self.n_states}), got {k.shape}")
        return self.replace(F=self.F - self.G @ k, G=np.zeros((self.n_states, 0)),
                            C=self.C - self.D @ k, D=np.zeros((self.C.shape[0], 0)),
                            input_names=(), kind="closed-loop")

    def to_statespace(self):
        """The model as a ``control.StateSpace``.

        Its inputs are ``w_front`` = w(t), ``w_rear`` = w(t - t_w) (the delay itself is not part
        of the object: feed the rear input delayed by ``self.delay``) and the control inputs.
        """
        import control

        b = np.column_stack([self.D1, self.D2, self.G])
        d = np.column_stack([np.zeros((self.C.shape[0], 2)), self.D])
        return control.ss(self.F, b, self.C, d, states=list(self.state_names),
                          inputs=["w_front", "w_rear", *self.input_names],
                          outputs=list(self.output_names))


@dataclass(frozen=True)
class BoucWenCoefficients:
    """Equivalent linear Bouc-Wen coefficients of Eqs. (14)-(15), ``dz/dt = -C_h v - K_h z``.

    ch_* [-] (dz/dt per unit relative velocity v = dy_1 - dy_wheel), kh_* [s^-1].
    """

    ch_front: float
    kh_front: float
    ch_rear: float
    kh_rear: float

    def as_array(self) -> np.ndarray:
        """[ch_front, kh_front, ch_rear, kh_rear]."""
        return np.array([self.ch_front, self.kh_front, self.ch_rear, self.kh_rear], dtype=float)

    @classmethod
    def from_array(cls, values) -> BoucWenCoefficients:
        """From [ch_front, kh_front, ch_rear, kh_rear]."""
        v = np.asarray(values, dtype=float).ravel()
        if v.shape != (4,):
            raise ValueError(f"need 4 coefficients [ch_f, kh_f, ch_r, kh_r], got shape {v.shape}")
        return cls(*map(float, v))

    @classmethod
    def small_motion(cls, damper_front: MRDamperParams | None = None,
                     damper_rear: MRDamperParams | None = None) -> BoucWenCoefficients:
        """The limit of vanishing motion: z near 0 gives dz/dt = A_bw v, so C_h = -A_bw, K_h = 0."""
        df = damper_front or MRDamperParams()
        dr = damper_rear or MRDamperParams()
        return cls(-df.a_bw, 0.0, -dr.a_bw, 0.0)


# ---------------------------------------------------------------------------- assembly helpers
class _Forms:
    """Linear forms (rows) over a state vector of length n with the road at ``road0``."""

    def __init__(self, n: int, road0: int, vehicle: VehicleParams):
        self.n = n
        self.pq = np.zeros((4, n))      # q = pq @ x
        self.vq = np.zeros((4, n))      # dq/dt = vq @ x
        for i in range(4):
            self.pq[i, _POS[i]] = 1.0
            self.vq[i, _VEL[i]] = 1.0
        a, b = vehicle.a, vehicle.b
        # body attachment points and wheels as combinations of q; T = body - wheel
        self.body = (np.array([1.0, a, 0.0, 0.0]), np.array([1.0, -b, 0.0, 0.0]))
        self.wheel = (np.array([0.0, 0.0, 1.0, 0.0]), np.array([0.0, 0.0, 0.0, 1.0]))
        self.corner = tuple(bo - wh for bo, wh in zip(self.body, self.wheel))
        self.road = tuple(self.unit(road0 + i) for i in range(2))

    def unit(self, i: int) -> np.ndarray:
        e = np.zeros(self.n)
        e[i] = 1.0
        return e

    def pos(self, coef: np.ndarray) -> np.ndarray:
        """Row of coef . q."""
        return coef @ self.pq

    def vel(self, coef: np.ndarray) -> np.ndarray:
        """Row of coef . dq/dt."""
        return coef @ self.vq


def _mass_matrix(v: VehicleParams) -> np.ndarray:
    return np.diag([v.sprung_mass, v.pitch_inertia, v.unsprung_mass_front, v.unsprung_mass_rear])


def _road_block(fm: np.ndarray, road0: int, speed: float, road: RoadParams, n: int):
    """Road filter rows of Eqs. (2)-(3): dh/dt = -alpha_r V h + w; returns D1, D2."""
    pole = road.pole_rate(speed)
    fm[road0, road0] = -pole
    fm[road0 + 1, road0 + 1] = -pole
    d1 = np.zeros(n)
    d2 = np.zeros(n)
    d1[road0] = 1.0
    d2[road0 + 1] = 1.0
    return d1, d2


def _check_speed(speed: float) -> float:
    return check_real("speed", speed, 0.0, 1000.0, strict_low=True)


# ---------------------------------------------------------------------------- active model
def active_model(speed: float, *, vehicle: VehicleParams | None = None,
                 road: RoadParams | None = None) -> LinearModel:
    """Active half car of Eqs. (21)-(25) at speed V [m s^-1] (inputs: actuator forces [N]).

    The actuator force ``u`` pushes the body up and the wheel down at its corner, in parallel
    with the spring K and the passive damper C.  Outputs: METRIC_NAMES (``force_*`` = u) and
    COMBINED_FORCE_NAMES.
    """
    speed = _check_speed(speed)
    v = vehicle or VehicleParams()
    rd = road or RoadParams()
    n = 10
    road0 = 8
    fo = _Forms(n, road0, v)
    springs = (v.spring_front, v.spring_rear)
    dampers = (v.damping_front, v.damping_rear)
    tyres = (v.tire_front, v.tire_rear)

    gen_x = np.zeros((4, n))    # generalised forces, state part
    gen_u = np.zeros((4, 2))    # and input part
    body_force_x = []           # passive force on the body at each corner (row over x)
    for c in range(2):
        t = fo.corner[c]
        f_body = -springs[c] * fo.pos(t) - dampers[c] * fo.vel(t)      # Eqs. (21)-(24)
        body_force_x.append(-dampers[c] * fo.vel(t))
        gen_x += np.outer(t, f_body)
        gen_u[:, c] += t                                                # u_c acts like f_body
        f_tyre = -tyres[c] * (fo.pos(fo.wheel[c]) - fo.road[c])         # on the wheel
        gen_x += np.outer(fo.wheel[c], f_tyre)
    minv = np.linalg.inv(_mass_matrix(v))
    acc_x = minv @ gen_x
    acc_u = minv @ gen_u

    fm = np.zeros((n, n))
    gm = np.zeros((n, 2))
    for i in range(4):
        fm[_POS[i]] = fo.vq[i]
        fm[_VEL[i]] = acc_x[i]
        gm[_VEL[i]] = acc_u[i]
    d1, d2 = _road_block(fm, road0, speed, rd, n)

    names = METRIC_NAMES + COMBINED_FORCE_NAMES
    cm = np.zeros((len(names), n))
    dm = np.zeros((len(names), 2))
    cm[0], dm[0] = acc_x[0], acc_u[0]
    cm[1], dm[1] = acc_x[1], acc_u[1]
    for c in range(2):
        cm[2 + c] = fo.pos(fo.corner[c])
        cm[4 + c] = fo.pos(fo.wheel[c]) - fo.road[c]
        dm[6 + c, c] = 1.0
        cm[8 + c] = body_force_x[c]
        dm[8 + c, c] = 1.0
    return LinearModel(F=fm, G=gm, D1=d1, D2=d2, C=cm, D=dm,
                       state_names=VEHICLE_STATES + ROAD_STATES, input_names=("u_front", "u_rear"),
                       output_names=names, speed=speed, delay=v.wheelbase / speed,
                       noise_intensity=rd.white_noise_intensity(speed), kind="active")


# ---------------------------------------------------------------------------- semi-active model
@dataclass(frozen=True, eq=False)
class SemiActiveFamily:
    """The equivalent-linear semi-active model at fixed speed and currents, affine in C_h, K_h.

    ``F(theta) = F0 + sum_i theta_i E[i]`` with theta = [C_hf, K_hf, C_hr, K_hr] (only the z
    rows depend on theta).  ``v_rows`` (2, n) are the linear forms of the Bouc-Wen relative
    velocities v = dy_1 - dy_wheel (front, rear) and ``z_index`` the indices of z_1f, z_1r.
    """

    F0: np.ndarray
    E: np.ndarray
    v_rows: np.ndarray
    z_index: tuple[int, int]
    template: LinearModel = field(repr=False)
    current_front: float = 0.0
    current_rear: float = 0.0
    damper_front: MRDamperParams = field(default_factory=MRDamperParams)
    damper_rear: MRDamperParams = field(default_factory=MRDamperParams)

    def system_matrix(self, coefficients) -> np.ndarray:
        """F for coefficients (BoucWenCoefficients or [C_hf, K_hf, C_hr, K_hr])."""
        th = coefficients.as_array() if isinstance(coefficients, BoucWenCoefficients) \
            else np.asarray(coefficients, dtype=float)
        return self.F0 + np.tensordot(th, self.E, axes=1)

    def model(self, coefficients) -> LinearModel:
        """The LinearModel for the given equivalent coefficients."""
        return self.template.replace(F=self.system_matrix(coefficients))


def semi_active_family(speed: float, current_front: float, current_rear: float, *,
                       vehicle: VehicleParams | None = None,
                       damper_front: MRDamperParams | None = None,
                       damper_rear: MRDamperParams | None = None,
                       road: RoadParams | None = None) -> SemiActiveFamily:
    """Equivalent-linear semi-active half car (Eqs. 4-11, 14-15, 20) with C_h, K_h left free.

    Per corner the MR damper (Spencer's modified Bouc-Wen model, wheel as the moving end) has
    the internal node y_1 (Eqs. 10-11)::

        (C1 + C2) dy_1/dt = K1 (y_w - y_1) + C1 dy_w + C2 dy_b - alpha z
        U = K2 (y_w - y_b) + C2 (dy_1 - dy_b)          (force on the body, Eqs. 8-9)

    and dz/dt = -C_h (dy_1 - dy_w) - K_h z (Eqs. 14-15).  Currents [A] in [0, current_max].
    """
    speed = _check_speed(speed)
    v = vehicle or VehicleParams()
    rd = road or RoadParams()
    dampers = (damper_front or MRDamperParams(), damper_rear or MRDamperParams())
    currents = (check_real("current_front", current_front, 0.0, dampers[0].current_max),
                check_real("current_rear", current_rear, 0.0, dampers[1].current_max))
    n = 14
    road0 = 12
    y1_index = (8, 10)
    z_index = (9, 11)
    fo = _Forms(n, road0, v)
    springs = (v.spring_front, v.spring_rear)
    tyres = (v.tire_front, v.tire_rear)

    fm = np.zeros((n, n))
    e = np.zeros((4, n, n))
    gen_x = np.zeros((4, n))
    force_rows = []
    v_rows = np.zeros((2, n))
    for c in range(2):
        dp, cur = dampers[c], currents[c]
        c1, c2, k1, k2, alpha = dp.c1(cur), dp.c2(cur), dp.k1, dp.k2, dp.alpha(cur)
        t, body, wheel = fo.corner[c], fo.body[c], fo.wheel[c]
        y1 = fo.unit(y1_index[c])
        z = fo.unit(z_index[c])
        dy1 = (k1 * (fo.pos(wheel) - y1) + c1 * fo.vel(wheel) + c2 * fo.vel(body)
               - alpha * z) / (c1 + c2)                                  # Eqs. (10)-(11)
        u_mr = -k2 * fo.pos(t) + c2 * (dy1 - fo.vel(body))               # Eqs. (8)-(9)
        force_rows.append(u_mr)
        f_body = -springs[c] * fo.pos(t) + u_mr                          # Eqs. (4)-(7)
        gen_x += np.outer(t, f_body)
        f_tyre = -tyres[c] * (fo.pos(wheel) - fo.road[c])
        gen_x += np.outer(wheel, f_tyre)
        fm[y1_index[c]] = dy1
        v_rows[c] = dy1 - fo.vel(wheel)
        e[2 * c, z_index[c]] = -v_rows[c]                                # -C_h v
        e[2 * c + 1, z_index[c]] = -z                                    # -K_h z
    acc_x = np.linalg.inv(_mass_matrix(v)) @ gen_x
    for i in range(4):
        fm[_POS[i]] = fo.vq[i]
        fm[_VEL[i]] = acc_x[i]
    d1, d2 = _road_block(fm, road0, speed, rd, n)

    cm = np.zeros((len(METRIC_NAMES), n))
    cm[0] = acc_x[0]
    cm[1] = acc_x[1]
    for c in range(2):
        cm[2 + c] = fo.pos(fo.corner[c])
        cm[4 + c] = fo.pos(fo.wheel[c]) - fo.road[c]
        cm[6 + c] = force_rows[c]
    template = LinearModel(F=fm, G=np.zeros((n, 0)), D1=d1, D2=d2, C=cm,
                           D=np.zeros((len(METRIC_NAMES), 0)),
                           state_names=VEHICLE_STATES + DAMPER_STATES + ROAD_STATES, input_names=(),
                           output_names=METRIC_NAMES, speed=speed, delay=v.wheelbase / speed,
                           noise_intensity=rd.white_noise_intensity(speed), kind="semi-active")
    return SemiActiveFamily(F0=fm, E=e, v_rows=v_rows, z_index=z_index, template=template,
                            current_front=currents[0], current_rear=currents[1],
                            damper_front=dampers[0], damper_rear=dampers[1])


def semi_active_model(speed: float, current_front: float, current_rear: float,
                      coefficients: BoucWenCoefficients | None = None, *,
                      vehicle: VehicleParams | None = None,
                      damper_front: MRDamperParams | None = None,
                      damper_rear: MRDamperParams | None = None,
                      road: RoadParams | None = None) -> LinearModel:
    """Equivalent-linear semi-active model (12 + 2 states) for currents [A] and C_h, K_h.

    ``coefficients`` defaults to :meth:`BoucWenCoefficients.small_motion` (the tangent model
    at rest); the equivalent coefficients for a random road come from
    :func:`halfcar_gym.analysis.linearization.equivalent_linearization`.
    """
    fam = semi_active_family(speed, current_front, current_rear, vehicle=vehicle,
                             damper_front=damper_front, damper_rear=damper_rear, road=road)
    if coefficients is None:
        coefficients = BoucWenCoefficients.small_motion(fam.damper_front, fam.damper_rear)
    return fam.model(coefficients)
