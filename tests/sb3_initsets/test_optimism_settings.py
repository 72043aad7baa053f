"""Optimism with non-default settings: |V - V_target| where V < V_target, counts across save/load."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium import spaces

from sb3_initsets.learners import InitiationLearner
from sb3_initsets.learners.ivf import IVF
from sb3_initsets.learners.optimism import Optimism

OBS, GOAL, ACT = spaces.Box(0, 1, (2,)), spaces.Box(0, 1, (1,)), spaces.Discrete(1)


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _two_way_ivf() -> tuple[IVF, np.ndarray, np.ndarray]:
    """An IVF whose online net has moved up for goal 1 and down for goal 0, ahead of its
    slow target net: online - target has both signs."""
    # one action: V = Q(s, g, 0), the value trained below
    ivf = IVF(OBS, GOAL, ACT, batch_size=16, learning_rate=1e-2, tau=1e-3, seed=0)
    x = np.random.default_rng(0).random((32, 2), dtype=np.float32)
    g = np.repeat([[0.0], [1.0]], 16, axis=0).astype(np.float32)
    ivf.add(x, g, np.zeros(32, int), x, g[:, 0], np.ones(32))  # success only for goal 1
    ivf.update(40)
    return ivf, x, g


def test_competence_progress_is_the_absolute_change_in_both_directions():
    ivf, x, g = _two_way_ivf()
    diff = ivf.value(x, g) - ivf.value(x, g, target=True)
    assert diff[:16].max() < -1e-3 and diff[16:].min() > 1e-3  # down for goal 0, up for goal 1
    np.testing.assert_allclose(ivf.competence_progress(x, g), np.abs(diff), rtol=1e-6)
    opt = Optimism(2, scale=0.5, competence_scale=3.0)
    b = opt.bonus(opt.keys_of(x, None), np.zeros(32, int), obs=x, goals=g, ivf=ivf)
    np.testing.assert_allclose(b, 0.5 + 3.0 * np.abs(diff), rtol=1e-5)
    assert b.min() > 0.5  # a falling value earns a bonus too, never a penalty


def _learner(**kw) -> InitiationLearner:
    return InitiationLearner(
        "gvf",
        optimistic=True,
        n_options=2,
        observation_space=OBS,
        goal_space=GOAL,
        action_space=ACT,
        gestation=0,
        seed=0,
        **kw,
    )


def test_optimistic_learner_keeps_counts_and_bonus_settings_through_save_load(tmp_path):
    L = _learner(bonus_scale=0.3, competence_scale=2.0, ivf_kwargs={"batch_size": 4})
    rng = np.random.default_rng(1)
    for i, (key, option) in enumerate([("a", 0), ("a", 0), ("a", 0), ("b", 1), ("a", 1)]):
        obs = rng.random((3, 2), dtype=np.float32)
        L.record_rollout(
            option,
            obs,
            np.array([0.5], np.float32),
            np.zeros(2, int),
            i % 2 == 0,
            keys=[key, "x", "y"],
        )
    L.update()
    L.save(tmp_path / "l.pt")
    M = InitiationLearner.load(tmp_path / "l.pt")
    assert M.optimism.counts.counts == {("a", 0): 3, ("b", 1): 1, ("a", 1): 1}
    assert (M.optimism.scale, M.optimism.competence_scale) == (0.3, 2.0)
    keys, opts = ["a", "a", "b", "b", "new"], np.array([0, 1, 1, 0, 0])
    np.testing.assert_allclose(
        M.optimism.counts.bonus(keys, opts), 0.3 / np.sqrt([4, 2, 2, 1, 1]), rtol=1e-6
    )
    x = rng.random((5, 2), dtype=np.float32)
    g = np.full((5, 1), 0.5, np.float32)
    np.testing.assert_allclose(
        M.optimism.bonus(keys, opts, obs=x, goals=g, ivf=M.ivf),
        L.optimism.bonus(keys, opts, obs=x, goals=g, ivf=L.ivf),
        rtol=1e-6,
    )
    np.testing.assert_array_equal(M.decide(x, g, opts, keys), L.decide(x, g, opts, keys))
    # and the loaded counts still grow
    M.record_rollout(0, x[:2], g[0], np.zeros(1, int), False, keys=["a", "z"])
    assert M.optimism.counts.counts[("a", 0)] == 4
