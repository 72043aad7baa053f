"""IVFCallback learns: its IVF's values match the exact success probabilities of the policy.

The slippery chain (``toy_envs``) gives ``V^pi(s, g)`` exactly for any fixed policy, so the value
the callback's IVF learns from an SB3 model's transitions can be checked against the truth, per
start cell and option, instead of only checking that training ran.
"""

from __future__ import annotations

from sb3_initsets.learners.toy_envs import chain_ivf_errors


def test_ivf_callback_learns_the_success_probabilities_of_the_greedy_policy():
    # DQN never trains (learning_starts beyond the run): it acts uniformly at random and its
    # greedy policy, which the callback's IVF evaluates (bootstrap="policy"), stays fixed, so
    # the exact V^pi is a fixed target (toy_envs.chain_ivf_errors: 7 cells, 2,000 steps).
    # Calibration, scripts/calibrate_ivf_callback.py (these settings, seeds 0, 1, 2): mean |error|
    # of the learned IVF 0.034, 0.050, 0.103 (max 0.24, 0.10, 0.25); a constant that knows the
    # true mean 0.24, 0.13, 0.13; the untrained IVF 0.44, 0.27, 0.25 (max 0.52, 0.45, 0.45).
    # The bounds (mean < 0.12, max < 0.3) pass every seed; at the seed used here (0) the two
    # non-learners score more than 0.2 and 0.4 (asserted), i.e. twice the bound or more.
    # ~17 s CPU including imports (one core).
    e = chain_ivf_errors(seed=0)
    err, const, untrained_err = e.learned, e.constant, e.untrained
    # the target is not trivial: a constant guess is far off, and so is the untrained IVF
    assert const.mean() > 0.2 and untrained_err.mean() > 0.4, (const.mean(), untrained_err.mean())
    assert err.mean() < 0.12 and err.max() < 0.3, (err.mean(), err.max())
