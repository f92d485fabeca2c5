"""The paper's published numbers: DR-WLC's Tables 1 and 2, the one place they live.

Transcribed from the paper's LaTeX (``../shared/paper/dr-wlc.tex``, tables ``tab:1`` and
``tab:2``); tests/test_paper.py parses those tables and holds every number here to them.
`benchmarks/table1.py`, `benchmarks/table2.py` and the evaluate stage's reports/tables.md
import them from here.

What the numbers are (the paper's Sections IV-B and IV-C):

* ``map``: the paper's "mAP (mean Average Precision)" of the detection; it does not say over
  which IoU thresholds. Ours is COCO mAP over IoU 0.5:0.95 (pycocotools), the stricter reading.
* ``theta_deg``, ``phi_deg``: mean absolute viewpoint errors in degrees ("Ave deg").
* ``gamma``: listed under "Ave deg (deg)" too, but gamma is the E-NeRF's rendering radius, a
  distance: the mean absolute error of the predicted radius in the E-NeRF's scene units. The
  paper fixes gamma at the observation radius for every training and evaluation view ("gamma
  is fixed and equal to the observation radius of E-NeRF"), so it is the error of predicting a
  constant, and the scale of those units (a LEGO locomotive's capture) is not given. Ours,
  ``gamma_abs_err``, is in this project's scene units (metres; rig radius 1.3) and our clean
  and scenes sets vary the distance: the two gamma columns are not on one scale.
* Evaluation: Table 1 on 1800 random E-NeRF renders, Table 2 on 5400 others, boxed by the
  watch stage's morphology (our ``paper`` set); training 1000 epochs at learning rate 0.001.
"""

from __future__ import annotations

from dataclasses import dataclass

STRATEGIES = ("loop", "helix", "random")
STAGES = ("learn", "check")   # the paper's "After Stage": Learning, Checking

# Table 1: the four (theta_step, phi_step) settings in degrees, in the paper's row order,
# and their view counts (`drwlc.watch.strategies.view_counts`: 360 / theta_step x (90 / phi_step + 1)).
TABLE1_STEPS = ((10, 30), (5, 30), (10, 15), (5, 15))
TABLE1_VIEWS = {(10, 30): 144, (5, 30): 288, (10, 15): 252, (5, 15): 504}
TABLE1_EVAL_IMAGES = 1800
TRAIN_EPOCHS = 1000           # "The training epochs of all strategies are 1000"
TRAIN_LR = 0.001

# Table 2's setting: every strategy at theta 2 / phi 5 deg (3420 views), Checking with R = 5000.
TABLE2_THETA_STEP = 2
TABLE2_PHI_STEP = 5
TABLE2_VIEWS = 3420
TABLE2_R = 5000
TABLE2_EVAL_IMAGES = 5400


@dataclass(frozen=True)
class Published:
    """One row of a paper table: mAP, mean theta / phi errors (deg), mean gamma error (NeRF units)."""

    map: float
    theta_deg: float
    phi_deg: float
    gamma: float


# Our metric (`drwlc.evaluation.metrics.score`) that stands beside each of the paper's columns.
OUR_METRIC = {"map": "map", "theta_deg": "theta_mean_deg", "phi_deg": "phi_mean_deg", "gamma": "gamma_abs_err"}
COLUMN_LABELS = {"map": "mAP", "theta_deg": "theta err (deg)", "phi_deg": "phi err (deg)",
                 "gamma": "gamma err (scene units)"}

# Table 1: (strategy, theta_step, phi_step) -> after Learning.
TABLE1 = {
    ("loop", 10, 30): Published(0.558, 37.445, 6.177, 0.694),
    ("helix", 10, 30): Published(0.577, 35.100, 6.911, 0.705),
    ("random", 10, 30): Published(0.509, 23.961, 3.460, 0.541),
    ("loop", 5, 30): Published(0.523, 17.235, 5.881, 0.610),
    ("helix", 5, 30): Published(0.576, 20.037, 5.459, 0.652),
    ("random", 5, 30): Published(0.584, 15.961, 2.296, 0.568),
    ("loop", 10, 15): Published(0.517, 15.475, 3.450, 0.628),
    ("helix", 10, 15): Published(0.432, 19.286, 2.203, 0.652),
    ("random", 10, 15): Published(0.586, 21.657, 2.465, 0.542),
    ("loop", 5, 15): Published(0.472, 11.806, 4.208, 0.602),
    ("helix", 5, 15): Published(0.650, 6.981, 3.163, 0.615),
    ("random", 5, 15): Published(0.523, 10.371, 2.327, 0.583),
}

# Table 1's second part: each strategy's global average over the four settings.
TABLE1_GLOBAL = {
    "loop": Published(0.518, 20.490, 4.929, 0.634),
    "helix": Published(0.559, 20.351, 4.434, 0.656),
    "random": Published(0.551, 17.988, 2.637, 0.559),
}

# Table 2: (stage, strategy) -> at theta 2 / phi 5 (3420 views), Checking with R = 5000.
TABLE2 = {
    ("learn", "loop"): Published(0.772, 9.676, 3.222, 0.582),
    ("learn", "helix"): Published(0.831, 9.789, 2.017, 0.518),
    ("learn", "random"): Published(0.804, 7.018, 1.896, 0.613),
    ("check", "loop"): Published(0.798, 5.959, 1.864, 0.615),
    ("check", "helix"): Published(0.843, 3.261, 1.156, 0.606),
    ("check", "random"): Published(0.850, 1.981, 0.977, 0.507),
}

UNITS_NOTE = ("mAP: ours is COCO mAP over IoU 0.5:0.95 (pycocotools); the paper does not name its IoU "
              "thresholds. theta and phi errors: mean absolute, degrees (theta wrap-aware). gamma: the "
              "mean absolute error of the camera distance in scene units; the paper lists it under "
              "\"Ave deg\" but it is a distance in its E-NeRF's units, with gamma fixed at the observation "
              "radius, while ours is in metres (rig radius 1.3): the gamma columns are not on one scale. "
              "The paper's object is a LEGO locomotive, ours the pybullet racecar.")


def paper_value(row: Published | None, our_metric: str) -> float | None:
    """The paper's number for one of our metric names (``map``, ``theta_mean_deg``, ...), or None."""
    if row is None:
        return None
    for column, ours in OUR_METRIC.items():
        if ours == our_metric:
            return getattr(row, column)
    return None


PUBLISHED_DIGITS = 3  # every number of the paper's tables has three decimals


def fmt(value: float | None, digits: int = 3) -> str:
    """A table number: `digits` decimals, or "-" when there is none."""
    return "-" if value is None else f"{value:.{digits}f}"


def published(value: float) -> str:
    """A paper number as the paper prints it (three decimals), in parentheses."""
    return f"({value:.{PUBLISHED_DIGITS}f})"


def beside(ours: float | None, theirs: float | None, digits: int = 3) -> str:
    """A table cell with ours first (`digits` decimals) and the paper's in parentheses:
    ``0.883 (0.772)``; ours alone where the paper has no number."""
    return fmt(ours, digits) if theirs is None else f"{fmt(ours, digits)} {published(theirs)}"
