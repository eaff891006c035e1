"""A registry of perturbation-policy factories: one way for every tool to name and build one.

``nhms active`` and :func:`nhms_env.experiments.active.run_active` build policies from a
*spec* string, resolved in this order (as :mod:`detectors.registry` resolves detectors):

1. a name registered with :func:`register_policy` (built-ins: ``passive``, ``random``,
   ``sinusoid``, ``prbs``, ``pulsed``, ``designed``, ``adaptive``);
2. ``"sb3:PATH.zip"``: a saved Stable-Baselines3 model (PPO, A2C, SAC, TD3 or DDPG, tried in
   that order; optional extra ``nhms[rl]``), wrapped in :class:`~nhms_env.envs.sb3.SB3Policy`
   (deterministic, capped at the budget), or, for a model saved from
   :func:`~nhms_env.envs.sb3.train_recipe`, in its
   :class:`~nhms_env.envs.sb3.PulseSchedulePolicy` at the run's budget;
3. ``"package.module:Name"``: ``Name`` is imported from the module;
4. a name published by an installed distribution in the entry-point group ``nhms.policies``
   (``[project.entry-points."nhms.policies"] mine = "mypkg.policies:MyPolicy"``).

A factory is called as ``factory(energy=E, **params)``, with ``E`` the energy budget (mean
0.5 ||a||^2 of the normalised action per step over the episode), and must return an object
with ``act(obs, k) -> action`` (two numbers in [-1, 1]) and, optionally, ``reset(seed)``:
typically a subclass of :class:`~nhms_env.envs.Policy`. Names match exactly.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = [
    "POLICY_ENTRY_POINT_GROUP",
    "make_policy",
    "policy_names",
    "register_policy",
    "resolve_policy",
    "unregister_policy",
]

#: Entry-point group in which installed packages publish policy factories.
POLICY_ENTRY_POINT_GROUP = "nhms.policies"

_SB3_ALGORITHMS = ("PPO", "A2C", "SAC", "TD3", "DDPG")


def _passive(energy: float) -> Any:
    from .policies import PassivePolicy

    return PassivePolicy()


def _random(energy: float) -> Any:
    from .policies import GaussianPolicy

    return GaussianPolicy(math.sqrt(energy))


def _sinusoid(energy: float) -> Any:
    from .design import sinusoid_at

    return sinusoid_at(energy, 0.5, (3.0, 2.0))


def _prbs(energy: float) -> Any:
    from .policies import PRBSPolicy

    return PRBSPolicy(min(1.0, math.sqrt(energy)), 50)


def _pulsed(energy: float) -> Any:
    from .pulsed import pulsed_at

    return pulsed_at(energy)


@functools.lru_cache(maxsize=16)
def _designed_at(energy: float) -> Any:
    from .design import design_input

    return design_input(energy).policy


def _designed(energy: float) -> Any:
    import copy

    return copy.deepcopy(_designed_at(float(energy)))


def _adaptive(energy: float, latest_onset: float = 0.5) -> Any:
    from .adaptive import AdaptiveDesignPolicy

    # the narrowest pulse of at least 5 steps within amplitude 1, as pulsed_at chooses
    share = max(AdaptiveDesignPolicy.pulse_share, AdaptiveDesignPolicy.late_share)
    width = max(5, math.ceil(share * energy * 1000 - 1e-9))
    return AdaptiveDesignPolicy(energy, pulse_width=width, latest_onset=latest_onset)


_BUILTINS: dict[str, Callable[..., Any]] = {
    "passive": _passive,
    "random": _random,
    "sinusoid": _sinusoid,
    "prbs": _prbs,
    "pulsed": _pulsed,
    "designed": _designed,
    "adaptive": _adaptive,
}


class _SB3Factory:
    """Loads ``path`` (a saved SB3 model) and wraps it, capped at the budget."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __call__(self, energy: float, *, deterministic: bool = True, horizon: int = 1000) -> Any:
        try:
            import stable_baselines3 as sb3

            from .sb3 import SB3Policy
        except ImportError as exc:
            raise ValueError(
                f"policy spec 'sb3:{self.path}' needs stable-baselines3 ({exc}); install the "
                "optional extra: pip install 'nhms[rl]'"
            ) from None
        errors = []
        for name in _SB3_ALGORITHMS:
            try:
                model = getattr(sb3, name).load(self.path, device="cpu")
            except Exception as exc:  # the wrong algorithm fails in many ways; try the next
                errors.append(f"{name}: {type(exc).__name__}")
                continue
            recipe = getattr(model, "nhms_recipe", None)  # saved by sb3.train_recipe
            if isinstance(recipe, dict):
                from .sb3 import PulseSchedulePolicy

                kw = recipe | {"energy": energy, "horizon": horizon}
                return PulseSchedulePolicy(model, deterministic=deterministic, **kw)
            return SB3Policy(model, deterministic=deterministic, energy=energy, horizon=horizon)
        raise ValueError(
            f"policy spec 'sb3:{self.path}': not a saved model of {', '.join(_SB3_ALGORITHMS)} "
            f"({'; '.join(errors)})"
        )


