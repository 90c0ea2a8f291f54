"""Reference policies for the half-car environments, one interface for all.

They reach users through the policy registry: ``halfcar_gym.registry.make(name, env, **kw)``
builds one for ``env`` (a single, wrapped or vector ``HalfCarMR-v0`` / ``HalfCarActive-v0``, and for
the policies that drive every vehicle ``QuarterCarMR-v0`` / ``FullCarMR-v0`` too),
checked against it (:func:`supports`); this package registers them (:func:`policy_specs`), and
:func:`support_matrix` says where each runs.  Every policy has ``reset()``,
``act(observation) -> action`` (normalised to [-1, 1]) and the stable-baselines3-like
``predict(observation, state=None, episode_start=None, deterministic=True)`` for batches.
Policies read everything (speed, road samples) from the observation.

=========================  =====================  =========================================
name                       environment            law
=========================  =====================  =========================================
soft                       HalfCarMR-v0           0 A (passive, the paper's case a)
hard                       HalfCarMR-v0           I_max
hinf-equivalent            HalfCarMR-v0           H-infinity mean-square-equivalent currents, P_D = 0
hinf-equivalent-preview    HalfCarMR-v0           the same with P_D = 5 m
el-optimal                 HalfCarMR-v0           constant currents minimising linearized J
skyhook                    HalfCarMR-v0           on-off skyhook
skyhook-continuous         HalfCarMR-v0           skyhook, current proportional to the body speed
groundhook                 HalfCarMR-v0           on-off groundhook
hybrid                     HalfCarMR-v0           blended skyhook-groundhook (alpha = 0.5)
clipped-optimal            HalfCarMR-v0 (meas.)   Dyke's law tracking the H-infinity preview force
mpc-preview                HalfCarMR-v0           receding-horizon Eq. (26) with the road preview, damper band
mpc                        HalfCarMR-v0           the same with the road's conditional mean, no look-ahead
hinf-active                HalfCarActive-v0       H-infinity limited state feedback, P_D = 0
hinf-active-preview        HalfCarActive-v0       the same with P_D = 5 m (needs preview samples)
=========================  =====================  =========================================
"""

from __future__ import annotations

from halfcar_gym import ACTIVE_ENV, FULL_ACTIVE_ENV, FULL_MR_ENV, MR_ENV, QUARTER_ACTIVE_ENV, QUARTER_MR_ENV
from halfcar_gym.envs.family import family_env_config

from .active import HinfActive, HinfActivePreview
from .base import Policy, env_config
from .classical import ContinuousSkyhook, Groundhook, Hybrid, Skyhook
from .clipped import ClippedOptimal
from .equivalent import ELOptimal, HinfEquivalent, HinfEquivalentPreview
from .mpc import MPC, MPCPreview
from .passive import Hard, Soft

__all__ = ["support_matrix", "supports", "models_of", "policy_specs", "Policy"]

MR, ACTIVE = MR_ENV, ACTIVE_ENV

#: name -> class of every reference controller (built through halfcar_gym.registry.make)
_CLASSES: dict[str, type[Policy]] = {
    "soft": Soft,
    "hard": Hard,
    "hinf-equivalent": HinfEquivalent,
    "hinf-equivalent-preview": HinfEquivalentPreview,
    "el-optimal": ELOptimal,
    "skyhook": Skyhook,
    "skyhook-continuous": ContinuousSkyhook,
    "groundhook": Groundhook,
    "hybrid": Hybrid,
    "clipped-optimal": ClippedOptimal,
    "mpc-preview": MPCPreview,
    "mpc": MPC,
    "hinf-active": HinfActive,
    "hinf-active-preview": HinfActivePreview,
}


#: the family's environments by vehicle and model
_FAMILY_ENVS = (("quarter", "semi-active", QUARTER_MR_ENV), ("full", "semi-active", FULL_MR_ENV),
                ("quarter", "active", QUARTER_ACTIVE_ENV), ("full", "active", FULL_ACTIVE_ENV))


def support_matrix() -> dict[str, dict[str, str]]:
    """name -> {env id: requirement} for the environments each policy runs on.

    The requirement is "any" or the observation / preview the policy needs.
    """
    out: dict[str, dict[str, str]] = {}
    for name, cls in _CLASSES.items():
        env = MR if "semi-active" in cls.models else ACTIVE
        req = []
        if cls.observations != ("measured", "full"):
            req.append(f"observation={'/'.join(cls.observations)}")
        if cls.needs_preview:
            req.append("preview_distance > 0")
        out[name] = {env: ", ".join(req) or "any"}
        for kind, model, family_env in _FAMILY_ENVS:
            if kind in cls.vehicles and model in cls.models:
                out[name][family_env] = "preview_distance > 0" if cls.needs_preview else "any"
    return out


def supports(name: str, env) -> bool:
    """Whether policy ``name`` runs on ``env`` (model, observation kind and preview)."""
    cls = _cls(name)
    fam = family_env_config(env)
    if fam is not None:
        kind = "quarter" if fam.vehicle.body_dofs == 1 else "full"
        return kind in cls.vehicles and fam.model in cls.models and (bool(fam.preview) or not cls.needs_preview)
    cfg = env_config(env)
    return (cfg.model in cls.models and cfg.observation in cls.observations
            and (bool(cfg.preview) or not cls.needs_preview))


def _cls(name: str) -> type[Policy]:
    try:
        return _CLASSES[name]
    except KeyError:
        raise ValueError(f"name must be one of {tuple(_CLASSES)}, got {name!r}") from None


def models_of(name: str) -> tuple[str, ...]:
    """The car models (``"semi-active"``, ``"active"``) reference controller ``name`` drives."""
    return tuple(_cls(name).models)


def _checker(name: str):
    def check(env) -> None:
        if not supports(name, env):
            fam = family_env_config(env)
            cfg = fam or env_config(env)
            where = "; ".join(f"{env_id} ({req} observation)" if req == "any" else f"{env_id} with {req}"
                              for env_id, req in support_matrix()[name].items())
            what = (f"the {fam.model} {fam.vehicle.name}" if fam is not None else
                    f"the {cfg.model} car, {cfg.observation} observation")
            raise ValueError(f"policy {name!r} runs on {where}; the env has {what} and {len(cfg.preview)} "
                             "preview points")
    return check


def policy_specs():
    """The reference controllers as :class:`halfcar_gym.registry.PolicySpec` (entry point of the
    group ``halfcar_gym.policies``): each made for its environment with the default options."""
    from halfcar_gym.registry import PolicySpec

    for name, cls in _CLASSES.items():
        env_id = next(iter(support_matrix()[name]))     # the environment it was made for: the first
        summary = (cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ else ""
        yield PolicySpec(name=name, factory=cls, env_id=env_id, summary=summary,
                         source="halfcar_gym.baselines", check=_checker(name))
