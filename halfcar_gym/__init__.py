"""halfcar-gym: nonlinear half car with MR dampers on a random road, as Gymnasium environments.

Importing the package registers the environments (string entry points: nothing heavy is
imported until ``gymnasium.make``):

* ``halfcar_gym/HalfCarMR-v0``: semi-active car, two MR damper currents as actions;
* ``halfcar_gym/HalfCarActive-v0``: active car, two actuator forces as actions.

Both have a native vector environment for ``gymnasium.make_vec(...,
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

_ENVS = {
    MR_ENV: ("halfcar_mr:HalfCarMREnv", "vector:HalfCarMRVectorEnv"),
    ACTIVE_ENV: ("halfcar_active:HalfCarActiveEnv", "vector:HalfCarActiveVectorEnv"),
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
