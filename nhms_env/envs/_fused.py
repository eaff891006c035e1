"""One compiled call per step of a single active env (a batch of one episode).

:meth:`ActiveBatch.step` for ``n`` episodes makes a dozen Python-level calls per step (budget,
plant, bank commands, bank integration, the isolator's bookkeeping, posterior, decision,
rewards and observation rows), each with its own argument typing and unboxing and Python
around it: for one episode that overhead was about as large as the compiled work (~190 of
~400 us a step, load ~4.5). :class:`SingleStep` makes the same calls, in the same order and
on the same arrays, from inside one compiled function (:func:`step_all`), whose arguments are
bound once (and again when a reset, a replay or a longer history rebinds one of the arrays:
their identities are compared at every step) and typed once per binding
(:func:`entry_point`). Only what was Python before stays Python:
the rebuild (re-linearisation and replay, :mod:`._rebuild`), the plant's ground-truth
refresh at fault events and the noise-block refill, and the error paths (which re-raise the
errors of the step-by-step code, with its messages).

Every kernel called here is the one the step-by-step path calls, with the same argument
types, so no new specialisation of those kernels is compiled; results are bit for bit those
of :meth:`ActiveBatch.step` (tests/nhms_env/envs/test_fused_step.py).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numba
import numpy as np

from .. import _integrator as _ig
from .._runner import ATOL as _BANK_ATOL
from .._runner import RTOL as _BANK_RTOL
from .._runner import raise_failure
from .._sim_inputs import SUPPLY_LIMIT, VALVE_LIMIT
from ..simulator import ATOL, RTOL, _raise_failure
from . import _evidence as ev
from . import _iso_kernels as ik
from . import _iso_step_kernels as sk
from . import _kernels as _k
from ._active_core import _budget_kernel, _finish
from ._rebuild import SENSOR_CHANNEL, SIM_INDEX
from .batch_isolator import _RECENTRE, _RELIN, _TIE_RTOL, BLOCK
from .nhms import check_action

if TYPE_CHECKING:
    from ._active_core import ActiveBatch

__all__ = ["SingleStep"]

_FLOATS = (np.dtype(np.float32), np.dtype(np.float64))

#: return codes of :func:`step_all`
DONE, PLANT_FAILED, BAD_COMMAND, BANK_FAILED, REBUILD, NAN_ACTION = 0, 1, 2, 3, 4, 5


@numba.njit(cache=True)
def _back(post, dec_args, fin, mask, kcopy, n_samples, block):
    """Posterior, sequential decision, step count and rewards/observation rows."""
    (
        E, be, A, b1, b2, a11, a12, a22, c1, c2, Lee, Le1, Le2, L11, L12, L22, LeS, LSS, LS1,
        LS2, bbe, bA, bb1, bb2, ba11, ba12, ba22, bc1, bc2, centre, p0_inv, grids, gsize,
        spacing, usable, temperature, log_w, log_prior, evidence_error, chi2_upper, M, dhat,
        theta_hat, temper, disp, rho, vt, lbf, belief,
    ) = post  # fmt: skip
    used = n_samples.max() // block + 1
    ik.posterior_serial(
        E, be, A, b1, b2, a11, a12, a22, c1, c2, Lee, Le1, Le2, L11, L12, L22, LeS, LSS, LS1,
        LS2, bbe, bA, bb1, bb2, ba11, ba12, ba22, bc1, bc2, used, centre, p0_inv, grids, gsize,
        spacing, usable, n_samples, temperature, log_w, log_prior, evidence_error, chi2_upper,
        M, dhat, theta_hat, temper, disp, rho, vt, lbf, belief,
    )  # fmt: skip
    detected, confidence, min_dwell, tie_rtol, dec, dwell, dwell_h, iso_step, isolated = dec_args
    sk.decide(
        mask, belief, kcopy, detected, confidence, min_dwell, tie_rtol, dec, dwell, dwell_h,
        iso_step, isolated,
    )  # fmt: skip
    (
        truth, rewards, k, horizon, info_weight, correct_reward, gamma, h_prev, phi_prev,
        plant_obs, energy, budget, obs, r, off, scale, o,
    ) = fin  # fmt: skip
    for i in range(k.shape[0]):
        k[i] += 1
    _finish(
        belief, dec, truth, rewards, k, horizon, info_weight, correct_reward, gamma, h_prev,
        phi_prev, plant_obs, energy, budget, obs, r,
    )  # fmt: skip
    # episode 0's observation, normalised as NHMSActiveDiagnosisEnv._observation does
    for c in range(o.shape[0]):
        o[c] = (obs[0, c] - off[c]) / scale[c] if c < 4 else obs[0, c]


@numba.njit(cache=True)
def step_all(act, bud, plant, bank, obsv, post, dec_args, fin, out):
    """One step of every episode (the single env: one) in the order of
    :meth:`ActiveBatch.step`; returns :data:`DONE` or the code of what Python must do
    (``out[0]``: the failing row, or the number of episodes to rebuild). With ``out[1]`` = 1
    it resumes after the rebuild: posterior, decision, rewards and observation only (one
    kernel for both, so its callees are linked and optimised once)."""
    (
        mask, y, Y, steps, theta, kcopy, onset, sim_index, channel, c, N, S1, S2, yh, Nh, ch,
        w0, dsum, dn, fresh, detected, rebuilds, max_rebuilds, dec, e, nv, watch, dhat, M, cus,
        last_zero, onset_step, detection_step, cusum_k, cusum_h, alarmed, w, pe, pN, p1, p2,
        block, recentre_at, relin_after, todo,
    ) = obsv  # fmt: skip
    (
        v, s, n_samples, u_hist, R, valve_limit, supply_limit, u1, u2, bx, bk, bP, bseg_t,
        bseg_v, bnseg, bjseg, bh, dt, brtol, batol, bstatus, bfail_t, sx, sj, sh,
    ) = bank  # fmt: skip
    if out[1] == 0:
        for i in range(act.shape[0]):
            for c_ in range(act.shape[1]):
                if act[i, c_] != act[i, c_]:
                    return NAN_ACTION
        energy, budget, horizon = bud
        _budget_kernel(act, energy, budget, horizon)
        (
            cfg, pid, pobs, obs_low, obs_high, noise, npos, std, sf, pstate, pk, pP, pseg_t,
            pseg_v, pnseg, pjseg, ph, rtol, atol, pu, pa, rewards, pstatus, pfail_t, pnew,
        ) = plant  # fmt: skip
        r = _k.env_step_serial(
            act, cfg, pid, pobs, obs_low, obs_high, noise, npos, std, sf, pstate, pk, pP,
            pseg_t, pseg_v, pnseg, pjseg, ph, rtol, atol, pu, pa, rewards, pstatus, pfail_t,
            pnew,
        )  # fmt: skip
        if r >= 0:
            out[0] = r
            return PLANT_FAILED
        ok = sk.drive(v, s, n_samples, u_hist, R, valve_limit, supply_limit, u1, u2)
        if not ok:
            return BAD_COMMAND
        sx[:] = bx
        sj[:] = bjseg
        sh[:] = bh
        _ig.step_kernel_serial(
            bx, bk, u1, u2, bP, bseg_t, bseg_v, bnseg, bjseg, bh, dt, dt, brtol, batol,
            bstatus, bfail_t,
        )  # fmt: skip
        for j in range(bstatus.shape[0]):
            if bstatus[j] != 0:
                out[0] = j
                return BANK_FAILED
        for j in range(bk.shape[0]):
            bk[j] += 1
        (
            E, be, A, b1, b2, a11, a12, a22, c1, c2, Lee, Le1, Le2, L11, L12, L22, LeS, LSS,
            LS1, LS2, bbe, bA, bb1, bb2, ba11, ba12, ba22, bc1, bc2,
        ) = post[:29]  # fmt: skip
        kcopy[:] = n_samples
        m = sk.observe(
            mask, y, Y, steps, theta, kcopy, onset, sim_index, channel, c, N, S1, S2, yh, Nh,
            ch, w0, dsum, dn, fresh, detected, rebuilds, max_rebuilds, dec, e, nv, watch, dhat,
            M, cus, last_zero, onset_step, detection_step, cusum_k, cusum_h, alarmed, w, pe,
            pN, p1, p2, block, E, be, A, b1, b2, a11, a12, a22, c1, c2, Lee, Le1, Le2, L11,
            L12, L22, LeS, LSS, LS1, LS2, bbe, bA, bb1, bb2, ba11, ba12, ba22, bc1, bc2,
            n_samples, recentre_at, relin_after, todo,
        )  # fmt: skip
        if m:
            out[0] = m
            return REBUILD
    _back(post, dec_args, fin, mask, kcopy, n_samples, block)
    return DONE


def entry_point(dispatcher: Any, args: tuple[Any, ...]) -> Any:
    """The compiled function of ``dispatcher`` for the types of ``args`` (compiled or loaded
    from the cache if need be), to be called with these same objects.

    A dispatcher call works out the numba type of every argument on every call: for the 170
    leaves of :func:`step_all`'s arguments that was half the cost of the call (15 of 30 us on
    the loaded 2-core test machine). The bound arguments keep their types (the same objects,
    held by the caller), so their types are resolved once, here.
    """
    sig = tuple(numba.typeof(a) for a in args)
    try:
        cres = dispatcher.overloads.get(sig)
        if cres is None:
            dispatcher.compile(sig)
            cres = dispatcher.overloads[sig]
        return cres.entry_point
    except (AttributeError, KeyError):
        # numba's internals moved (numba is not pinned): the dispatcher itself is the same
        # function, only slower per call
        return dispatcher


class SingleStep:
    """:meth:`ActiveBatch.step` of a batch in one compiled call (see the module docstring).

    ``step(action)`` takes the raw action (any array-like the env accepts), returns
    ``(reward, terminated)`` of episode 0 and leaves the batch exactly as
    ``batch.step(check_action(action)[None])`` would.
    """

    def __init__(self, batch: ActiveBatch, off: np.ndarray, scale: np.ndarray) -> None:
        if batch.n != 1:
            raise ValueError(f"SingleStep steps a batch of one episode, got {batch.n}")
        self.b = batch
        self._off, self._scale = off, scale
        #: episode 0's observation after the last step, normalised by ``off``, ``scale``
        self.obs = np.zeros(batch.st.obs_size)
        self._act = np.zeros((batch.n, 2))
        self._out = np.zeros(2, dtype=np.int64)  # row or count; 1: resume after a rebuild
        self._r = np.zeros(batch.n)
        self._kcopy = np.zeros(batch.n, dtype=np.int64)
        R = batch.isolator.bank.R
        self._saved = (np.zeros((batch.n * R, 4)), np.zeros(batch.n * R, np.int64))
        self._saved_h = np.zeros(batch.n * R)
        self._args: tuple[Any, ...] | None = None
        self._guard: tuple[Any, ...] = ()
        self._quick: tuple[int, int] = (0, 0)

    def __getstate__(self) -> dict[str, Any]:
        # the bound arguments and the compiled entry point are rebuilt at the next step (a
        # pickled or copied env gets its own arrays)
        state = self.__dict__.copy()
        for key in ("_args", "_held", "_step_all"):
            state.pop(key, None)
        state["_guard"], state["_quick"] = (), (0, 0)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._args = None

    def _watched(self) -> tuple[int, ...]:
        """Identities of the objects a rebuild, a reset or a history growth may rebind (those
        bound are held by :attr:`_held`, so their identities cannot be reused)."""
        b = self.b
        iso = b.isolator
        ps, bs = b.plant.stepper, iso.bank.stepper
        return (
            id(b.plant._sf), id(ps._seg_t), id(ps._seg_v), id(bs._seg_t), id(bs._seg_v),
            id(bs.state), id(b.plant.obs), id(b.plant.u), id(iso._h), id(iso._blocks),
            id(iso.sums), id(iso._M),
        )  # fmt: skip

    def bind(self) -> None:
        """(Re)collect the arrays the compiled step works on."""
        b = self.b
        pl, iso, st = b.plant, b.isolator, b.st
        cfg = pl.cfg
        ps, bank = pl.stepper, iso.bank
        bs = bank.stepper
        s, bl = iso.sums, iso._blocks
        c, N, S1, S2 = iso._sig
        pe, pN, p1, p2 = iso._prev
        h = iso._h
        bud = (b.energy, -1.0 if st.energy_budget is None else float(st.energy_budget),
               st.horizon)  # fmt: skip
        plant = (
            pl._cfg, pl.pid, pl.obs, cfg.obs_low, cfg.obs_high, pl._noise, pl._npos, pl._std,
            pl._sf, ps.state, ps.k, ps.P, ps._seg_t, ps._seg_v, ps._nseg, ps._jseg, ps._h, RTOL,
            ATOL, pl.u, pl._a, pl.rewards, pl._status, pl._fail_t, pl._new,
        )  # fmt: skip
        u1, u2 = iso._u_rows
        sx, sj = self._saved
        bankt = (
            pl.u[:, 0], pl.u[:, 1], iso.n_samples, h["u"], bank.R, VALVE_LIMIT, SUPPLY_LIMIT,
            u1, u2, bs.state, bs.k, bs.P, bs._seg_t, bs._seg_v, bs._nseg, bs._jseg, bs._h,
            bs.dt, _BANK_RTOL, _BANK_ATOL, bs._status, bs._fail_t, sx, sj, self._saved_h,
        )  # fmt: skip
        obsv = (
            iso._all, pl.obs[:, :2], bs.state.reshape(iso.n, bank.R, 4), bank.steps,
            bank.theta, self._kcopy, bank.onset, SIM_INDEX, SENSOR_CHANNEL, c, N, S1, S2,
            h["y"], h["N"], h["c"], iso._w0, iso._dsum, iso._dn, iso._fresh, iso.detected,
            iso.rebuilds, iso.max_rebuilds, iso._dec, iso._e, iso._nv, iso._watch, iso._dhat,
            iso._M, iso._cus, iso._last_zero, iso.onset_step, iso.detection_step, iso.cusum[0],
            iso.cusum[1], iso._alarmed, iso._w, pe, pN, p1, p2, BLOCK, _RECENTRE, _RELIN,
            iso._todo,
        )  # fmt: skip
        post = (
            s.E, s.be, s.A, s.b1, s.b2, s.a11, s.a12, s.a22, s.c1, s.c2, s.Lee, s.Le1, s.Le2,
            s.L11, s.L12, s.L22, s.LeS, s.LSS, s.LS1, s.LS2, bl["be"], bl["A"], bl["b1"],
            bl["b2"], bl["a11"], bl["a12"], bl["a22"], bl["c1"], bl["c2"], bank.centre,
            iso._p0_inv, iso._grid_table, iso._grid_size, iso._spacing, iso._usable,
            iso.temperature, iso._log_w, iso._log_prior, iso.evidence_error, ev.CHI2_UPPER,
            iso._M, iso._dhat, iso.theta_hat, iso.temper, iso.dispersion, iso.rho,
            iso.variant_temper, iso._lbf, iso.belief,
        )  # fmt: skip
        dec = (
            iso.detected, iso.confidence, iso.min_dwell, _TIE_RTOL, iso._dec, iso._dwell,
            iso._dwell_h, iso.isolation_step, iso.isolated,
        )  # fmt: skip
        fin = (
            b._truth, pl.rewards, b.k, st.horizon, st.info_weight, st.correct_reward,
            st.shaping_gamma or 0.0, b._h, b._phi, pl.obs, b.energy, st.energy_budget or 0.0,
            b.obs, self._r, self._off, self._scale, self.obs,
        )  # fmt: skip
        self._args = (self._act, bud, plant, bankt, obsv, post, dec, fin, self._out)
        self._step_all = entry_point(step_all, self._args)
        ps = pl.stepper
        held: tuple[Any, ...] = (pl._sf, ps._seg_t, ps._seg_v, bs._seg_t, bs._seg_v, bs.state)
        self._held = (*held, pl.obs, pl.u, h, bl, s, iso._M)
        self._guard = tuple(map(id, self._held))
        self._quick = (id(h), id(bs._seg_t))
        assert self._guard == self._watched()

    def check_binding(self) -> None:
        """Rebind if a reset (or anything else) rebound one of the bound arrays."""
        if self._args is not None and self._watched() != self._guard:
            self._args = None

    def step(self, action: Any) -> tuple[float, bool]:
        """Step under ``action`` (anything ``check_action`` takes; its errors)."""
        b = self.b
        iso = b.isolator
        if int(iso.n_samples[0]) >= iso._cap:  # one episode
            iso._alloc(2 * iso._cap)
            self._args = None
        # the full identity check runs after resets and rebuilds (check_binding); between
        # them only a history growth or a wider schedule table could rebind an array
        if self._args is None or (id(iso._h), id(iso.bank.stepper._seg_t)) != self._quick:
            self.bind()
        assert self._args is not None
        if type(action) is np.ndarray and action.shape == (2,) and action.dtype in _FLOATS:
            self._act[0] = action  # check_action's float64 copy; the kernel tests for NaN
        else:
            self._act[0] = check_action(action, (2,))
        code = self._step_all(*self._args)
        if code == NAN_ACTION:
            check_action(action, (2,))  # raises its ValueError
            raise AssertionError(f"the kernel found a NaN that check_action did not: {action!r}")
        if code != DONE:
            self._slow(code)
        pl = b.plant
        pl.after_step()
        return float(self._r[0]), bool(b.k[0] >= b.st.horizon)

    def _slow(self, code: int) -> None:
        """The error paths and the rebuild, as the step-by-step code does them."""
        b = self.b
        pl, iso = b.plant, b.isolator
        j = int(self._out[0])
        if code == PLANT_FAILED:
            _raise_failure(
                int(pl._status[j]), float(pl._fail_t[j]), pl._new[j, _k._X : _k._X + 4], j
            )
        if code == BAD_COMMAND:
            pl.after_step()
            iso.bank.step_rows(*iso._u_rows, check=True)  # raises the stepper's ValueError
            raise AssertionError("the bank's commands failed a test the stepper passed")
        if code == BANK_FAILED:
            pl.after_step()
            bs = iso.bank.stepper
            failed = bs.state[j].copy()
            bs.state[:], bs._jseg[:], bs._h[:] = self._saved[0], self._saved[1], self._saved_h
            raise_failure(int(bs._status[j]), float(bs._fail_t[j]), failed, j)
        # REBUILD: as BatchFaultIsolator.observe_rows, then the rest of the step
        iso._rebuild(iso._todo[:j].copy())
        if self._watched() != self._guard:
            self.bind()  # the replay's load grew a stepper's schedule tables
        assert self._args is not None
        self._out[1] = 1
        try:
            self._step_all(*self._args)
        finally:
            self._out[1] = 0


def _salt_cache() -> None:
    # key the cached kernels by the kernels they call
    import sys

    from detectors._kernels import salt_module

    from . import _active_core, _evidence, _posterior

    salt_module(sys.modules[__name__], _ig, _k, sk, ik, _active_core, _evidence, _posterior)


_salt_cache()
