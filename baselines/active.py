"""The paper's H-infinity active control (section 5) as policies for HalfCarActive-v0.

``hinf-active`` is the design without look-ahead (P_D = 0) and ``hinf-active-preview`` with
look-ahead P_D (:data:`~halfcar_gym.physics.params.PREVIEW_DISTANCE` = 5 m by default, at most
the environment's preview distance), both run by
:class:`halfcar_gym.control.hinf.SampledController` at the environment's control period. With
the "measured" observation the feedback acts on the H-infinity filter's estimate from the
strokes and stroke rates (limited state feedback, Eqs. 33-35); with the "full" observation on
the observed states and the road under the wheels. The road samples of the observation (and
their history) feed the preview and the rear's wheelbase preview; the applied forces of the
observation feed the filter, so saturation at ``force_max`` is accounted for. A design is made
for each observed speed.
"""

from __future__ import annotations

import functools

import numpy as np

from halfcar_gym.control import hinf
from halfcar_gym.physics.params import PREVIEW_DISTANCE, check_real

from .base import PerSpeedControllers, Policy

__all__ = ["HinfActive", "HinfActivePreview", "HinfTracker", "cached_design"]


@functools.lru_cache(maxsize=256)
def cached_design(speed: float, vehicle, road, margin: float, adjoint: str, noise: float):
    """The H-infinity design at ``speed`` [m/s] (paper's weights), cached."""
    return hinf.design(speed, vehicle=vehicle, road=road, margin=margin, adjoint=adjoint, noise=noise)


class HinfTracker:
    """H-infinity preview forces of the active design for N cars, speeds read per row."""

    def __init__(self, policy: Policy, preview_distance: float, rear_preview, feedback: str,
                 margin: float, adjoint: str, measurement_noise: bool, seed):
        cfg = policy.config
        self.policy = policy
        self.preview_distance = preview_distance
        has_road = len(cfg.preview) > 0
        if preview_distance > 0 and (not has_road or preview_distance > cfg.preview[-1] + 1e-9):
            raise ValueError(f"preview_distance = {preview_distance} m needs preview samples up to that "
                             f"distance; the env observes {cfg.preview[-1] if has_road else 0} m")
        self.rear_preview = has_road if rear_preview == "auto" else bool(rear_preview)
        if self.rear_preview and not has_road:
            raise ValueError("rear_preview needs road samples in the observation (preview_distance > 0)")
        if feedback == "state" and not has_road:
            raise ValueError("feedback='state' needs road samples in the observation")
        self.feedback = feedback
        self.margin, self.adjoint = margin, adjoint
        self.rng = np.random.default_rng(seed) if measurement_noise else None
        self.controllers = PerSpeedControllers(self._controller)

    def start(self, n: int) -> None:
        self.controllers.start(n)

    def reset_rows(self, mask: np.ndarray) -> None:
        self.controllers.reset_rows(mask)

    def _controller(self, speed: float, n: int) -> hinf.SampledController:
        cfg = self.policy.config
        d = cached_design(speed, cfg.vehicle, cfg.road, self.margin, self.adjoint, 1e-3)
        return hinf.SampledController(d, cfg.control_period, n, preview_points=cfg.preview,
                                      preview_distance=self.preview_distance, rear_preview=self.rear_preview,
                                      feedback=self.feedback, noise_rng=self.rng)

    def forces(self, obs: np.ndarray, applied: np.ndarray | None) -> np.ndarray:
        """Active forces (N, 2) [N]; ``applied`` the equivalent forces of the last period."""
        lay = self.policy.layout
        n = obs.shape[0]
        v = lay.get(obs, "speed")
        out = np.empty((n, 2))
        road = obs[:, lay.preview].astype(np.float64)
        meas = lay.states(obs) if self.feedback == "state" else lay.strokes(obs)
        for rows, ctl in self.controllers.groups(v):
            out[rows] = ctl(meas[rows], road[rows] if ctl.uses_road else None, rows=rows,
                            applied=None if applied is None else applied[rows])
        return out


class HinfActive(Policy):
    """H-infinity limited state feedback without look-ahead (P_D = 0) on HalfCarActive-v0.

    rear_preview: "auto" (the rear's wheelbase preview when the road is observed), True or
    False; feedback: "filter" (default with measured observations) or "state" (full ones);
    measurement_noise: add the design's sensor noise (R = 1e-3) to the filter's inputs.
    """

    models = ("active",)
    default_preview = 0.0

    def __init__(self, env, preview_distance: float | None = None, *, rear_preview="auto",
                 feedback: str | None = None, margin: float = 1.1, adjoint: str = "closed-loop",
                 measurement_noise: bool = False, seed=None):
        super().__init__(env)
        pd = self.default_preview if preview_distance is None else preview_distance
        if pd > 0 and self.config.preview:
            pd = min(pd, self.config.preview[-1])
        pd = check_real("preview_distance", pd, 0.0)
        if feedback is None:
            feedback = "state" if self.config.observation == "full" else "filter"
        self.tracker = HinfTracker(self, pd, rear_preview, feedback, margin, adjoint,
                                   measurement_noise, seed)

    def _start(self, n: int) -> None:
        self.tracker.start(n)

    def _reset_rows(self, mask: np.ndarray) -> None:
        self.tracker.reset_rows(mask)

    def _physical(self, obs: np.ndarray) -> np.ndarray:
        lay = self.layout
        applied = lay.columns(obs, "applied_front", "applied_rear")
        return self.tracker.forces(obs, applied)


class HinfActivePreview(HinfActive):
    """H-infinity limited state feedback with look-ahead P_D = 5 m (capped by the env's preview)."""

    needs_preview = True
    default_preview = PREVIEW_DISTANCE
