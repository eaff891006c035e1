"""Results of the simulator: one run (:class:`Trajectory`) and many (:class:`BatchTrajectory`).

Both follow one convention: the same signal names (:data:`SIGNALS`) as arrays, one entry per
sample (a leading runs axis in a batch); ``faults``, ``fault_names``, ``params`` and ``plant``
per run; ``to_frame()`` a per-sample table (a batch's indexed by run and time); ``summary()``
a str; ``plot(*, ax=None)`` returning the matplotlib Figure.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from . import _integrator as _ig
from ._schedule import I_SUPPLY, I_VALVE
from ._sim_inputs import Prepared, fault_mask, segment_values
from ._trajectory_plot import plot_runs, plot_signals
from .faults import Fault
from .model import I_CL, I_FC, I_FS, I_S2
from .params import NHMSParameters
from .uncertainty import PlantDraw

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["DERIVED", "SIGNALS", "BatchTrajectory", "Trajectory"]

#: The per-sample signals of a trajectory (states, measurements, inputs, active parameters).
SIGNALS = ("y", "v", "pL", "z", "y1", "y2", "u1", "u2", "x_v", "p", "cL", "Fc", "Fs", "sigma2")
#: The signals that follow from the commands and the fault schedule (a batch computes them on
#: first access).
DERIVED = ("x_v", "p", "cL", "Fc", "Fs", "sigma2")


def derived(prep: Prepared) -> dict[str, np.ndarray]:
    """Applied inputs and active parameters of a prepared run, one value per sample."""
    v = segment_values(prep.params.as_array(), prep.seg_t, prep.seg_v, prep.t, prep.u1, prep.u2)
    cols = {"x_v": I_VALVE, "p": I_SUPPLY, "cL": I_CL, "Fc": I_FC, "Fs": I_FS, "sigma2": I_S2}
    return {name: v[:, c].copy() for name, c in cols.items()}


def stack_rows(rows: Sequence[np.ndarray], shared: bool) -> np.ndarray:
    """(runs, samples) array of per-run rows; a shared row is broadcast (read-only view)."""
    if shared:
        return np.broadcast_to(rows[0], (len(rows), rows[0].size))
    return np.stack(rows, out=_ig.empty_rows(len(rows), rows[0].size))


def _labels(names: Sequence[str], mask: np.ndarray, n: int) -> np.ndarray:
    out = np.full(n, "", dtype=object)
    for name, on in zip(names, mask, strict=True):
        sel = on & (out != "")
        out[sel] = out[sel] + "+" + name
        out[on & (out == "")] = name
    return out.astype(str)


def _fault_text(faults: Sequence[Fault]) -> str:
    if not faults:
        return "none"
    parts = []
    for f in faults:
        end = "end" if f.end is None else f"{f.end:g}"
        parts.append(f"{f.label} [{f.start:g}, {end}) s")
    return ", ".join(parts)


def _plant_text(plant: PlantDraw | None) -> str:
    if plant is None or not plant.factors:
        return "nominal"
    return ", ".join(f"{k} x{v:.4g}" for k, v in plant.factors.items())


@dataclass(frozen=True)
class _RunSignals:
    """The fields every run has first: time, true states, measurements and commands.

    Their meaning and units are in :class:`Trajectory`; :class:`BatchTrajectory` holds them
    with a leading runs axis.
    """

    t: np.ndarray
    y: np.ndarray
    v: np.ndarray
    pL: np.ndarray
    z: np.ndarray
    y1: np.ndarray
    y2: np.ndarray
    u1: np.ndarray
    u2: np.ndarray

    @property
    def n_samples(self) -> int:
        return int(self.t.size)


@dataclass(frozen=True)
class Trajectory(_RunSignals):
    """One simulated run. Arrays have one entry per sample.

    Attributes
    ----------
    t : time, s. y, v, pL, z : true states (m, m/s, bar, m). y1, y2 : measured position (m) and
    load pressure (bar). u1, u2 : commanded valve opening (m) and supply pressure (bar).
    x_v, p : valve opening and supply pressure applied to the plant (after actuator faults).
    cL, Fc, Fs, sigma2 : active leakage (cm^3/s/bar) and friction parameters (N, N, N s/m).
    faults : the run's faults; fault_names : label of each; fault_mask : (n_faults, n) activity.
    params : the simulated (true) plant. dt : sample interval, s.
    plant : the plant drawn for the run (:class:`~nhms_env.PlantDraw`: true parameters and
    noise levels, and the factors drawn; no factors without ``plant_uncertainty``).
    labels : per-sample label string, faults joined with "+" ("" when fault-free).
    """

    x_v: np.ndarray
    p: np.ndarray
    cL: np.ndarray
    Fc: np.ndarray
    Fs: np.ndarray
    sigma2: np.ndarray
    faults: tuple[Fault, ...]
    fault_mask: np.ndarray
    params: NHMSParameters
    dt: float
    fault_names: tuple[str, ...] = field(default=())
    plant: PlantDraw | None = None

    @property
    def duration(self) -> float:
        """Length of the run, s (samples times dt)."""
        return self.n_samples * self.dt

    @property
    def fault_active(self) -> np.ndarray:
        """True where any fault is active."""
        if self.fault_mask.shape[0] == 0:
            return np.zeros(self.t.size, dtype=bool)
        return np.asarray(self.fault_mask.any(axis=0))

    @property
    def labels(self) -> np.ndarray:
        """Per-sample fault label ("" when fault-free, "a+b" for overlapping faults)."""
        return _labels(self.fault_names, self.fault_mask, self.t.size)

    def to_frame(self) -> pd.DataFrame:
        """All per-sample arrays as a pandas DataFrame indexed by time (s)."""
        import pandas as pd

        df = pd.DataFrame({c: getattr(self, c) for c in SIGNALS}, index=pd.Index(self.t, name="t"))
        df["fault_active"] = self.fault_active
        df["label"] = self.labels
        return df

    def summary(self) -> str:
        """A few lines: length, faults, plant, and the range of the main signals."""
        return (
            f"Trajectory: {self.n_samples} samples every {self.dt:g} s ({self.duration:g} s)\n"
            f"  faults: {_fault_text(self.faults)}\n"
            f"  plant: {_plant_text(self.plant)}\n"
            f"  pL {self.pL.min():.6g} .. {self.pL.max():.6g} bar, "
            f"y {self.y.min():.6g} .. {self.y.max():.6g} m, "
            f"valve {self.u1.min():.6g} .. {self.u1.max():.6g} m"
        )

    def plot(self, *, ax: Axes | None = None) -> Figure:
        """Measurements, inputs and leakage coefficient against time; returns the Figure.

        With ``ax`` only the load pressure (measured and true) is drawn, on that Axes.
        """
        return plot_signals(self.t, [self], self.fault_active, ax=ax)


def _derived(name: str, doc: str) -> functools.cached_property[np.ndarray]:
    """The batch's derived signal ``name`` (one of :data:`DERIVED`) as a cached property."""

    def get(self: BatchTrajectory) -> np.ndarray:
        return self._derived_arrays[name]

    get.__doc__ = doc
    return functools.cached_property(get)


