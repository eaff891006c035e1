"""Structural analysis and passive isolability of the NHMS (paper Sec. III).

The models are built with the Fault Diagnosis Toolbox (``faultdiagnosistoolbox``), the field's
own tool for structural analysis (:mod:`nhms_env._structural_models` writes them; the toolbox
and pandas are imported only when a model is built, so importing the constants stays fast).

Kinds of model (``KINDS``):

``"dynamic"``
    Paper Eqs. (1)-(14): constraints c1..c6, m1, m2, a1, a2, d1..d4 and the unknowns of
    Eq. (16) plus ``g`` (Eq. 13 defines g(ẏ) as a variable of its own). 14 constraints,
    12 unknowns.
``"steady_state"``
    Paper Eqs. (18)-(26): s1..s4, m1, m2, a1, a2, d1; 9 constraints, 7 unknowns. s1 uses
    σ0·g, i.e. ``F = (Fc + (Fs - Fc)·exp(-|ẏ|/vs))·sign(ẏ) + σ2·ẏ`` (docs/MODEL.md#eq18-sigma0).
``"dynamic_eq16"``
    The dynamic model with Eq. (16)'s unknown set taken literally: g is not an unknown, so
    c6 becomes a constraint on ẏ alone. 14 constraints, 11 unknowns: this is where the
    paper's ``|C| - |X| = 14 - 11 = 3`` comes from (docs/MODEL.md#structural-count).

Faults (``FAULTS``; names equal the simulator's fault labels) and where they enter
(``FAULT_LOCATIONS``): leakage as Δc_L in c3 / s4, friction as an additive friction force in
c4 / s1, the position and pressure sensor faults in m1 and m2, the valve and supply actuator
faults in a1 and a2. Measurement noise is not structural and is left out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ._structural_models import (
    FAULT_LOCATIONS,
    FAULTS,
    KINDS,
    check_kind,
    quiet_toolbox,
    structural_model,
)

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

__all__ = [
    "CAUSALITIES",
    "FAULTS",
    "FAULT_LOCATIONS",
    "KINDS",
    "StructuralReport",
    "structural_analysis",
    "structural_model",
]
CAUSALITIES: tuple[str, ...] = ("mixed", "int", "der")
"""Causality assumptions of the toolbox's isolability analysis (mixed, integral, derivative)."""

# Balance equations that a residual is "built from" (the paper's unmatched constraints) and
# the name of the residual, per kind.
_BALANCES: dict[str, dict[str, str]] = {
    "steady_state": {"s3": "Eq. (20) friction", "s4": "Eq. (21) leakage"},
    "dynamic": {"c2": "Eq. (2) force balance", "c3": "Eq. (3) pressure dynamics"},
    "dynamic_eq16": {"c2": "Eq. (2) force balance", "c3": "Eq. (3) pressure dynamics"},
}


def _residual_label(kind: str, mso: Sequence[str], constraints: Sequence[str]) -> str:
    balances = _BALANCES[kind]
    used = [name for eq, name in balances.items() if eq in mso]
    missing = [c for c in constraints if c not in mso]
    not_using = f", not using {', '.join(missing)}" if missing else ""
    if len(used) == 1:
        return f"{used[0]} residual"
    if len(used) > 1:
        return f"combined Eqs. {' + '.join(u.split(' ')[1] for u in used)}{not_using}"
    return f"no balance equation ({', '.join(mso)})"


def _fault_matrix(im: Any) -> pd.DataFrame:
    """Faults x faults 0/1 table (rows ``fault``, columns ``from``) of an isolability matrix."""
    import pandas as pd

    return pd.DataFrame(
        np.asarray(im, dtype=np.int64),
        index=pd.Index(FAULTS, name="fault"),
        columns=pd.Index(FAULTS, name="from"),
    )


