"""The IVF examples at their full budgets: IVFCallback() tracks Monte Carlo success (issue 15).

Slow (minutes each on 2 cores); run with ``make test-slow``. Each example trains an option
policy that succeeds from part of S0 only, so matching it takes more than predicting one
constant: the IVF's values must rank the successful (option, start state) pairs above the
failed ones and beat every constant predictor's mean absolute error (for 0/1 outcomes the best
constant scores min(p, 1 - p)). What is not met at these budgets (the point mass against the
constants; the issue's aim, an MAE below 0.1) is a strict xfail, so meeting it shows.
"""

from __future__ import annotations

import functools

import pytest

from tests.test_examples import load

pytestmark = pytest.mark.slow
EXAMPLES = ["ivf_callback_four_rooms", "ivf_callback_point_mass"]


@functools.cache
def _run(name: str) -> dict[str, float]:
    mod = load(name)
    return mod.main(mod.Config())


#: AUC floors. An untrained or broken IVF (values that ignore the state) scores about 0.5;
#: measured: FourRooms 0.906 (seeded; two unseeded runs 0.919, 0.890), point mass 0.787
#: (seeded; unseeded 0.826, 0.801, 0.779).
MIN_AUC = {"ivf_callback_four_rooms": 0.85, "ivf_callback_point_mass": 0.7}


@pytest.mark.parametrize("name", EXAMPLES)
def test_ivf_values_rank_the_successful_pairs_first(name: str) -> None:
    out = _run(name)
    assert 0.05 < out["success"] < 0.95, out  # a policy with something to tell apart
    assert out["auc"] >= MIN_AUC[name], out


NOT_BELOW_CONSTANTS = pytest.mark.xfail(
    strict=True,
    reason="point mass at 5,000 steps: MAE 0.31 against 0.28 for the constant 0 (its policy "
    "still changes fast; docs/learners.md)",
)


@pytest.mark.parametrize(
    "name",
    ["ivf_callback_four_rooms", pytest.param("ivf_callback_point_mass", marks=NOT_BELOW_CONSTANTS)],
)
def test_ivf_mae_beats_every_constant_predictor(name: str) -> None:
    out = _run(name)
    p = out["success"]
    assert out["mae"] < 0.8 * min(p, 1 - p), out  # the best constant for 0/1 outcomes: min(p, 1-p)


@pytest.mark.parametrize("name", EXAMPLES)
@pytest.mark.xfail(strict=True, reason="issue 15's aim (MAE < 0.1) is not met: docs/learners.md")
def test_ivf_mae_meets_the_issues_aim(name: str) -> None:
    assert _run(name)["mae"] < 0.1
