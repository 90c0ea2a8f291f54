"""Named test conditions of the robustness benchmark (``halfcar-gym benchmark --scenario NAME``).

A scenario is a name, a one-line description and environment options merged into every
policy's own environment options (:func:`scenario_env_kwargs`), so every policy meets the same
condition on the same roads: the roads are seeded as in the nominal benchmark
(:func:`halfcar_gym.physics.road.road_seeds`), so a scenario's cell pairs road by road with the
policy's ``nominal`` cell.  The road events (``speed-hump``, ``pothole``) lie 30 m from the front
wheel's start on top of the random road (:mod:`halfcar_gym.physics.obstacles`, default sizes):
the front wheel meets them after 30 m / V, the rear one a wheelbase later.  A scenario whose
options the installed environments do not accept fails with an error naming it
(:func:`check_scenario`).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any

__all__ = ["NOMINAL", "SCENARIOS", "Scenario", "check_scenario", "scenario", "scenario_env_kwargs"]

NOMINAL = "nominal"


@dataclass(frozen=True)
class Scenario:
    """A test condition: environment options merged into every policy's (``env_kwargs``)."""

    name: str
    description: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def events(self) -> tuple:
        """The road events of the scenario (objects of :mod:`halfcar_gym.physics.obstacles`)."""
        from halfcar_gym.physics.obstacles import make_event

        return tuple(make_event(e) for e in self.env_kwargs.get("events", ()))


SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario(NOMINAL, "the paper's world: stationary random road, exact model, perfect sensors", {}),
    Scenario("speed-hump", "a speed hump (default size) 30 m ahead on the random road",
             {"events": [{"kind": "hump", "at": 30.0}]}),
    Scenario("pothole", "a pothole (default size) 30 m ahead on the random road",
             {"events": [{"kind": "pothole", "at": 30.0}]}),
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


def scenario_env_kwargs(name: str, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """A policy's environment options with scenario ``name``'s merged in (the scenario's win)."""
    return {**env_kwargs, **copy.deepcopy(scenario(name).env_kwargs)}


def check_scenario(name: str, env_id: str, env_kwargs: dict[str, Any]) -> None:
    """ValueError (one line, naming the scenario) if the environment ``env_id`` refuses the options
    of scenario ``name`` on top of ``env_kwargs``."""
    import gymnasium as gym

    import halfcar_gym  # noqa: F401  (registers the environments)

    s = scenario(name)
    try:
        gym.make(env_id, **scenario_env_kwargs(name, env_kwargs)).close()
    except (TypeError, ValueError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ValueError(f"scenario {name!r}: {env_id} refuses its options {s.env_kwargs} ({reason})") from None
