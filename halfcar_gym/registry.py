"""The policy registry: name -> how to build the policy and the environment it was made for.

Packages add policies through the entry-point group :data:`ENTRY_POINT_GROUP`, the way
gymnasium plugins add environments.  An entry point names a function that returns an iterable
of :class:`PolicySpec`; the project's own reference controllers (``halfcar_gym.baselines``) and
learned policies (``halfcar_gym.agents``) are registered this way, so the benchmark and the CLI
know no policy package by name::

    [project.entry-points."halfcar_gym.policies"]
    mypolicies = "mypackage.policies:policy_specs"

Nothing is imported until :func:`specs` is first called; a factory imports its policy's code only
when the policy is built.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from typing import Any

__all__ = ["ENTRY_POINT_GROUP", "RESOLVER_GROUP", "PolicySpec", "MissingExtraError", "specs", "spec", "names",
           "not_installed", "make", "register", "check_env"]

ENTRY_POINT_GROUP = "halfcar_gym.policies"
#: entry points naming a function ``resolve(name) -> PolicySpec | None`` for names outside the
#: registry (the learned policies resolve a training output folder this way)
RESOLVER_GROUP = "halfcar_gym.policy_resolvers"


class MissingExtraError(ImportError):
    """A policy whose modules are not installed; the message names the extra that installs them."""


@dataclass(frozen=True)
class PolicySpec:
    """How to build policy ``name`` and the environment it was made for.

    ``factory(env, **kwargs)`` returns the policy for ``env``, an environment made by
    :meth:`make_env` (or one with the same observation layout and control period).
    ``check(env)``, if given, raises ValueError for an environment the policy cannot drive (a
    reference controller that adapts to any preview, say); without it the environment must have
    exactly the observation layout and control period of :meth:`make_env`'s (:func:`check_env`).
    ``requires`` names the modules building the policy needs beyond the core (``("torch",
    "stable_baselines3")`` for a network), installed by the package's extra ``extra``;
    :meth:`missing` says which are not installed.
    ``digest()``, if given, returns a hash of the policy's stored files (learned policies), so
    that stored benchmark results are recomputed when the policy changes.
    """

    name: str
    factory: Callable[..., Any]
    env_id: str
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    summary: str = ""
    source: str = ""
    check: Callable[[Any], None] | None = None
    requires: tuple[str, ...] = ()
    digest: Callable[[], str | None] | None = None
    extra: str = "rl"

    def make_env(self, **overrides):
        """The policy's own environment (``gymnasium.make(env_id, **env_kwargs, **overrides)``)."""
        import gymnasium as gym

        import halfcar_gym  # noqa: F401  (registers the environments)

        return gym.make(self.env_id, **{**self.env_kwargs, **overrides})

    def missing(self) -> tuple[str, ...]:
        """The modules of :attr:`requires` that are not installed."""
        from importlib.util import find_spec

        return tuple(m for m in self.requires if find_spec(m) is None)

    def require(self) -> None:
        """:class:`MissingExtraError` naming the extra if a module of :attr:`requires` is missing."""
        missing = self.missing()
        if missing:
            raise MissingExtraError(f"{self.name!r} needs the [{self.extra}] extra ({', '.join(missing)} not "
                                    f'installed): pip install "halfcar-gym[{self.extra}]"', name=missing[0])

    def check_env(self, env) -> None:
        """ValueError unless the policy can drive ``env``."""
        (self.check or (lambda e: check_env(self, e)))(env)

    def make(self, env=None, **kwargs):
        """The policy for ``env`` (default: a new :meth:`make_env`), checked against it;
        :class:`MissingExtraError` if its modules are not installed."""
        self.require()
        own = env is None
        env = self.make_env() if own else env
        try:
            if not own:
                self.check_env(env)
            return self.factory(env, **kwargs)
        finally:
            if own:
                env.close()


_SPECS: dict[str, PolicySpec] | None = None
_EXTRA: dict[str, PolicySpec] = {}


def register(spec_: PolicySpec) -> None:
    """Add a policy at run time (in addition to the entry points); a name may be given once."""
    if spec_.name in specs():
        raise ValueError(f"policy name {spec_.name!r} is already registered (by {specs()[spec_.name].source})")
    _EXTRA[spec_.name] = spec_
    _SPECS[spec_.name] = spec_


