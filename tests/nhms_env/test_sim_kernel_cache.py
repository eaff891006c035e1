"""The simulator's and the envs' cached kernels are keyed by the sources they compile in."""

from __future__ import annotations

from detectors import _kernels as kc
from nhms_env import _integrator, _schedule, model
from nhms_env.envs import _kernels as env_kernels


def test_integrator_and_env_kernels_carry_their_dependencies_digest() -> None:
    for module, sources in (
        (_integrator, (_integrator, model, _schedule)),
        (env_kernels, (env_kernels, _integrator, model, _schedule)),
    ):
        files = kc.kernel_cache_files((module,))
        # if numba moves its cache objects this fails instead of letting a cached caller run
        # stale machine code after model.py or the integrator changed
        assert len(files) >= 4
        digest = kc._digest(sources)
        for f in files:
            assert isinstance(f._source_stamp, tuple) and f._source_stamp[1] == digest
