"""Structural analysis and passive isolability of the NHMS (paper Sec. III).

The models are built with the Fault Diagnosis Toolbox (``faultdiagnosistoolbox``), the field's
own tool for structural analysis; this is the only module of the project that imports it, and
it imports it (and pandas) only when a model is built, so that importing the constants
below stays fast.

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

import contextlib
import io
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .faults import BUILTIN_FAULTS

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

KINDS: tuple[str, ...] = ("dynamic", "steady_state", "dynamic_eq16")
"""Allowed ``kind`` arguments of :func:`structural_model` and :func:`structural_analysis`."""

FAULTS: tuple[str, ...] = tuple(k.name for k in BUILTIN_FAULTS)
"""Fault names, in column order: the built-in kinds' declared names (the simulator's labels)."""

CAUSALITIES: tuple[str, ...] = ("mixed", "int", "der")
"""Causality assumptions of the toolbox's isolability analysis (mixed, integral, derivative)."""

# The constraint of the dynamic model in which each fault target enters.
_TARGET_CONSTRAINT = {"cL": "c3", "Fc": "c4", "y1": "m1", "y2": "m2", "valve": "a1", "supply": "a2"}
_DYNAMIC_LOCATIONS = {k.name: _TARGET_CONSTRAINT[k.targets[0]] for k in BUILTIN_FAULTS}
FAULT_LOCATIONS: dict[str, dict[str, str]] = {
    "dynamic": _DYNAMIC_LOCATIONS,
    "steady_state": {**_DYNAMIC_LOCATIONS, "leakage": "s4", "friction": "s1"},
    # the same constraints as "dynamic"; only the unknown set differs
    "dynamic_eq16": dict(_DYNAMIC_LOCATIONS),
}
"""Constraint in which each fault enters, per kind of model."""

# The toolbox prints this (and only this) when a variable is both a derivative and a
# differentiated state, as ẏ is in d1/d2. The analyses used here are unaffected (the tests check
# that a first-order rewrite gives the same redundancy, MSO sets and isolability), so it is
# swallowed; anything else the toolbox prints is re-raised as a warning.
_KNOWN_TOOLBOX_OUTPUT = (
    "The model has higher order derivatives, please rewrite as a set of first order "
    "differential equations"
)

# Balance equations that a residual is "built from" (the paper's unmatched constraints) and
# the name of the residual, per kind.
_BALANCES: dict[str, dict[str, str]] = {
    "steady_state": {"s3": "Eq. (20) friction", "s4": "Eq. (21) leakage"},
    "dynamic": {"c2": "Eq. (2) force balance", "c3": "Eq. (3) pressure dynamics"},
    "dynamic_eq16": {"c2": "Eq. (2) force balance", "c3": "Eq. (3) pressure dynamics"},
}

_KNOWN = ["y1", "y2", "u1", "u2"]


def _toolbox() -> Any:
    import faultdiagnosistoolbox as fdt

    return fdt


@contextlib.contextmanager
def _quiet_toolbox() -> Iterator[None]:
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        yield
    rest = "\n".join(
        line
        for line in buffer.getvalue().splitlines()
        if line.strip() and line.strip() != _KNOWN_TOOLBOX_OUTPUT
    )
    if rest:
        warnings.warn(f"faultdiagnosistoolbox: {rest}", RuntimeWarning, stacklevel=3)


def _diagnosis_model(
    fdt: Any, unknowns: list[str], params: list[str], rels: list[Any], name: str
) -> Any:
    """The toolbox's symbolic model of ``rels`` with the NHMS faults and known signals."""
    model_def = {
        "type": "Symbolic",
        "x": unknowns,
        "f": [f"f_{n}" for n in FAULTS],
        "z": list(_KNOWN),
        "parameters": params,
        "rels": rels,
    }
    with _quiet_toolbox():
        return fdt.DiagnosisModel(model_def, name=name)


def _check_kind(kind: object) -> str:
    if not isinstance(kind, str) or kind not in KINDS:
        raise ValueError(f"kind must be one of {', '.join(map(repr, KINDS))}, got {kind!r}")
    return kind


def _fault_symbols(sym: Any) -> dict[str, Any]:
    return {name: sym.Symbol(f"f_{name}") for name in FAULTS}


