"""The IVF examples at their full budgets: IVFCallback() tracks Monte Carlo success (issue 15).

Slow (minutes each on 2 cores); run with ``make test-slow``. The criterion is the issue's: the
mean absolute error between the IVF's values at the start states and the option policy's
measured success stays below 0.1, for a policy that succeeds from part of S0 only (so matching
it takes more than predicting one constant).
"""

from __future__ import annotations

import pytest

from tests.test_examples import load

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("name", ["ivf_callback_four_rooms", "ivf_callback_point_mass"])
def test_ivf_defaults_track_monte_carlo_success(name: str) -> None:
    mod = load(name)
    out = mod.main(mod.Config())
    assert 0.05 < out["success"] < 0.95, out  # a policy with something to tell apart
    assert out["mae"] < 0.1, out
