"""Random fault scenarios for the environments, drawn from the environment's ``np_random``."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._validate import is_real, real_number
from ..faults import BUILTIN_FAULTS, Fault, FaultKind

__all__ = ["FAULT_KINDS", "HYPOTHESES", "FaultSampler", "make_fault"]

#: Fault kinds a :class:`FaultSampler` can draw by name (equal to the simulator's fault labels),
#: from the built-in declarations (:data:`nhms_env.faults.BUILTIN_FAULTS`).
FAULT_KINDS: tuple[str, ...] = tuple(k.name for k in BUILTIN_FAULTS)
#: Diagnosis hypotheses: no fault, then one single fault of each kind.
HYPOTHESES: tuple[str, ...] = ("no_fault", *FAULT_KINDS)

#: Default magnitude ranges ``(low, high)`` of each kind, in the unit of its parameter, as the
#: kinds declare them: leakage: added c_L [cm^3/s/bar]; friction: multiplier of Fc, Fs and
#: sigma2 [-]; position sensor: bias [m]; pressure sensor: bias [bar]; valve actuator: gain
#: [-]; supply actuator: bias [bar].
DEFAULT_MAGNITUDES: dict[str, tuple[float, float]] = {
    k.name: k.magnitudes for k in BUILTIN_FAULTS if k.magnitudes is not None
}
_BUILTIN = {k.name: k for k in BUILTIN_FAULTS}


def _check_onset(onset: Any) -> Any:
    if hasattr(onset, "rvs"):
        return onset
    if is_real(onset):
        onset = (onset, onset)
    try:
        a, b = (float(v) for v in onset)
    except (TypeError, ValueError):
        raise ValueError(
            "onset must be a time >= 0 s, a range (low, high) or a frozen scipy.stats "
            f"distribution, got {onset!r}"
        ) from None
    if not (math.isfinite(a) and math.isfinite(b) and 0.0 <= a <= b):
        raise ValueError(
            f"onset must be a time >= 0 s or a range (low, high) with 0 <= low <= high s, "
            f"got {onset!r}"
        )
    return (a, b)


def make_fault(kind: str, magnitude: float, start: float = 0.0) -> Fault:
    """One permanent fault of ``kind`` with ``magnitude`` (units as in :class:`FaultSampler`).

    Parameters
    ----------
    kind : str
        One of :data:`FAULT_KINDS`.
    magnitude : float
        Added c_L [cm^3/s/bar] (leakage), friction multiplier [-], sensor bias [m or bar],
        valve gain [-] (valve_actuator) or supply bias [bar] (supply_actuator).
    start : float
        Onset, s.
    """
    if kind not in _BUILTIN:
        raise ValueError(f"kind must be one of {FAULT_KINDS}, got {kind!r}")
    return _BUILTIN[kind].make(start, float(magnitude))


def _resolve_kinds(
    kinds: Sequence[str | type[Fault]],
) -> tuple[dict[str, FaultKind], tuple[str, ...]]:
    """The declared kind of every name, and the names (with ``no_fault``) in order."""
    out: dict[str, FaultKind] = {}
    names: list[str] = []
    for k in kinds:
        if isinstance(k, type) and issubclass(k, Fault) and hasattr(k, "target"):
            for fk in k.kinds():
                out[fk.name] = fk
                names.append(fk.name)
        elif isinstance(k, str) and k in HYPOTHESES:
            names.append(k)
            if k != "no_fault":
                out[k] = _BUILTIN[k]
        else:
            names = []
            break
    if not names or len(set(names)) != len(names):
        raise ValueError(
            f"kinds must be a non-empty sequence of distinct names from {HYPOTHESES} or Fault "
            f"subclasses that declare a target, got {kinds!r}"
        )
    return {n: out[n] for n in names if n != "no_fault"}, tuple(names)


@dataclass(frozen=True)
class FaultSampler:
    """Draws one random single-fault scenario (kind, size, onset) per episode.

    Parameters
    ----------
    kinds : sequence of str or Fault subclass
        Hypotheses to draw from: ``"no_fault"``, any of :data:`FAULT_KINDS`, and fault kinds
        of your own (a :class:`~nhms_env.Fault` subclass with ``magnitudes`` declared; it
        stands for the kinds its ``kinds()`` lists, one by default). Default: all of
        :data:`HYPOTHESES`. After construction ``kinds`` holds the names.
    probabilities : sequence of float, optional
        Probability of each name of ``kinds`` (default: uniform); must sum to 1.
    magnitudes : mapping, optional
        ``kind -> (low, high)`` ranges overriding the declared ones (:data:`DEFAULT_MAGNITUDES`
        for the built-in kinds); the magnitude is uniform on the range (kinds declared
        ``signed``, the sensor biases, get a random sign as well). After construction it
        holds every kind's range, before ``magnitude_scale``.
    magnitude_scale : float
        Scales every range's distance from "no fault" (0 for a kind that adds, 1 for one that
        scales): 0.5 halves the biases and leakages and takes a friction multiplier of
        (2, 4) to (1.5, 2.5). Must be finite and > 0 (default 1). The drawn ranges are
        :attr:`ranges`.
    onset : float, (float, float) or distribution
        Onset time of the fault, s: a fixed time; a range ``(low, high)``, drawn uniformly on
        the env's sample grid ``k dt`` (e.g. ``(0, 0.5)``: uniform over the first half of a
        1 s episode); or a frozen ``scipy.stats`` distribution (any object with
        ``rvs(random_state=...)``), drawn with the env's Generator, clipped at 0 and rounded up
        to the sample grid. ``0`` (default): the fault is present from the start, and the
        plant starts at its *faulty* equilibrium (the fault predates the episode). Any later
        onset starts the plant at its fault-free equilibrium; the diagnoser is told nothing.

    Notes
    -----
    Randomness comes only from the Generator passed to :meth:`sample` (the env's
    ``np_random``): the draw order is kind, magnitude, sign (signed kinds only), onset.
    """

    kinds: Sequence[str | type[Fault]] = HYPOTHESES
    probabilities: Sequence[float] | None = None
    magnitudes: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    onset: Any = (0.0, 0.0)
    magnitude_scale: float = 1.0
    #: The ranges drawn from: ``magnitudes`` after ``magnitude_scale``.
    ranges: dict[str, tuple[float, float]] = field(init=False, repr=False, compare=False)
    _kinds: dict[str, FaultKind] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        table, kinds = _resolve_kinds(tuple(self.kinds))
        object.__setattr__(self, "kinds", kinds)
        object.__setattr__(self, "_kinds", table)
        scale = real_number("magnitude_scale", self.magnitude_scale)
        if not scale > 0.0:
            raise ValueError(f"magnitude_scale must be > 0 (1: the declared ranges), got {scale}")
        object.__setattr__(self, "magnitude_scale", scale)
        if self.probabilities is not None:
            pr = np.asarray(self.probabilities, dtype=np.float64)
            if (
                pr.shape != (len(kinds),)
                or not np.isfinite(pr).all()
                or (pr < 0).any()
                or abs(pr.sum() - 1.0) > 1e-9
            ):
                raise ValueError(
                    f"probabilities must be {len(kinds)} non-negative numbers summing to 1, "
                    f"got {self.probabilities!r}"
                )
            object.__setattr__(self, "probabilities", tuple(float(p) for p in pr))
        known = {**_BUILTIN, **table}
        mags = dict(DEFAULT_MAGNITUDES)
        mags.update({k: fk.magnitudes for k, fk in table.items() if fk.magnitudes is not None})
        for k, rng in dict(self.magnitudes).items():
            if k not in known:
                raise ValueError(f"magnitudes keys must be in {tuple(known)}, got {k!r}")
            lo, hi = (float(v) for v in rng)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(f"magnitudes[{k!r}] must be a finite (low, high), got {rng!r}")
            mags[k] = (lo, hi)
        missing = [k for k in table if k not in mags]
        if missing:
            raise ValueError(
                f"kind {missing[0]!r} declares no magnitudes: give its (low, high) range in "
                "magnitudes= or declare magnitudes on its Fault subclass"
            )
        ranges = {}
        for k, (lo, hi) in mags.items():
            zero = 1.0 if known[k].mode == "scale" else 0.0
            ranges[k] = (zero + scale * (lo - zero), zero + scale * (hi - zero))
            try:  # validate the whole range against the fault's own rules
                known[k].make(0.0, ranges[k][0])
                known[k].make(0.0, ranges[k][1])
            except ValueError as exc:
                raise ValueError(
                    f"magnitudes[{k!r}] = {(lo, hi)} (times magnitude_scale {scale:g}) is not "
                    f"allowed: {exc}"
                ) from exc
        object.__setattr__(self, "magnitudes", mags)
        object.__setattr__(self, "ranges", ranges)
        object.__setattr__(self, "onset", _check_onset(self.onset))

    def typical(self, kind: str) -> float:
        """Mid-range magnitude of ``kind`` (the isolator's linearisation point)."""
        lo, hi = self.ranges[kind]
        m = 0.5 * (lo + hi)
        return abs(m) if self._kind(kind).signed else m

    def _kind(self, name: str) -> FaultKind:
        return self._kinds.get(name) or _BUILTIN[name]

    def sample(self, rng: np.random.Generator, dt: float = 1e-3) -> tuple[str, tuple[Fault, ...]]:
        """Draw ``(kind, faults)``; ``faults`` is empty for ``"no_fault"``.

        Parameters
        ----------
        rng : numpy.random.Generator
            The environment's ``np_random``.
        dt : float
            Sample interval of the env, s (onsets fall on ``k dt``).
        """
        i = int(rng.choice(len(self.kinds), p=self.probabilities))
        kind = str(self.kinds[i])  # names after __post_init__
        if kind == "no_fault":
            return kind, ()
        lo, hi = self.ranges[kind]
        m = float(rng.uniform(lo, hi))
        fk = self._kind(kind)
        if fk.signed and rng.random() < 0.5:
            m = -m
        return kind, (fk.make(self.draw_onset(rng, dt), m),)

    def predates_probability(self, dt: float = 1e-3) -> float:
        """Probability that a drawn fault is present from the first sample (onset 0)."""
        if not isinstance(self.onset, tuple):
            return 0.0
        a, b = self.onset
        ka, kb = math.ceil(a / dt - 1e-9), math.floor(b / dt + 1e-9)
        if ka > 0:
            return 0.0
        return 1.0 / (kb - ka + 1) if kb > ka else 1.0

    def draw_onset(self, rng: np.random.Generator, dt: float = 1e-3) -> float:
        """One onset time on the sample grid, s (see ``onset``)."""
        if not isinstance(self.onset, tuple):
            t = float(np.asarray(self.onset.rvs(random_state=rng)).reshape(-1)[0])
            if not math.isfinite(t):
                raise ValueError(f"the onset distribution drew {t}, not a finite time")
            return math.ceil(max(t, 0.0) / dt - 1e-9) * dt
        a, b = self.onset
        ka, kb = math.ceil(a / dt - 1e-9), math.floor(b / dt + 1e-9)
        k0 = int(rng.integers(ka, kb + 1)) if kb > ka else ka
        return k0 * dt
