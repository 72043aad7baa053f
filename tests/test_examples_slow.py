"""The IVF examples at their full budgets: IVFCallback() tracks Monte Carlo success (issue 15).

Slow (minutes each on 2 cores); run with ``make test-slow``. Each example trains an option
policy that succeeds from part of S0 only, so matching it takes more than predicting one
constant: the IVF's values must rank the successful (option, start state) pairs above the
failed ones and beat every constant predictor's mean absolute error (for 0/1 outcomes the best
constant scores min(p, 1 - p)). The issue's aim, an MAE below 0.1, is not met at these budgets
(docs/learners.md has the measurements); that test is a strict xfail, so meeting it shows.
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


@pytest.mark.parametrize("name", EXAMPLES)
def test_ivf_defaults_track_monte_carlo_success(name: str) -> None:
    out = _run(name)
    p = out["success"]
    assert 0.05 < p < 0.95, out  # a policy with something to tell apart
    assert out["auc"] >= 0.8, out
    assert out["mae"] < 0.8 * min(p, 1 - p), out


@pytest.mark.parametrize("name", EXAMPLES)
@pytest.mark.xfail(strict=True, reason="issue 15's aim (MAE < 0.1) is not met: docs/learners.md")
def test_ivf_mae_meets_the_issues_aim(name: str) -> None:
    assert _run(name)["mae"] < 0.1
