"""Compile a list of faults into piecewise-constant segments for the integrator.

Within one segment every fault effect is constant except the leakage offset, which is linear
in time (ramps). Every fault event is a segment boundary, so the integrator steps exactly onto
it. Event times within 1e-9 sample of a sample instant are snapped onto ``k * dt`` so that
``14.0`` and ``14000 * 1e-3`` are the same instant (no sliver sub-steps).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from .faults import ActuatorFault, Fault, FrictionFault, LeakageFault, SensorFault

# Columns of the segment table.
SEG_CL, SEG_CL_SLOPE, SEG_FC, SEG_FS, SEG_S2, SEG_GV, SEG_BV, SEG_GS, SEG_BS = range(9)
N_SEG_COLS = 9


def check_faults(faults: object) -> tuple[Fault, ...]:
    """Validate a fault list (any iterable of Fault objects)."""
    if isinstance(faults, Fault):
        return (faults,)
    if faults is None:
        return ()
    if not isinstance(faults, Iterable) or isinstance(faults, str | bytes):
        raise ValueError(f"faults must be a sequence of fault objects, got {faults!r}")
    out = tuple(faults)
    for f in out:
        if not isinstance(f, Fault):
            raise ValueError(
                "faults must contain LeakageFault, FrictionFault, SensorFault or ActuatorFault "
                f"objects, got {f!r}"
            )
    return out


def snap(t: float, dt: float) -> float:
    """Snap an event time onto the sample grid when it is within 1e-9 sample of it."""
    r = t / dt
    if not abs(r) < 2**53:  # far beyond any run (or not finite): nothing to snap onto
        return t
    k = round(r)
    return k * dt if abs(t - k * dt) <= 1e-9 * dt else t


def compile_schedule(
    faults: Sequence[Fault], dt: float, duration: float, base_cL: float
) -> tuple[np.ndarray, np.ndarray]:
    """Segment start times (S,) and effect table (S, N_SEG_COLS) for one run."""
    events = {0.0}
    for f in faults:
        if isinstance(f, SensorFault):
            continue  # measurement only: no effect on the dynamics
        for te in f.event_times():
            te = snap(te, dt)
            if 0.0 < te < duration:
                events.add(te)
    seg_t = np.array(sorted(events), dtype=np.float64)
    seg_v = np.zeros((seg_t.size, N_SEG_COLS))
    ends = np.append(seg_t[1:], duration)
    for j, (t0, t1) in enumerate(zip(seg_t, ends, strict=True)):
        mid = 0.5 * (t0 + t1) if t1 > t0 else t0
        row = seg_v[j]
        row[[SEG_FC, SEG_FS, SEG_S2, SEG_GV, SEG_GS]] = 1.0
        for f in faults:
            if not bool(f.active(mid)):
                continue
            if isinstance(f, LeakageFault):
                row[SEG_CL] += float(f.offset(t0)) if f.start <= t0 else 0.0
                if f.ramp > 0.0 and mid < f.start + f.ramp:
                    row[SEG_CL_SLOPE] += f.magnitude / f.ramp
            elif isinstance(f, FrictionFault):
                row[SEG_FC] *= f.coulomb
                row[SEG_FS] *= f.stiction
                row[SEG_S2] *= f.viscous
            elif isinstance(f, ActuatorFault):
                g, b = (SEG_GV, SEG_BV) if f.actuator == "valve" else (SEG_GS, SEG_BS)
                row[g] *= f.gain
                row[b] += f.bias
        for tt in (t0, t1):
            c = base_cL + row[SEG_CL] + row[SEG_CL_SLOPE] * (tt - t0)
            if c < -1e-12:
                raise ValueError(
                    f"faults make the total leakage coefficient negative ({c:.4g} cm^3/s/bar "
                    f"at t = {tt:.6g} s); c_L must stay >= 0"
                )
    return seg_t, seg_v
