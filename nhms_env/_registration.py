"""Gymnasium registration of the NHMS envs without importing Gymnasium (private).

``import nhms_env`` must leave ``gym.make("nhms_env/NHMS-v0")`` working, yet Gymnasium
costs a quarter of a second to import and Gymnasium 1.x loads no plugin entry points, so
registration has to come from nhms itself. :func:`register_when_gymnasium_loads` registers
at once if ``gymnasium.envs.registration`` is already imported, and otherwise hooks its
import: a one-shot finder on ``sys.meta_path`` wraps the loader of that one module so that
:func:`register_envs` runs right after the module body. The entry points are strings, so
registering imports none of the env modules either.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import sys
from collections.abc import Sequence
from types import ModuleType

ENV_IDS = ("nhms_env/NHMS-v0", "nhms_env/NHMSActiveDiagnosis-v0")
#: The same envs without the namespace (``gym.make("NHMS-v0")`` would otherwise fail with
#: Gymnasium's NameNotFound, which does not look into other namespaces). Kept only if no
#: other package registered the name first.
ALIASES = {"NHMS-v0": ENV_IDS[0], "NHMSActiveDiagnosis-v0": ENV_IDS[1]}
_ENTRY_POINTS = {
    ENV_IDS[0]: ("nhms_env.envs.nhms:NHMSEnv", "nhms_env.envs.vector:NHMSVectorEnv"),
    ENV_IDS[1]: (
        "nhms_env.envs.active_diagnosis:NHMSActiveDiagnosisEnv",
        "nhms_env.envs.active_vector:NHMSActiveDiagnosisVectorEnv",
    ),
}

_REGISTRATION = "gymnasium.envs.registration"


def register_envs() -> None:
    """Register the envs with Gymnasium (idempotent: already registered ids are kept).

    ``import nhms_env`` arranges this call for the moment Gymnasium is imported; calling it
    again is harmless.
    """
    from gymnasium.envs.registration import register, registry

    ids = {i: i for i in ENV_IDS} | ALIASES
    for env_id, target in ids.items():
        if env_id not in registry:
            entry, vector = _ENTRY_POINTS[target]
            register(id=env_id, entry_point=entry, vector_entry_point=vector)


class _RegisteringLoader(importlib.abc.Loader):
    """Runs the real loader of ``gymnasium.envs.registration``, then :func:`register_envs`."""

    def __init__(self, loader: importlib.abc.Loader) -> None:
        self._loader = loader

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType | None:
        return self._loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        self._loader.exec_module(module)
        register_envs()


class _RegistrationHook(importlib.abc.MetaPathFinder):
    """Finds ``gymnasium.envs.registration`` through the other finders and wraps its loader."""

    def find_spec(
        self,
        fullname: str,
        path: Sequence[str] | None,
        target: ModuleType | None = None,
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname != _REGISTRATION:
            return None
        _remove_hook()
        for finder in sys.meta_path:
            find = getattr(finder, "find_spec", None)
            spec = None if find is None else find(fullname, path, target)
            if spec is not None:
                if spec.loader is not None:
                    spec.loader = _RegisteringLoader(spec.loader)
                return spec
        return None


def _remove_hook() -> None:
    sys.meta_path[:] = [f for f in sys.meta_path if not isinstance(f, _RegistrationHook)]


def register_when_gymnasium_loads() -> None:
    """Register now if Gymnasium's registry is loaded, else as soon as it is imported."""
    if _REGISTRATION in sys.modules:
        register_envs()
    elif not any(isinstance(f, _RegistrationHook) for f in sys.meta_path):
        sys.meta_path.insert(0, _RegistrationHook())
