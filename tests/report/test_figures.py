"""Outcome figures (Paper D Figs. 5 and 8) from their frames: the frame -> figure step."""

import math

import pandas as pd
import pytest

from tram.report.figures import _record, figure_outcomes
from tram.report.stats import wilson_interval
from tram.report.tables import Rate, Row
from tram.sim.paper_d.kind import OUTCOMES as PAPER_D

OUTCOMES = PAPER_D.labels

PNG = b"\x89PNG"


def _row(counts: dict[str, int], n: int) -> Row:
    """A table row with `counts` episodes per outcome out of n, intervals as tram computes."""
    rates = {}
    for o in OUTCOMES:
        k = counts.get(o, 0)
        lo, hi = wilson_interval(k, n)
        rates[o] = Rate(100 * k / n, 100 * lo, 100 * hi, math.nan, n)
    return Row(
        agent="qmdp-ie",
        profile="quick",
        thresholds={},
        seeds=3,
        episodes=n,
        rates=rates,
        success_time=12.5,
        success_time_sd=0.4,
        training_time_h=None,
        run_keys=[],
        code_versions=[],
    )


# Each outcome is 0 % at some points and above 0 % at others, and goal is 100 % at one point;
# n = 2000 and n = 10 are counts whose Wilson bounds at 0 and n came out off by rounding.
POINTS = [
    ({"goal": 10}, 10),
    ({"goal": 1979, "collision": 21}, 2000),
    ({"goal": 1900, "safe_stop": 60, "timeout": 40}, 2000),
    ({"goal": 7, "deadlock": 3}, 10),
]


@pytest.mark.parametrize(
    "x, values, xlabel",
    [
        ("n_cars", [1, 2, 3, 4], "cars on the crossing lane"),  # Fig. 5
        ("zeta_threshold", [0.0, 0.05, 0.1, 0.2], "zeta_threshold"),  # Fig. 8
    ],
)
def test_outcome_zero_at_some_points_only(tmp_path, x, values, xlabel):
    df = pd.DataFrame(
        [_record(x, v, "paperD-4cars", _row(c, n)) for v, (c, n) in zip(values, POINTS)]
    )
    assert (df["collision_pct"] == 0).any() and (df["collision_pct"] > 0).any()
    assert (df["goal_pct"] == 100).any()
    out = figure_outcomes(df, x, xlabel, tmp_path / "fig.png", "test")
    assert out.read_bytes()[:4] == PNG


def test_bounds_a_rounding_error_past_the_estimate_are_clipped(tmp_path):
    # A frame from elsewhere (e.g. a later paper's figure) whose bounds sit on the wrong side
    # of the estimate by a rounding error must still draw.
    df = pd.DataFrame(
        [_record("n_cars", v, "s", _row(c, n)) for v, (c, n) in zip([1, 2, 3, 4], POINTS)]
    )
    df.loc[0, "collision_lo"] = 1e-15
    df.loc[0, "goal_hi"] = 100 - 1e-12
    out = figure_outcomes(df, "n_cars", "cars", tmp_path / "fig.pdf", "test")
    assert out.read_bytes()[:4] == b"%PDF"
