"""Scenarios: the paper's simulated case (Sec. VI) and the Monte Carlo benchmark's fault set.

All scenarios run the plant with the test rig's base leakage (docs/MODEL.md#base-leakage,
:meth:`NHMSParameters.with_base_leakage`) at rest with a constant valve opening and an 80 bar
supply; the residual model uses the same nominal parameters.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..faults import Fault, FrictionFault, LeakageFault, SensorFault
from ..params import NHMSParameters
from ..simulator import SensorNoise

__all__ = [
    "BENCHMARK_SCENARIOS",
    "PAPER",
    "PaperCase",
    "Scenario",
    "benchmark_scenarios",
    "paper_scenario",
]


@dataclass(frozen=True)
class PaperCase:
    """The numbers of the paper's simulated case (Sec. VI, Figs. 6-9), units s, bar, cm^3/s/bar."""

    duration: float = 20.0
    dt: float = 1e-3
    supply: float = 80.0
    fault_start: float = 14.0
    fault_end: float = 15.0
    fault_size: float = 0.1
    pressure_std: float = 0.0963
    fig7_end: float = 14.3
    fig7_first_candidate: float = 13.1
    fixed_threshold: float = 100.0
    delta: float = 50.0
    h: float = 90.0
    gamma0: float = 30.0
    h1: float = 30.0
    h2: float = 15.0
    # Experiment (Figs. 10-11): Delta cL = +0.2 from 22.5 s to 25.6 s, h1 = 10.
    exp_fault_start: float = 22.5
    exp_fault_end: float = 25.6
    exp_fault_size: float = 0.2
    exp_h1: float = 10.0

    @property
    def fault(self) -> LeakageFault:
        return LeakageFault(self.fault_start, self.fault_size, end=self.fault_end)

    @property
    def noise(self) -> SensorNoise:
        return SensorNoise(pressure_std=self.pressure_std)

    @property
    def window(self) -> int:
        """Samples from the first Fig. 7 candidate to the Fig. 7 end time, inclusive (1201)."""
        return round((self.fig7_end - self.fig7_first_candidate) / self.dt) + 1


PAPER = PaperCase()

#: The paper's reported numbers (docs/MODEL.md#paper-numbers), s unless stated.
PAPER_VALUES: dict[str, float] = {
    "glrt_max": 71.53,
    "glrt_argmax_time": 14.0,
    "fixed_threshold_delay": 0.4,
    "adaptive_detection_delay": 0.2,
    "adaptive_reversion_time": 0.25,
    "experiment_detection_delay": 0.16,
    "experiment_reversion_time": 0.2,
    "false_alarms": 0,
}
__all__ += ["PAPER_VALUES"]

#: A valve opening where Eq. (29) holds (validity ratio << 1), for the reference validation, m.
REFERENCE_VALVE = 2e-4


def plant_parameters() -> NHMSParameters:
    """Table I with the test rig's base leakage 0.19 cm^3/s/bar (docs/MODEL.md#base-leakage)."""
    return NHMSParameters.with_base_leakage()


__all__ += ["plant_parameters"]


@dataclass(frozen=True)
class Scenario:
    """One Monte Carlo scenario.

    Parameters
    ----------
    name : str
        Identifier used in tables.
    faults : tuple of Fault
        Fault schedule (empty: fault-free, used for false alarms).
    kind : str
        Family, e.g. "fault_free", "leak_step", "leak_ramp", "friction", "sensor".
    size : float
        A size for plots (fault magnitude in its own unit, 0 when fault-free).
    """

    name: str
    faults: tuple[Fault, ...] = field(default=())
    kind: str = "fault_free"
    size: float = 0.0

    @property
    def fault_free(self) -> bool:
        return len(self.faults) == 0


def paper_scenario() -> Scenario:
    """The paper's simulated fault: Delta cL = +0.1 from 14 s to 15 s."""
    return Scenario("leak_step_0.1", (PAPER.fault,), "leak_step", 0.1)


def benchmark_scenarios() -> tuple[Scenario, ...]:
    """The default benchmark set (faults between 14 s and 15 s of a 20 s run unless stated)."""
    s, e = PAPER.fault_start, PAPER.fault_end
    return (
        Scenario("fault_free", (), "fault_free", 0.0),
        Scenario("leak_step_0.05", (LeakageFault(s, 0.05, end=e),), "leak_step", 0.05),
        paper_scenario(),
        Scenario("leak_step_0.2", (LeakageFault(s, 0.2, end=e),), "leak_step", 0.2),
        Scenario("leak_ramp_0.1", (LeakageFault(s, 0.1, end=e, ramp=0.5),), "leak_ramp", 0.1),
        Scenario(
            "leak_intermittent_0.1",
            tuple(LeakageFault(s + a, 0.1, end=s + a + 0.2) for a in (0.0, 0.4, 0.8)),
            "leak_intermittent",
            0.1,
        ),
        Scenario(
            "friction_x2",
            (FrictionFault(s, end=e, coulomb=2.0, stiction=2.0, viscous=2.0),),
            "friction",
            2.0,
        ),
        Scenario(
            "pressure_bias_0.05",
            (SensorFault("pressure", s, end=e, bias=0.05),),
            "sensor",
            0.05,
        ),
        Scenario(
            "pressure_noise_x2",
            (SensorFault("pressure", s, end=e, noise_scale=2.0),),
            "sensor",
            2.0,
        ),
    )


BENCHMARK_SCENARIOS = benchmark_scenarios()
