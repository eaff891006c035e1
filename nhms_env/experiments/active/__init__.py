"""Active-diagnosis policies compared at equal energy: the job behind ``nhms active``.

Every policy (a spec of :func:`nhms_env.envs.make_policy`: a built-in name, ``module:Class``,
an entry point of ``nhms.policies``, ``sb3:PATH.zip``) runs the same stratified episodes of
NHMSActiveDiagnosis-v0 (paired: the same fault, onset, true plant and noise per seed) within
the energy budget, through :func:`nhms_env.envs.run_episodes`. Results do not depend on
chunking, worker count or backend: the detector benchmark's backends run the chunks (this
process, local processes or a Dask cluster) and its checkpoint rules keep the finished ones
when the workers are lost (``resume=True``).

The modules, one job each:

``_config``
    :class:`ActiveConfig`: the settings, the env arguments, the seeds and the tasks;
``_chunk``
    one policy over a slice of the episodes (the task a worker runs);
``_checkpoint``
    finished chunks kept for ``resume``;
``_tables`` / ``_result``
    policies, McNemar pairs, confusion, reliability / :class:`ActiveResult` (figures, files);
``_run``
    :func:`run_active`, which ties them together.
"""

from ._config import DEFAULT_NUISANCE, ActiveConfig
from ._result import ActiveResult
from ._run import run_active
from ._tables import POLICY_COLUMNS

__all__ = ["DEFAULT_NUISANCE", "POLICY_COLUMNS", "ActiveConfig", "ActiveResult", "run_active"]
