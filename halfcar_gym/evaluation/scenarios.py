"""Named test conditions of the robustness benchmark (``halfcar-gym benchmark --scenario NAME``).

A scenario is a name, a one-line description and environment options merged into every
policy's own environment options (:func:`scenario_env_kwargs`), so every policy meets the same
condition on the same roads: the roads are seeded as in the nominal benchmark
(:func:`halfcar_gym.physics.road.road_seeds`), so a scenario's cell pairs road by road with the
policy's ``nominal`` cell.  The road events (``speed-hump``, ``pothole``, default sizes of
:mod:`halfcar_gym.physics.obstacles`) lie on top of the random road where they are measured: the
front wheel meets them :data:`EVENT_AFTER` = 1 s after the discarded start, at ``V (transient +
1 s)`` from its start, so every speed meets them at the same time of the record, and the rear
wheel a wheelbase later.  :func:`~halfcar_gym.evaluation.evaluate.check_events_recorded`
refuses an event met inside the discarded start or left after the record's end.  A scenario whose options the installed
environments do not accept fails with an error naming it (:func:`check_scenario`).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any

__all__ = ["NOMINAL", "EVENT_AFTER", "SCENARIOS", "Scenario", "check_scenario", "scenario", "scenario_env_kwargs"]

NOMINAL = "nominal"
#: [s] the front wheel meets a scenario's road events this long after the discarded start
EVENT_AFTER = 1.0


@dataclass(frozen=True)
class Scenario:
    """A test condition: environment options merged into every policy's (``env_kwargs``), and
    road events (mappings of :func:`halfcar_gym.physics.obstacles.make_event` without ``at``)
    placed at each speed where the record meets them (:meth:`env_kwargs_at`)."""

    name: str
    description: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    events: tuple[dict[str, Any], ...] = ()

    def env_kwargs_at(self, speed: float, transient: float) -> dict[str, Any]:
        """The environment options at ``speed`` [m/s] with a discarded start of ``transient`` [s]:
        the events at ``speed * (transient + EVENT_AFTER)`` m from the front wheel's start."""
        kw = copy.deepcopy(self.env_kwargs)
        if self.events:
            kw["events"] = [{**e, "at": speed * (transient + EVENT_AFTER)} for e in self.events]
        return kw


SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario(NOMINAL, "the paper's world: stationary random road, exact model, perfect sensors", {}),
    Scenario("speed-hump", "a speed hump (default size) on the random road, met 1 s after the discarded start",
             events=({"kind": "hump"},)),
    Scenario("pothole", "a pothole (default size) on the random road, met 1 s after the discarded start",
             events=({"kind": "pothole"},)),
    Scenario("noisy-sensors", "measurement noise on every observed channel (the environments' default levels)",
             {"sensor_noise": "default"}),
    Scenario("preview-error", "preview sensor with its default height noise, range, resolution and latency",
             {"preview_error": "default"}),
    Scenario("heavy-payload", "150 kg payload in the body (sprung mass and pitch inertia), nominal controllers",
             {"randomize": {"payload": [150.0, 150.0]}}),
    Scenario("worn-damper", "MR damper parameters scaled by 0.7 (a worn damper), nominal controllers",
             {"randomize": {"damper_scale": [0.7, 0.7]}}),
)}


def scenario(name: str) -> Scenario:
    """The scenario called ``name``; ValueError naming the known ones."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(f"scenario must be one of {sorted(SCENARIOS)}, got {name!r}") from None


def scenario_env_kwargs(name: str, env_kwargs: dict[str, Any], *, speed: float, transient: float) -> dict[str, Any]:
    """A policy's environment options with scenario ``name``'s merged in (the scenario's win), at
    ``speed`` [m/s] after a discarded start of ``transient`` [s] (:meth:`Scenario.env_kwargs_at`)."""
    return {**env_kwargs, **scenario(name).env_kwargs_at(speed, transient)}


def check_scenario(name: str, env_id: str, env_kwargs: dict[str, Any], *, speeds=(10.0,), transient: float = 2.0,
                   duration: float = math.inf) -> None:
    """ValueError (one line, naming the scenario) if the environment ``env_id`` refuses the options
    of scenario ``name`` on top of ``env_kwargs``, or if at one of ``speeds`` [m/s] its road events
    fall outside the record (:func:`~halfcar_gym.evaluation.evaluate.check_events_recorded`)."""
    import gymnasium as gym

    import halfcar_gym  # noqa: F401  (registers the environments)
    from halfcar_gym.envs.config import at_fixed_speed
    from halfcar_gym.evaluation.evaluate import check_events_recorded

    s = scenario(name)
    for v in speeds:
        kw = at_fixed_speed(scenario_env_kwargs(name, env_kwargs, speed=v, transient=transient))
        try:
            env = gym.make(env_id, **kw, speed=v)
        except (TypeError, ValueError) as exc:
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            options = {**s.env_kwargs, **({"events": list(s.events)} if s.events else {})}
            raise ValueError(f"scenario {name!r}: {env_id} refuses its options {options} ({reason})") from None
        veh = env.unwrapped.config.vehicle
        wheelbase = veh.wheelbase if hasattr(veh, "wheelbase") else float(veh.delays.max())   # the family's
        env.close()
        try:
            check_events_recorded(kw.get("events", ()), v, transient, duration, wheelbase)
        except ValueError as exc:
            raise ValueError(f"scenario {name!r}: {exc}") from None
        if not s.events:
            break                  # the options do not depend on the speed