def _orifice(s: dict[str, Any], sym: Any) -> Any:
    # Eq. (1) / (19) as printed, in hydraulic units.
    return (
        6000
        * sym.sqrt(10)
        * s["Cd"]
        * s["w"]
        * s["x_v"]
        * sym.sqrt((s["p"] - sym.sign(s["x_v"]) * s["p_L"]) / s["rho"])
    )


def _measurements(s: dict[str, Any], f: dict[str, Any]) -> list[Any]:
    return [
        -s["y1"] + s["y"] + f["position_sensor"],  # m1
        -s["y2"] + s["p_L"] + f["pressure_sensor"],  # m2
        -s["u1"] + s["x_v"] + f["valve_actuator"],  # a1
        -s["u2"] + s["p"] + f["supply_actuator"],  # a2
    ]


def _dynamic_model(
    *,
    g_unknown: bool = True,
    merge_c5_c6: bool = False,
    first_order: bool = False,
    friction_in: str = "c4",
) -> Any:
    """Build the dynamic DiagnosisModel; the keyword variants exist to check the analysis."""
    fdt = _toolbox()
    import sympy as sym

    unknowns = ["Q_L", "x_v", "F_fric", "z", "zdot", "y", "ydot", "yddot", "p_L", "pLdot", "p"]
    if g_unknown and not merge_c5_c6:
        unknowns.append("g")
    if first_order:
        unknowns.append("dy")
    params = ["Cd", "w", "rho", "M", "A", "k", "d", "beta", "Vt", "cL"]
    params += ["sigma0", "sigma1", "sigma2", "Fc", "Fs", "vs"]
    if not g_unknown:
        params.append("g")
    s = {n: sym.Symbol(n) for n in unknowns + _KNOWN + params}
    f = _fault_symbols(sym)
    f_c4 = f["friction"] if friction_in == "c4" else 0
    f_c6 = f["friction"] if friction_in == "c6" else 0

    g_expr = (s["Fc"] + f_c6) / s["sigma0"] + (s["Fs"] - s["Fc"]) / s["sigma0"] * sym.exp(
        -sym.Abs(s["ydot"]) / s["vs"]
    )
    c5_g = g_expr if merge_c5_c6 else s["g"]
    rels: list[Any] = [
        -s["Q_L"] + _orifice(s, sym),  # c1
        -s["yddot"]
        + (s["A"] * s["p_L"] / 10 - s["k"] * s["y"] - s["d"] * s["ydot"] - s["F_fric"])
        / s["M"],  # c2
        -s["pLdot"]
        + 4
        * s["beta"]
        / s["Vt"]
        * (
            s["Q_L"] * sym.Rational(50, 3)
            - s["A"] * s["ydot"]
            - (s["cL"] + f["leakage"]) * s["p_L"]
        ),  # c3
        -s["F_fric"]
        + s["sigma0"] * s["z"]
        + s["sigma1"] * s["zdot"]
        + s["sigma2"] * s["ydot"]
        + f_c4,  # c4
        -s["zdot"] + s["ydot"] - sym.Abs(s["ydot"]) / c5_g * s["z"],  # c5
    ]
    names = ["c1", "c2", "c3", "c4", "c5" if not merge_c5_c6 else "c5c6"]
    if not merge_c5_c6:
        rels.append(-s["g"] + g_expr)  # c6
        names.append("c6")
    rels += _measurements(s, f)
    names += ["m1", "m2", "a1", "a2"]
    if first_order:
        # d1 split into dy = d(y)/dt and the identity ẏ = dy, as the toolbox prefers.
        rels += [fdt.DiffConstraint("dy", "y"), -s["dy"] + s["ydot"]]
        names += ["d1", "d1_identity"]
    else:
        rels.append(fdt.DiffConstraint("ydot", "y"))
        names.append("d1")
    rels += [
        fdt.DiffConstraint("yddot", "ydot"),
        fdt.DiffConstraint("pLdot", "p_L"),
        fdt.DiffConstraint("zdot", "z"),
    ]
    names += ["d2", "d3", "d4"]
    model = _diagnosis_model(fdt, unknowns, params, rels, "NHMS dynamic (Eqs. 1-14)")
    model.e = names
    return model


