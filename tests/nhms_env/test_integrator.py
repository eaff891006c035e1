"""The compiled Rosenbrock integrator itself: the structured solve and the order of the method."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from nhms_env import LeakageFault, NHMSParameters, steady_state
from nhms_env import _integrator as ig
from nhms_env._schedule import compile_schedule
from nhms_env.model import jacobian_kernel, rhs_kernel

BASE = NHMSParameters.with_base_leakage()


@settings(max_examples=60, deadline=None)
@given(
    v=st.floats(-0.2, 0.2),
    pL=st.floats(-50.0, 300.0),
    z=st.floats(-0.1, 0.1),
    xv=st.floats(-1e-3, 1e-3),
    gh=st.floats(1e-7, 1e-3),
    b=st.lists(st.floats(-1e3, 1e3), min_size=4, max_size=4),
)
def test_structured_solve_equals_dense_solve(
    v: float, pL: float, z: float, xv: float, gh: float, b: list[float]
) -> None:
    """``_w_solve`` eliminates onto the velocity row; it must solve (I - gh J) k = b."""
    x = np.array([0.5, v, pL, z])
    J = np.empty((4, 4))
    jacobian_kernel(x, xv, 80.0, BASE.as_array(), BASE.cL, BASE.Fc, BASE.Fs, BASE.sigma2, J)
    W = np.eye(4) - gh * J
    w10, w11, w12, w13 = W[1]
    i22, i33 = 1.0 / W[2, 2], 1.0 / W[3, 3]
    is_ = 1.0 / (w11 + gh * w10 - w12 * W[2, 1] * i22 - w13 * W[3, 1] * i33)
    packed = (gh, w10, w11, w12, w13, W[2, 1], i22, W[3, 1], i33, is_)
    k = np.array(ig._w_solve(packed, *b))
    ref = np.linalg.solve(W, np.array(b))
    assert np.allclose(k, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def _fixed_step_end(m: int, T: float, faults: list, xv: float) -> np.ndarray:
    """Integrate [0, T] in m equal steps: one call per step, each a single accepted step
    (tolerances so loose that nothing is rejected)."""
    x = np.array(steady_state(xv, 80.0, BASE))
    x[1] = 0.01  # start away from rest so that every state moves
    hs = T / m
    seg_t, seg_v = compile_schedule(tuple(faults), hs, T, BASE.cL)
    for k in range(m):
        st_, _, _, t = ig.advance(
            x, k * hs, (k + 1) * hs, xv, 80.0, BASE.as_array(), seg_t, seg_v, seg_t.size, 0, hs,
            1e300, np.full(4, 1e300),
        )  # fmt: skip
        assert st_ == ig.OK and t == (k + 1) * hs
    return x


def _reference_end(T: float, faults: list, xv: float) -> np.ndarray:
    x0 = np.array(steady_state(xv, 80.0, BASE))
    x0[1] = 0.01
    P = BASE.as_array()
    ramp = faults[0] if faults else None

    def f(t: float, s: np.ndarray) -> np.ndarray:
        cl = BASE.cL
        if ramp is not None and t >= ramp.start:
            cl += ramp.magnitude * min(1.0, (t - ramp.start) / ramp.ramp)
        out = np.empty(4)
        rhs_kernel(s, xv, 80.0, P, cl, BASE.Fc, BASE.Fs, BASE.sigma2, out)
        return out

    return solve_ivp(f, (0.0, T), x0, method="DOP853", rtol=1e-13, atol=1e-15).y[:, -1]


def test_third_order_convergence_with_and_without_a_leakage_ramp() -> None:
    """Halving the step divides the error by ~8 (order 3), also with the ramp's time term."""
    T = 0.02
    for faults in ([], [LeakageFault(0.0, 2.0, ramp=1.0)]):
        ref = _reference_end(T, faults, 3e-4)
        errs = [np.abs(_fixed_step_end(m, T, faults, 3e-4)[2] - ref[2]) for m in (16, 32, 64)]
        ratios = [errs[0] / errs[1], errs[1] / errs[2]]
        # order 3 gives 8; order 2 (a wrong coefficient or a missing time term) would give 4
        assert all(6.0 < r < 10.5 for r in ratios), (errs, ratios)