@dataclass(frozen=True, eq=False)
class StructuralReport:
    """Structural redundancy, MSO sets, fault signature and isolability of an NHMS model.

    Attributes
    ----------
    kind : str
        The model kind (one of :data:`KINDS`).
    causality : str
        Causality assumed for ``isolability`` (one of :data:`CAUSALITIES`).
    constraints, unknowns, known : tuple of str
        Constraint names, unknown and known variables of the model.
    fault_locations : dict of str to str
        Constraint in which each fault enters.
    redundancy : int
        Structural redundancy (degree) from the toolbox's Dulmage-Mendelsohn decomposition.
    msos : tuple of tuple of str
        The minimal structurally overdetermined sets, as constraint names, named
        ``MSO1, MSO2, ...`` in this order (sorted by size, then by constraint order).
    residual_labels : tuple of str
        What each MSO's residual is: the balance equation it is built from (for the steady
        state the paper's Eq. 20 friction and Eq. 21 leakage residuals), or "combined".
    fault_signature : pandas.DataFrame
        0/1, rows the MSOs (``MSO1``...), columns :data:`FAULTS`: 1 if the residual of the MSO
        is structurally sensitive to the fault.
    isolability : pandas.DataFrame
        0/1, faults x faults: 1 at (i, j) if fault i cannot be isolated from fault j
        (single faults, passive: residuals only). The diagonal is 1.
    non_isolable : tuple of tuple of str
        Ordered pairs (i, j), i != j, with ``isolability`` 1: fault i cannot be isolated
        from fault j.
    """

    kind: str
    causality: str
    constraints: tuple[str, ...]
    unknowns: tuple[str, ...]
    known: tuple[str, ...]
    fault_locations: dict[str, str]
    redundancy: int
    msos: tuple[tuple[str, ...], ...]
    residual_labels: tuple[str, ...]
    fault_signature: pd.DataFrame
    isolability: pd.DataFrame
    non_isolable: tuple[tuple[str, str], ...]

    @property
    def mso_names(self) -> tuple[str, ...]:
        """Names of the MSO sets (``MSO1``...), the row index of ``fault_signature``."""
        return tuple(self.fault_signature.index)

    @property
    def balance_residuals(self) -> dict[str, tuple[str, ...]]:
        """MSOs built from one balance equation only, e.g. ``{"Eq. (21) leakage": ("MSO2",)}``.

        For the steady state these are the paper's Eq. (20) and Eq. (21) residuals, one MSO
        each; ``dynamic_eq16`` has several per balance equation.
        """
        out: dict[str, tuple[str, ...]] = {}
        for name, label in zip(self.mso_names, self.residual_labels, strict=True):
            if label.endswith(" residual"):
                key = label.removesuffix(" residual")
                out[key] = (*out.get(key, ()), name)
        return out

    @property
    def isolability_classes(self) -> tuple[tuple[str, ...], ...]:
        """Groups of faults that are mutually non-isolable (each fault in exactly one)."""
        im = self.isolability.to_numpy()
        mutual = (im > 0) & (im.T > 0)
        faults = list(self.isolability.index)
        seen: set[int] = set()
        groups: list[tuple[str, ...]] = []
        for i in range(len(faults)):
            if i in seen:
                continue
            members = [j for j in range(len(faults)) if mutual[i, j]]
            seen.update(members)
            groups.append(tuple(faults[j] for j in members))
        return tuple(groups)

    def isolability_using(self, residuals: Sequence[str]) -> pd.DataFrame:
        """Isolability matrix when only some MSO residuals are used.

        Parameters
        ----------
        residuals : sequence of str
            MSO names (rows of ``fault_signature``), e.g. the paper's two residuals
            ``["MSO1", "MSO2"]`` for the paper's Eq. (20) and Eq. (21) residuals of the steady
            state (see ``balance_residuals``).

        Returns
        -------
        pandas.DataFrame
            Faults x faults, 1 at (i, j) if fault i cannot be isolated from fault j with
            these residuals, computed by the toolbox from their fault signature.

        Raises
        ------
        ValueError
            If ``residuals`` is empty or names an unknown MSO.
        """
        names = list(residuals)
        unknown = [r for r in names if r not in self.fault_signature.index]
        if not names or unknown:
            raise ValueError(
                "residuals must be a non-empty sequence of MSO names from "
                f"{list(self.fault_signature.index)}, got {names!r}"
            )
        fsm = self.fault_signature.loc[names].to_numpy(dtype=np.int64)
        model = structural_model(self.kind)
        with quiet_toolbox():
            im = model.IsolabilityAnalysisFSM(fsm, permute=False)
        return _fault_matrix(im)

    def to_frame(self) -> pd.DataFrame:
        """One row per MSO: its residual label, constraints and fault signature."""
        frame = self.fault_signature.copy()
        frame.insert(0, "constraints", [", ".join(m) for m in self.msos])
        frame.insert(0, "residual", list(self.residual_labels))
        return frame

    def summary(self) -> str:
        """Human-readable account of the analysis."""
        lines = [
            f"NHMS structural analysis, kind={self.kind!r}, causality={self.causality!r}",
            f"  |C| = {len(self.constraints)}, |X| = {len(self.unknowns)}, "
            f"|C| - |X| = {len(self.constraints) - len(self.unknowns)}, "
            f"structural redundancy = {self.redundancy}",
            "  faults enter: " + ", ".join(f"{k} in {v}" for k, v in self.fault_locations.items()),
            f"  {len(self.msos)} MSO sets:",
        ]
        for name, mso, label in zip(self.mso_names, self.msos, self.residual_labels, strict=True):
            row = self.fault_signature.loc[name]
            faults = ", ".join(f for f in FAULTS if row[f])
            lines.append(f"    {name}: {label}")
            lines.append(f"      constraints {{{', '.join(mso)}}}; sensitive to {faults}")
        lines.append("  isolability classes (mutually non-isolable faults):")
        for group in self.isolability_classes:
            lines.append(f"    {{{', '.join(group)}}}")
        if self.non_isolable:
            lines.append("  cannot be isolated passively (fault i from fault j):")
            lines += [f"    {i} from {j}" for i, j in self.non_isolable]
        else:
            lines.append("  every fault can be isolated from every other fault")
        return "\n".join(lines)

    def plot(self, *, ax: Any = None) -> Figure:
        """Fault signature matrix and isolability matrix as images.

        Parameters
        ----------
        ax : pair of matplotlib Axes, optional
            Where to draw the two matrices; by default a new figure with two panels.

        Returns
        -------
        matplotlib.figure.Figure
            Built with ``matplotlib.figure.Figure`` (no pyplot), so it works headless.
        """
        from matplotlib.figure import Figure

        fsm = self.fault_signature.to_numpy()
        im = self.isolability.to_numpy()
        if ax is None:
            fig = Figure(figsize=(12.0, 0.45 * len(self.msos) + 4.0), layout="constrained")
            ax_fsm, ax_im = fig.subplots(1, 2, width_ratios=[1.4, 1.0])
        else:
            try:
                ax_fsm, ax_im = ax
            except (TypeError, ValueError):
                raise ValueError(
                    f"ax must be a pair of matplotlib Axes (signature, isolability), got {ax!r}"
                ) from None
            fig = ax_fsm.figure
        ylabels = [
            f"{n}: {lab}" for n, lab in zip(self.mso_names, self.residual_labels, strict=True)
        ]
        for ax, mat, rows, title in (
            (ax_fsm, fsm, ylabels, "Fault signature matrix (1: sensitive)"),
            (ax_im, im, list(FAULTS), "Isolability (1: row not isolable from column)"),
        ):
            ax.imshow(mat, cmap="Greys", vmin=0, vmax=1.6, aspect="auto")
            ax.set_xticks(range(len(FAULTS)), labels=list(FAULTS), rotation=40, ha="right")
            ax.set_yticks(range(len(rows)), labels=rows, fontsize=8)
            for (r, c), v in np.ndenumerate(mat):
                ax.text(c, r, str(int(v)), ha="center", va="center", fontsize=8)
            ax.set_title(title, fontsize=10)
        fig.suptitle(
            f"NHMS {self.kind}: redundancy {self.redundancy}, {len(self.msos)} MSO sets "
            f"({self.causality} causality)"
        )
        return fig