def _steady_state_model() -> Any:
    fdt = _toolbox()
    import sympy as sym

    unknowns = ["Q_L", "x_v", "F_fric", "y", "ydot", "p_L", "p"]
    params = ["Cd", "w", "rho", "A", "k", "d", "cL", "sigma2", "Fc", "Fs", "vs"]
    s = {n: sym.Symbol(n) for n in unknowns + _KNOWN + params}
    f = _fault_symbols(sym)
    # σ0·g(ẏ): Eq. (18) as printed drops σ0 (docs/MODEL.md#eq18-sigma0).
    sigma0_g = s["Fc"] + (s["Fs"] - s["Fc"]) * sym.exp(-sym.Abs(s["ydot"]) / s["vs"])
    rels: list[Any] = [
        -s["F_fric"] + sigma0_g * sym.sign(s["ydot"]) + s["sigma2"] * s["ydot"] + f["friction"],
        -s["Q_L"] + _orifice(s, sym),  # s2
        s["A"] * s["p_L"] / 10 - s["k"] * s["y"] - s["d"] * s["ydot"] - s["F_fric"],  # s3
        s["Q_L"] * sym.Rational(50, 3)
        - s["A"] * s["ydot"]
        - (s["cL"] + f["leakage"]) * s["p_L"],  # s4
        *_measurements(s, f),
        fdt.DiffConstraint("ydot", "y"),  # d1
    ]
    model = _diagnosis_model(fdt, unknowns, params, rels, "NHMS steady state (Eqs. 18-26)")
    model.e = ["s1", "s2", "s3", "s4", "m1", "m2", "a1", "a2", "d1"]
    return model


def structural_model(kind: str) -> Any:
    """Return the toolbox's diagnosis model of the NHMS.

    Parameters
    ----------
    kind : str
        ``"dynamic"`` (paper Eqs. 1-14, g an unknown), ``"steady_state"`` (Eqs. 18-26) or
        ``"dynamic_eq16"`` (Eqs. 1-14 with Eq. 16's unknowns taken literally, g not an
        unknown).

    Returns
    -------
    faultdiagnosistoolbox.DiagnosisModel
        A new symbolic model on every call (the toolbox's models are mutable). Its ``e``
        attribute holds the paper's constraint names, ``x`` the unknowns, ``z`` the known
        variables ``y1, y2, u1, u2`` and ``f`` the fault variables ``f_<fault>`` in the
        order of :data:`FAULTS`.

    Raises
    ------
    ValueError
        If ``kind`` is not one of :data:`KINDS`.

    Notes
    -----
    In the dynamic models ẏ is both the derivative of y (d1) and the state of d2; the toolbox
    prints a request to rewrite such models in first-order form. Redundancy, MSO sets, the
    fault signature and isolability are unchanged by that rewrite (checked in the tests), so
    the message is suppressed; the toolbox's ``LumpDynamics`` and code generation, however,
    assume first-order form and should not be used on these models.
    """
    kind = _check_kind(kind)
    if kind == "steady_state":
        return _steady_state_model()
    return _dynamic_model(g_unknown=kind == "dynamic")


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
        with _quiet_toolbox():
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

    def plot(self) -> Figure:
        """Fault signature matrix and isolability matrix as images.

        Returns
        -------
        matplotlib.figure.Figure
            Built with ``matplotlib.figure.Figure`` (no pyplot), so it works headless.
        """
        from matplotlib.figure import Figure

        fsm = self.fault_signature.to_numpy()
        im = self.isolability.to_numpy()
        fig = Figure(figsize=(12.0, 0.45 * len(self.msos) + 4.0), layout="constrained")
        ax_fsm, ax_im = fig.subplots(1, 2, width_ratios=[1.4, 1.0])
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
    kind = _check_kind(kind)
    if not isinstance(causality, str) or causality not in CAUSALITIES:
        raise ValueError(
            f"causality must be one of {', '.join(map(repr, CAUSALITIES))}, got {causality!r}"
        )
    model = structural_model(kind)
    constraints = tuple(model.e)
    with _quiet_toolbox():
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