def _sb3(spec: str) -> Callable[..., Any]:
    path = spec[len("sb3:") :]
    if not path.endswith(".zip") or not Path(path).expanduser().is_file():
        raise ValueError(f"policy spec {spec!r}: give an existing saved SB3 model, 'sb3:PATH.zip'")
    return _SB3Factory(str(Path(path).expanduser()))


def _registry() -> Any:
    global _POLICIES
    if _POLICIES is None:
        from detectors.registry import Registry

        _POLICIES = Registry(
            "policy",
            POLICY_ENTRY_POINT_GROUP,
            _BUILTINS,
            prefixes={"sb3:": _sb3},
            forms="'package.module:Name' or 'sb3:PATH.zip'",
        )
    return _POLICIES


_POLICIES: Any = None  # detectors.registry.Registry, built on first use (detectors loads lazily)


def register_policy(name: str, factory: Callable[..., Any], *, replace: bool = False) -> None:
    """Register ``factory`` (called as ``factory(energy=E, **params)``) as ``name``.

    Raises
    ------
    ValueError
        If ``name`` is not an identifier-like string, ``factory`` is not callable, or the
        name is taken and ``replace`` is False.
    """
    _registry().register(name, factory, replace=replace)


def unregister_policy(name: str) -> None:
    """Remove a registered name (built-ins included); unknown names raise ValueError."""
    _registry().unregister(name)


def policy_names() -> tuple[str, ...]:
    """Registered names and installed entry-point names, sorted."""
    return tuple(_registry().names())


def resolve_policy(spec: str) -> Callable[..., Any]:
    """The factory a spec names (see the module docstring).

    Raises
    ------
    ValueError
        If the spec is not a string, names nothing known, or cannot be imported; the message
        names the spec and what is allowed.
    """
    return _registry().resolve(spec)


def build_policy(spec: str, factory: Callable[..., Any], energy: float, **params: Any) -> Any:
    """``factory(energy=energy, **params)``, checked to be a policy (errors name ``spec``)."""
    try:
        pol = factory(energy=energy, **params)
    except ValueError as exc:
        raise ValueError(f"policy {spec!r} at energy {energy:g}: {exc}") from None
    except Exception as exc:  # a user's factory can fail in any way: one line naming it
        raise ValueError(
            f"policy {spec!r} could not be built with energy={energy:g}"
            f"{', ' + str(params) if params else ''} ({type(exc).__name__}: {exc}); a policy "
            "factory is called as factory(energy=E, **params)"
        ) from None
    if isinstance(pol, type) or not callable(getattr(pol, "act", None)):
        raise ValueError(
            f"policy {spec!r} built a {type(pol).__name__}, which has no act(obs, k) method "
            "(subclass nhms_env.envs.Policy)"
        )
    return pol


def make_policy(spec: str, *, energy: float, **params: Any) -> Any:
    """Build the policy a spec names at energy budget ``energy`` with parameters ``params``.

    Parameters
    ----------
    spec : str
        See the module docstring.
    energy : float
        Energy budget, mean 0.5 ||a||^2 of the normalised action per step, >= 0.

    Raises
    ------
    ValueError
        If the spec cannot be resolved, ``energy`` is not a finite number >= 0, the factory
        fails or what it returns has no ``act``.
    """
    from .._validate import real_number

    e = real_number("energy", energy)
    if e < 0:
        raise ValueError(f"energy must be >= 0 (mean 0.5 ||a||^2 per step), got {energy!r}")
    return build_policy(spec, resolve_policy(spec), e, **params)