def structural_analysis(kind: str, *, causality: str = "mixed") -> StructuralReport:
    """Structural redundancy, MSO sets, fault signature and passive isolability.

    Parameters
    ----------
    kind : str
        One of :data:`KINDS` (see :func:`structural_model`).
    causality : str, default "mixed"
        ``"mixed"``: isolability from the fault signature of all MSO sets (equal to the
        toolbox's model-based analysis with mixed causality). ``"int"`` / ``"der"``: the
        toolbox's model-based isolability when residuals may only integrate / only
        differentiate. The fault signature always covers all MSO sets.

    Returns
    -------
    StructuralReport

    Raises
    ------
    ValueError
        If ``kind`` is not one of :data:`KINDS` or ``causality`` not one of
        :data:`CAUSALITIES`.

    Notes
    -----
    The toolbox's free function ``faultdiagnosistoolbox.IsolabilityMatrix`` (0.12.5) uses
    ``np.int``, which NumPy removed in 1.24, and raises ``AttributeError``; its method
    ``DiagnosisModel.IsolabilityAnalysisFSM`` applies the same rule (fault i is isolable from
    fault j when some residual is sensitive to i and not to j) and is used instead. Its
    docstring reads "1 if fault i can be isolated from fault j", but the code (and the
    diagonal of ones) give 1 when fault i *cannot* be isolated from fault j; this module uses
    the code's meaning.
    """
    kind = check_kind(kind)
    if not isinstance(causality, str) or causality not in CAUSALITIES:
        raise ValueError(
            f"causality must be one of {', '.join(map(repr, CAUSALITIES))}, got {causality!r}"
        )
    model = structural_model(kind)
    constraints = tuple(model.e)
    with quiet_toolbox():
        redundancy = int(model.Redundancy())
        raw = [sorted(int(i) for i in m) for m in model.MSO()]
        raw.sort(key=lambda m: (len(m), m))
        fsm = np.asarray(model.FSM(raw), dtype=np.int64)
        if causality == "mixed":
            im = model.IsolabilityAnalysisFSM(fsm, permute=False)
        else:
            im = model.IsolabilityAnalysis(causality=causality)
    im = np.asarray(im, dtype=np.int64)
    msos = tuple(tuple(constraints[i] for i in m) for m in raw)
    names = [f"MSO{i + 1}" for i in range(len(msos))]
    import pandas as pd

    fault_signature = pd.DataFrame(fsm, index=pd.Index(names, name="MSO"), columns=list(FAULTS))
    isolability = _fault_matrix(im)
    non_isolable = tuple(
        (FAULTS[i], FAULTS[j])
        for i in range(len(FAULTS))
        for j in range(len(FAULTS))
        if i != j and im[i, j]
    )
    return StructuralReport(
        kind=kind,
        causality=causality,
        constraints=constraints,
        unknowns=tuple(model.x),
        known=tuple(model.z),
        fault_locations=dict(FAULT_LOCATIONS[kind]),
        redundancy=redundancy,
        msos=msos,
        residual_labels=tuple(_residual_label(kind, m, constraints) for m in msos),
        fault_signature=fault_signature,
        isolability=isolability,
        non_isolable=non_isolable,
    )
