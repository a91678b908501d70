"""Every number the paper reports that our report puts beside ours (Tables 1-5, the simulation averages, the pairs).

Source: /work/shared/paper/iail-paper.txt (Results; Materials and Methods, "Statistical analysis"). Values are copied
as printed. Robot names are ours: the paper's Pepper, Drone, Carter and Wheeled Biped are monitor_pepper,
monitor_drone, monitor_carter and monitor_biped; its three UR5 arms are ur5_left, ur5_center, ur5_right; its team
robots Tello, Dual-Arm, Spark (demonstrators) and Cuboat, Single-Arm, Pepper, Diablo (learners) are tello, dual_arm,
spark, cuboat, single_arm, pepper, diablo.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

MONITOR_ROBOTS = ("monitor_pepper", "monitor_drone", "monitor_carter", "monitor_biped")
PICKING_ROBOTS = ("ur5_left", "ur5_center", "ur5_right")
TEAM_DEMONSTRATORS = ("tello", "dual_arm", "spark")
TEAM_LEARNERS = ("cuboat", "single_arm", "pepper", "diablo")
PAPER_NAMES = {
    "monitor_pepper": "Pepper",
    "monitor_drone": "Drone",
    "monitor_carter": "Carter",
    "monitor_biped": "Wheeled Biped",
    "ur5_left": "UR5 left",
    "ur5_center": "UR5 center",
    "ur5_right": "UR5 right",
    "tello": "Tello",
    "dual_arm": "Dual-Arm",
    "spark": "Spark",
    "cuboat": "Cuboat",
    "single_arm": "Single-Arm",
    "pepper": "Pepper",
    "diablo": "Diablo",
}

RUNS_PER_PAIR = 500  # per pair and seed (Figs. 4C, 5C: N = 1500 over three seeds)
SEEDS = 3
TEAM_SCENARIOS = 30


class Pair(NamedTuple):
    """An ordered imitation case: the learner imitates the demonstrator."""

    demonstrator: str
    learner: str

    def label(self) -> str:
        names = (PAPER_NAMES.get(r, r) for r in (self.demonstrator, self.learner))
        return " → ".join(names)


MONITOR_PAIRS = tuple(Pair(d, le) for d in MONITOR_ROBOTS for le in MONITOR_ROBOTS)  # 16 ordered pairs
PICKING_PAIRS = tuple(Pair(d, le) for d in PICKING_ROBOTS for le in PICKING_ROBOTS)  # 9 ordered pairs

# "Pepper-Wheeled Biped, Pepper-Carter, Drone-Wheeled Biped, and Drone-Carter pairs, with each robot acting as both
# learner and demonstrator, for a total of eight imitation cases" (table S3, against density).
_MISMATCH = (
    ("monitor_pepper", "monitor_biped"),
    ("monitor_pepper", "monitor_carter"),
    ("monitor_drone", "monitor_biped"),
    ("monitor_drone", "monitor_carter"),
)
DISTRIBUTION_MISMATCH_PAIRS = tuple(p for a, b in _MISMATCH for p in (Pair(a, b), Pair(b, a)))
# "Pepper-Wheeled Biped, Pepper-Carter, Carter-Pepper, and Carter-Drone, where the former (as learner) lacked the
# capability ... demonstrated by the latter (as demonstrator)" (table S4, against description).
CAPABILITY_MISMATCH_PAIRS = (
    Pair("monitor_biped", "monitor_pepper"),
    Pair("monitor_carter", "monitor_pepper"),
    Pair("monitor_pepper", "monitor_carter"),
    Pair("monitor_drone", "monitor_carter"),
)


@dataclass(frozen=True)
class PaperAverage:
    """An unweighted average difference the paper reports over highlighted pairs, with CI, SD and range."""

    world: str
    baseline: str
    pairs: tuple[Pair, ...]
    mean: float
    ci: tuple[float, float]
    sd: float
    value_range: tuple[float, float]
    note: str = ""


SIM_AVERAGES = (
    PaperAverage("monitoring", "density", DISTRIBUTION_MISMATCH_PAIRS, 1.40, (1.01, 1.79), 0.47, (0.86, 2.00)),
    PaperAverage(
        "monitoring",
        "description",
        CAPABILITY_MISMATCH_PAIRS,
        0.94,
        (0.84, 1.04),
        0.63,
        (0.85, 1.00),
        note="SD as printed; CI (0.84, 1.04) over 4 pairs and range 0.85-1.00 imply SD ~0.063",
    ),
    PaperAverage("picking", "density", PICKING_PAIRS, 1.11, (1.08, 1.14), 0.04, (1.02, 1.18)),
    PaperAverage("picking", "description", PICKING_PAIRS, 0.63, (0.55, 0.70), 0.10, (0.47, 0.74)),
)


def paper_average(world: str, baseline: str) -> PaperAverage:
    for avg in SIM_AVERAGES:
        if avg.world == world and avg.baseline == baseline:
            return avg
    raise KeyError(f"{world}/{baseline}")


@dataclass(frozen=True)
class Table1Row:
    """Table 1: mean achieved trials +- SD over three seeds out of the applicable scenarios, and the rate."""

    name: str
    scenarios: int
    mean: float
    sd: float
    rate: float


TABLE1 = (
    Table1Row("Task success", 24, 22.0, 1.00, 0.92),
    Table1Row("Best adaptation", 30, 26.33, 1.15, 0.88),
    Table1Row("Same item available", 11, 9.33, 0.58, 0.85),
    Table1Row("Same-class item available", 13, 11.33, 1.15, 0.87),
    Table1Row("Completion infeasible", 6, 5.67, 0.58, 0.94),
)

# Table 2: share of (successful) scenarios in which each learner was assigned each phase; None is the paper's dash.
# Pepper's delivery is 50% of its own picks plus 21% handovers from Single-Arm.
TABLE2 = {
    "cuboat": {"monitoring": 0.38, "picking": None, "delivery": None, "delivery_handover": None, "feasible": 1.0},
    "diablo": {"monitoring": 0.62, "picking": None, "delivery": 0.29, "delivery_handover": None, "feasible": 1.0},
    "single_arm": {"monitoring": None, "picking": 0.50, "delivery": None, "delivery_handover": None, "feasible": 1.0},
    "pepper": {"monitoring": None, "picking": 0.50, "delivery": 0.50, "delivery_handover": 0.21, "feasible": 1.0},
}

# Table 3.
GLOBAL_INTERCLASS = (0.997, 0.003)
SEPARATION_RATIO = 3.764
ALIGNMENT_RATIO = 3.046
LATENT_SAMPLES = 120  # three held-out trajectories per robot per task

# Table 4: task -> ((intraclass mean, SD), (cross-embodiment error mean, SD)); keys are `latent_metrics.task_key`.
TABLE4 = {
    "monitoring:M1": ((0.375, 0.006), (0.499, 0.008)),
    "monitoring:M2": ((0.356, 0.002), (0.475, 0.002)),
    "monitoring:M3": ((0.290, 0.007), (0.484, 0.012)),
    "monitoring:M4": ((0.276, 0.003), (0.460, 0.005)),
    "prepare_handover": ((0.352, 0.007), (0.469, 0.009)),
    "complete_handover": ((0.226, 0.006), (0.301, 0.008)),
    "delivery:D1": ((0.023, 0.003), (0.031, 0.004)),
    "delivery:D2": ((0.023, 0.002), (0.030, 0.002)),
}

# Table 5: item class -> (intraclass same item, intraclass same class, error same item, error same class), each
# (mean, SD). The text quotes the cup's same-item intraclass as 0.119 +- 0.044; the table prints 0.110.
TABLE5 = {
    "wood_block": ((0.018, 0.003), (0.230, 0.014), (0.055, 0.011), (0.162, 0.021)),
    "cup": ((0.110, 0.044), (0.499, 0.034), (0.297, 0.030), (0.423, 0.010)),
    "glue_gun": ((0.022, 0.01), (0.280, 0.005), (0.051, 0.005), (0.373, 0.007)),
    "tape": ((0.019, 0.003), (0.235, 0.027), (0.061, 0.009), (0.358, 0.005)),
    "paint": ((0.120, 0.128), (0.271, 0.006), (0.103, 0.076), (0.180, 0.053)),
}

# The monitoring world's per-robot share of trajectories monitoring the blue box (rest: red box), Fig. 4B.
MONITOR_BLUE_SHARE = {"monitor_pepper": 1.0, "monitor_drone": 0.9, "monitor_carter": 0.0, "monitor_biped": 0.1}