def specs() -> dict[str, PolicySpec]:
    """Every registered policy, name -> spec, in entry-point order."""
    global _SPECS
    if _SPECS is None:
        found: dict[str, PolicySpec] = {}
        for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=_order):
            try:
                provided: Iterable[PolicySpec] = ep.load()()
            except ImportError as exc:           # e.g. the learned policies without the [rl] extra
                warnings.warn(f"policies of entry point {ep.name!r} unavailable: {exc}", stacklevel=2)
                continue
            for s in provided:
                if s.name in found:
                    raise ValueError(f"policy name {s.name!r} registered twice ({found[s.name].source}, {ep.value})")
                found[s.name] = s
        _SPECS = {**found, **_EXTRA}
    return _SPECS


def _order(ep) -> tuple[int, str]:
    """The project's own groups first (baselines, then agents), then plugins by name."""
    own = {"baselines": 0, "agents": 1}
    return own.get(ep.name, 2), ep.name


def names() -> tuple[str, ...]:
    """Registered policy names, those that cannot be built here among them (:func:`not_installed`)."""
    return tuple(specs())


def not_installed() -> dict[str, str]:
    """The registered policies whose modules are not installed: name -> the extra that installs
    them (``pip install "halfcar-gym[<extra>]"``)."""
    return {n: s.extra for n, s in specs().items() if s.missing()}


def spec(name: str) -> PolicySpec:
    """The spec of policy ``name`` (a registered name, or one a resolver knows, such as a
    training output folder); ValueError listing the names if there is none."""
    if name in specs():
        return specs()[name]
    for ep in sorted(entry_points(group=RESOLVER_GROUP), key=_order):
        try:
            found = ep.load()(name)
        except ImportError:
            continue
        if found is not None:
            return found
    raise ValueError(f"policy must be one of {names()} or a policy folder, got {name!r}")


def make(name: str, env=None, **kwargs):
    """Policy ``name`` for ``env`` (default: its own environment); :class:`MissingExtraError`
    naming the extra if its modules are not installed."""
    return spec(name).make(env, **kwargs)


def check_env(policy_or_spec, env) -> None:
    """ValueError unless ``env`` has the car model, observation layout and control period of the
    environment the policy was made for (``policy_or_spec.make_env()``)."""
    from halfcar_gym.envs.config import env_config
    from halfcar_gym.envs.family import family_env_config, observation_keys
    from halfcar_gym.envs.observation import observation_entries

    ref_env = policy_or_spec.make_env()
    name = getattr(policy_or_spec, "name", type(policy_or_spec).__name__)
    try:
        fam_want = family_env_config(ref_env)
        want = fam_want or env_config(ref_env)
    finally:
        ref_env.close()
    fam_got = family_env_config(env)
    if fam_want is not None or fam_got is not None:      # a quarter or full car on either side
        what = [c.vehicle.name if c is not None else "half car" for c in (fam_want, fam_got)]
        if what[0] != what[1] or fam_want.model != fam_got.model:
            raise ValueError(f"policy {name!r} drives the {what[0]}, the env is the {what[1]}")
        if observation_keys(fam_got) != observation_keys(fam_want):
            raise ValueError(f"policy {name!r} reads the observation {observation_keys(fam_want)}, the env gives "
                             f"{observation_keys(fam_got)}; make the env with the policy's make_env()")
        return
    got = env_config(env)
    if got.model != want.model:
        raise ValueError(f"policy {name!r} drives the {want.model} car, the env is {got.model}")
    if got.control_period != want.control_period:
        raise ValueError(f"policy {name!r} decides every {want.control_period * 1e3:g} ms "
                         f"(control_period), the env every {got.control_period * 1e3:g} ms")
    have = [e.name for e in observation_entries(got)]
    need = [e.name for e in observation_entries(want)]
    if have != need:
        diff = next((i for i, (a, b) in enumerate(zip(have, need)) if a != b), min(len(have), len(need)))
        raise ValueError(f"policy {name!r} reads a {len(need)}-entry observation, the env gives {len(have)} "
                         f"entries (first difference at index {diff}: env {have[diff:diff + 1]}, "
                         f"policy {need[diff:diff + 1]}); make the env with the policy's make_env()")