@dataclass(frozen=True)
class BatchTrajectory(_RunSignals):
    """Many independent runs; every signal is shaped (runs, samples). ``run(i)`` gives one.

    Same names as :class:`Trajectory` with a leading runs axis; ``faults``, ``fault_names``,
    ``params`` and ``plants`` hold one entry per run. A command shared by all runs (``valve``
    or ``supply`` given once) is stored as one row broadcast over the runs: ``u1``/``u2`` are
    then read-only views, not R copies. The applied inputs, active parameters, labels and fault
    activity are computed on first access, so a large Monte Carlo batch only pays for what it
    reads.
    """

    faults: tuple[tuple[Fault, ...], ...]
    params: tuple[NHMSParameters, ...]
    dt: float
    _preps: tuple[Prepared, ...] = field(default=(), repr=False, compare=False)
    plants: tuple[PlantDraw, ...] = field(default=())

    @property
    def n_runs(self) -> int:
        return int(self.y.shape[0])

    @property
    def duration(self) -> float:
        """Length of each run, s (samples times dt)."""
        return self.n_samples * self.dt

    def __len__(self) -> int:
        return self.n_runs

    @property
    def fault_names(self) -> tuple[tuple[str, ...], ...]:
        """Label of each fault, per run."""
        return tuple(tuple(f.label for f in fl) for fl in self.faults)

    @functools.cached_property
    def _derived_arrays(self) -> dict[str, np.ndarray]:
        # one pass over each distinct schedule for all six (runs may share a preparation)
        distinct = {id(p): derived(p) for p in self._preps}
        per_run = [distinct[id(p)] for p in self._preps]
        return {k: stack_rows([d[k] for d in per_run], shared=False) for k in DERIVED}

    x_v = _derived("x_v", "Valve opening applied to the plant (after actuator faults), m.")
    p = _derived("p", "Supply pressure applied to the plant (after actuator faults), bar.")
    cL = _derived("cL", "Active leakage coefficient, cm^3/s/bar.")
    Fc = _derived("Fc", "Active Coulomb friction, N.")
    Fs = _derived("Fs", "Active stiction, N.")
    sigma2 = _derived("sigma2", "Active viscous friction, N s/m.")

    @functools.cached_property
    def fault_active(self) -> np.ndarray:
        """True where any fault of the run is active, (runs, samples)."""
        out = np.zeros(self.y.shape, dtype=bool)
        for i, fl in enumerate(self.faults):
            out[i] = fault_mask(fl, self.t).any(axis=0)
        return out

    @functools.cached_property
    def labels(self) -> np.ndarray:
        """Per-sample fault label of each run, (runs, samples) of str."""
        rows = [
            _labels([f.label for f in fl], fault_mask(fl, self.t), self.t.size)
            for fl in self.faults
        ]
        return np.stack(rows) if rows else np.zeros((0, self.t.size), dtype=str)

    def run(self, i: int) -> Trajectory:
        """Run ``i`` as a :class:`Trajectory` (its derived arrays only are built)."""
        faults = self.faults[i]
        if "_derived_arrays" in self.__dict__:
            extra = {k: self._derived_arrays[k][i] for k in DERIVED}
        else:  # one run's worth, not the whole batch's
            extra = derived(self._preps[i])
        return Trajectory(
            t=self.t,
            **{n: (extra[n] if n in extra else getattr(self, n)[i]) for n in SIGNALS},
            faults=faults,
            fault_mask=fault_mask(faults, self.t),
            params=self.params[i],
            dt=self.dt,
            fault_names=tuple(f.label for f in faults),
            plant=self.plants[i] if self.plants else None,
        )

    def to_frame(self, runs: Sequence[int] | None = None) -> pd.DataFrame:
        """Per-sample table of ``runs`` (default all), indexed by (run, t); the columns of
        :meth:`Trajectory.to_frame`. R runs of n samples are R n rows: pick runs of a big batch."""
        import pandas as pd

        idx = range(self.n_runs) if runs is None else runs
        frames = [self.run(int(i)).to_frame() for i in idx]
        return pd.concat(frames, keys=list(idx), names=["run", "t"])

    def plants_frame(self) -> pd.DataFrame:
        """One row per run: the true noise levels and the drawn value of every uncertain name."""
        import pandas as pd

        rows: list[dict[str, Any]] = []
        for d in self.plants:
            row: dict[str, Any] = {"pressure_std": d.pressure_std, "position_std": d.position_std}
            row.update(d.as_dict())
            rows.append(row)
        return pd.DataFrame(rows, index=pd.RangeIndex(len(rows), name="run"))

    def summary(self) -> str:
        """A few lines: size, distinct fault schedules and plants, range of the pressures."""
        schedules = {tuple(fl) for fl in self.faults}
        drawn = sorted({k for d in self.plants for k in d.factors})
        return (
            f"BatchTrajectory: {self.n_runs} runs x {self.n_samples} samples every "
            f"{self.dt:g} s ({self.duration:g} s)\n"
            f"  {len(schedules)} distinct fault schedule(s); first: {_fault_text(self.faults[0])}\n"
            f"  plants: {'drawn per run (' + ', '.join(drawn) + ')' if drawn else 'nominal'}\n"
            f"  pL {self.pL.min():.6g} .. {self.pL.max():.6g} bar, "
            f"y2 {self.y2.min():.6g} .. {self.y2.max():.6g} bar"
        )

    def plot(self, *, ax: Axes | None = None, max_runs: int = 20) -> Figure:
        """The first ``max_runs`` runs overlaid (panels as :meth:`Trajectory.plot`); with ``ax``
        only their load pressure, on that Axes. Returns the Figure."""
        m = max(1, min(int(max_runs), self.n_runs))
        return plot_runs(self.t, [self.run(i) for i in range(m)], ax=ax)
