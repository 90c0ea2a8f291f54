"""halfcar-gym: nonlinear half car with MR dampers on a random road, as Gymnasium environments.

Importing the package registers the environments (string entry points: nothing heavy is
imported until ``gymnasium.make``):

* ``halfcar_gym/HalfCarMR-v0``: semi-active car, two MR damper currents as actions;
* ``halfcar_gym/HalfCarActive-v0``: active car, two actuator forces as actions;
* ``halfcar_gym/QuarterCarMR-v0`` / ``QuarterCarActive-v0``: the quarter car (one corner, heave);
* ``halfcar_gym/FullCarMR-v0`` / ``FullCarActive-v0``: the full car (four corners, heave, pitch,
  roll, two wheel tracks).

Each has a native vector environment for ``gymnasium.make_vec(...,
vectorization_mode="vector_entry_point")``.
"""

from __future__ import annotations

from gymnasium.envs import registration as _gym_registration

__version__ = "0.1.0"

#: Episode length of the registered environments [control steps]: 10 s at the default control
#: period (halfcar_gym.physics.params.CONTROL_PERIOD, 5 ms).  Defined here only, so that the root
#: stays free of project imports; the environments and the evaluation import it from here.
MAX_EPISODE_STEPS = 2000

#: the registered environments' ids, the one place they are written
MR_ENV = "halfcar_gym/HalfCarMR-v0"
ACTIVE_ENV = "halfcar_gym/HalfCarActive-v0"
QUARTER_MR_ENV = "halfcar_gym/QuarterCarMR-v0"
QUARTER_ACTIVE_ENV = "halfcar_gym/QuarterCarActive-v0"
FULL_MR_ENV = "halfcar_gym/FullCarMR-v0"
FULL_ACTIVE_ENV = "halfcar_gym/FullCarActive-v0"

_ENVS = {
    MR_ENV: ("halfcar_mr:HalfCarMREnv", "vector:HalfCarMRVectorEnv"),
    ACTIVE_ENV: ("halfcar_active:HalfCarActiveEnv", "vector:HalfCarActiveVectorEnv"),
    QUARTER_MR_ENV: ("family:QuarterCarMREnv", "family:QuarterCarMRVectorEnv"),
    QUARTER_ACTIVE_ENV: ("family:QuarterCarActiveEnv", "family:QuarterCarActiveVectorEnv"),
    FULL_MR_ENV: ("family:FullCarMREnv", "family:FullCarMRVectorEnv"),
    FULL_ACTIVE_ENV: ("family:FullCarActiveEnv", "family:FullCarActiveVectorEnv"),
}

for _id, (_single, _vector) in _ENVS.items():
    if _id not in _gym_registration.registry:
        _gym_registration.register(
            id=_id,
            entry_point=f"halfcar_gym.envs.{_single}",
            vector_entry_point=f"halfcar_gym.envs.{_vector}",
            # truncation is handled by the TimeLimit wrapper (single) / the vector env itself
            max_episode_steps=MAX_EPISODE_STEPS,
        )

ENV_IDS: tuple[str, ...] = tuple(_ENVS)
#: the paper's half car, the environments with every world option
HALF_CAR_ENV_IDS: tuple[str, ...] = (MR_ENV, ACTIVE_ENV)
#: the quarter and the full car (:mod:`halfcar_gym.envs.family`)
FAMILY_ENV_IDS: tuple[str, ...] = (QUARTER_MR_ENV, QUARTER_ACTIVE_ENV, FULL_MR_ENV, FULL_ACTIVE_ENV)
