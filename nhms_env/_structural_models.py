"""The NHMS as symbolic models of the Fault Diagnosis Toolbox (``faultdiagnosistoolbox``),
for :mod:`nhms_env.structural`: the paper's dynamic model (Eqs. 1-14), its steady state
(Eqs. 18-26) and the dynamic model with Eq. (16)'s unknowns, with the fault variables of the
built-in fault kinds. The only module that imports the toolbox, and only when a model is built.
"""

from __future__ import annotations

import contextlib
import io
import warnings
from collections.abc import Iterator
from typing import Any

from .faults import BUILTIN_FAULTS

__all__ = ["FAULTS", "FAULT_LOCATIONS", "KINDS", "check_kind", "quiet_toolbox", "structural_model"]

KINDS: tuple[str, ...] = ("dynamic", "steady_state", "dynamic_eq16")
"""Allowed ``kind`` arguments of :func:`structural_model` and :func:`structural_analysis`."""

FAULTS: tuple[str, ...] = tuple(k.name for k in BUILTIN_FAULTS)
"""Fault names, in column order: the built-in kinds' declared names (the simulator's labels)."""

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

_KNOWN = ["y1", "y2", "u1", "u2"]


def _toolbox() -> Any:
    import faultdiagnosistoolbox as fdt

    return fdt


@contextlib.contextmanager
def quiet_toolbox() -> Iterator[None]:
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
    with quiet_toolbox():
        return fdt.DiagnosisModel(model_def, name=name)


def check_kind(kind: object) -> str:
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
    kind = check_kind(kind)
    if kind == "steady_state":
        return _steady_state_model()
    return _dynamic_model(g_unknown=kind == "dynamic")
