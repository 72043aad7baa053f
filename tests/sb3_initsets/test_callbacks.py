"""IVFCallback / InitiationClassifierCallback under SB3 DQN, QRDQN, TD3 and SAC."""

from __future__ import annotations

import csv
import re

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from sb3_contrib import QRDQN
from stable_baselines3 import DQN, SAC, TD3
from stable_baselines3.common.logger import configure

import gym_options  # noqa: F401 - registers InitSet-*
from sb3_initsets.callbacks import InitiationClassifierCallback, IVFCallback
from sb3_initsets.learners.ivf import IVF
from sb3_initsets.learners.toy_envs import make_point_mass

SMALL = {"net_arch": [32]}


def _model(algo, env, tmp_path, **kw):
    kw.setdefault("learning_starts", 60)
    model = algo("MultiInputPolicy", env, policy_kwargs=dict(SMALL), seed=0, buffer_size=2000, **kw)
    model.set_logger(configure(str(tmp_path / "log"), ["csv"]))
    return model


def _logged_keys(tmp_path, model=None) -> set[str]:
    if model is not None:  # flush what was recorded after the last dump
        model.logger.dump(model.num_timesteps)
    with open(tmp_path / "log" / "progress.csv") as f:
        return set(next(csv.reader(f)))


CASES = [
    pytest.param(DQN, "InitSet-FourRooms-Symbolic-v0", {}, id="DQN"),
    pytest.param(QRDQN, "InitSet-FourRooms-Symbolic-v0", {}, id="QRDQN"),
    pytest.param(TD3, "point_mass", {}, id="TD3"),
    pytest.param(SAC, "point_mass", {}, id="SAC"),
]


def _env(env_id):
    return make_point_mass() if env_id == "point_mass" else gym.make(env_id)


@pytest.mark.parametrize("algo, env_id, kw", CASES)
def test_ivf_callback_trains_and_logs(algo, env_id, kw, tmp_path):
    # 300 steps: checks that the IVF trains and logs, not that it learns (see docs/testing.md)
    model = _model(algo, _env(env_id), tmp_path, **kw)
    cb = IVFCallback(ivf_kwargs={"net_arch": (32, 32)})
    model.learn(300, callback=cb)
    # one IVF update per two of the model's: 4 every 32 steps for DQN's 1 per 4, every 8 for
    # TD3's and SAC's 1 per step; from the first such step where the replay holds a batch
    every = 8 if algo in (TD3, SAC) else 32
    assert cb.ivf.batch_size == 128 and cb.train_freq == every
    assert cb.ivf.size == 300 and cb.ivf.n_updates == 4 * len(range(128, 301, every))
    keys = _logged_keys(tmp_path)
    assert {
        "initiation/ivf_loss",
        "initiation/ivf_td_error",
        "initiation/ivf_value",
        "initiation/ivf_updates",
    } <= keys
    # the replay holds the relabelled transitions: c = 1 exactly where the option succeeded
    c, d = cb.ivf._cumulant[:300], cb.ivf._done[:300]
    assert np.all(d[c == 1] == 1)
    obs = model.replay_buffer.observations
    states = {k: obs[k][:5, 0] for k in ("observation", "achieved_goal")}
    v = cb.ivf.value(states, obs["desired_goal"][:5, 0])  # uses the model's greedy policy
    assert v.shape == (5,) and np.all((v >= 0) & (v <= 1))


@pytest.mark.parametrize("horizon_is_failure", [True, False])
def test_stored_transitions_match_the_env(horizon_is_failure, tmp_path):
    model = _model(DQN, gym.make("InitSet-FourRooms-Symbolic-v0"), tmp_path, learning_starts=1000)
    cb = IVFCallback(horizon_is_failure=horizon_is_failure)
    model.learn(200, callback=cb)
    rb, ivf = model.replay_buffer, cb.ivf
    np.testing.assert_array_equal(
        ivf._obs["observation"][:200], rb.observations["observation"][:200, 0]
    )
    np.testing.assert_array_equal(
        ivf._next_obs["achieved_goal"][:200], rb.next_observations["achieved_goal"][:200, 0]
    )
    np.testing.assert_array_equal(ivf._goal[:200], rb.observations["desired_goal"][:200, 0])
    np.testing.assert_array_equal(ivf._action[:200], rb.actions[:200, 0, 0])
    timeouts = rb.timeouts[:200, 0].astype(bool)
    # H = 50 cut-offs end the rollout as a failure (done 1, the default: V is the probability
    # of success within H) or bootstrap (done 0)
    expected_done = rb.dones[:200, 0] * (1 if horizon_is_failure else ~timeouts)
    np.testing.assert_array_equal(ivf._done[:200], expected_done)
    np.testing.assert_array_equal(
        ivf._cumulant[:200], rb.rewards[:200, 0]
    )  # reward == success here
    assert timeouts.sum() >= 3


@pytest.mark.parametrize("weighted", [True, False])
def test_classifier_callback_fits_per_option_classifiers(weighted, tmp_path):
    model = _model(DQN, gym.make("InitSet-FourRooms-Symbolic-v0"), tmp_path)
    ivf_cb = IVFCallback()
    clf_cb = InitiationClassifierCallback(
        weighted=weighted, ivf=ivf_cb if weighted else None, refit_every=2
    )
    model.learn(400, callback=[ivf_cb, clf_cb])
    assert clf_cb.n_rollouts >= 7 and len(clf_cb.classifiers) == 4
    assert sum(c.n_positive + c.n_negative for c in clf_cb.classifiers) >= 350
    assert clf_cb.classifiers[0].reweight == ("negatives" if weighted else "none")
    assert {"initiation/n_positive", "initiation/n_negative"} <= _logged_keys(tmp_path)
    obs = model.replay_buffer.observations
    p = clf_cb.predict_proba({k: obs[k][:6, 0] for k in obs}, np.arange(6) % 4)
    assert p.shape == (6,) and np.all((p >= 0) & (p <= 1))


def test_classifier_callback_logs_fits_when_both_classes_exist(tmp_path):
    # TD3 on the point mass: starts inside a corner's tolerance succeed, the others mostly fail
    model = _model(TD3, make_point_mass(goal_tolerance=0.5), tmp_path, learning_starts=100)
    ivf_cb = IVFCallback(ivf_kwargs={"net_arch": (32,)})
    clf_cb = InitiationClassifierCallback(ivf=ivf_cb, refit_every=3)
    model.learn(300, callback=[ivf_cb, clf_cb])
    assert any(c.n_fits for c in clf_cb.classifiers)
    assert {"initiation/classifier_loss", "initiation/classifier_accuracy"} <= _logged_keys(
        tmp_path, model
    )


def test_image_env(tmp_path):
    env = gym.make("InitSet-FourRooms-v0")
    model = DQN("MultiInputPolicy", env, seed=0, buffer_size=500, learning_starts=40, train_freq=8)
    cb = IVFCallback(ivf_kwargs={"buffer_size": 500, "batch_size": 32}, train_freq=8)
    model.learn(100, callback=cb)
    assert cb.ivf.observation_space["observation"].shape == (1, 84, 84)  # VecTransposeImage
    assert "observation" in cb.ivf.online[0].encoder.cnns and cb.ivf.n_updates > 0


def test_save_load_continue(tmp_path):
    path = tmp_path / "run" / "model.ivf.pt"
    env = gym.make("InitSet-FourRooms-Symbolic-v0")
    model = _model(DQN, env, tmp_path)
    cb = IVFCallback(save_path=path)
    model.learn(200, callback=cb)
    model.save(tmp_path / "run" / "model")
    assert path.exists()
    x = {k: model.replay_buffer.observations[k][:20, 0] for k in ("observation", "achieved_goal")}
    g = model.replay_buffer.observations["desired_goal"][:20, 0]
    before = cb.ivf.value(x, g)
    n_updates = cb.ivf.n_updates

    model2 = DQN.load(tmp_path / "run" / "model", env=env)
    cb2 = IVFCallback(save_path=path)
    cb2.init_callback(model2)
    np.testing.assert_array_equal(cb2.ivf.value(x, g), before)  # exact round trip
    assert (cb2.ivf.size, cb2.ivf.n_updates) == (200, n_updates)
    model2.learn(200, callback=cb2, reset_num_timesteps=False)
    assert cb2.ivf.size == 400 and cb2.ivf.n_updates > n_updates
    assert model2.num_timesteps == 400
    assert IVF.load(path).size == 400  # saved again at the end of learn


class _NoOptions(gym.Env):
    observation_space = spaces.Dict(
        {
            k: spaces.Box(0, 1, (2,), np.float32)
            for k in ("observation", "achieved_goal", "desired_goal")
        }
    )
    action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return {k: np.zeros(2, np.float32) for k in self.observation_space.spaces}, {}

    def step(self, action):
        return self.reset()[0], 0.0, False, False, {}


def test_bad_setups_raise_clear_errors(tmp_path):
    with pytest.raises(
        TypeError,
        match=re.escape(
            "IVFCallback needs the option-execution view's Dict observation with keys ['achieved_goal', 'desired_goal', 'observation'], got Box("
        ),
    ):
        DQN("MlpPolicy", "CartPole-v1").learn(10, callback=IVFCallback())
    with pytest.raises(
        TypeError,
        match=re.escape(
            "IVFCallback: the training env has no options (no 'n_options' attribute in its wrapper stack)"
        ),
    ):
        DQN("MultiInputPolicy", _NoOptions()).learn(10, callback=IVFCallback())
    env = gym.make("InitSet-FourRooms-Symbolic-v0")
    state = spaces.Dict(
        {"achieved_goal": spaces.Box(0, 1, (2,)), "observation": spaces.Box(0, 1, (3,))}
    )
    wrong = IVF(state, spaces.Box(0, 1, (3,)), spaces.Discrete(3))
    with pytest.raises(
        ValueError,
        match=re.escape(
            "IVFCallback: the IVF's goal_space Box(0.0, 1.0, (3,), float32) does not match the model's Box(0.0, 1.0, (2,), float32)"
        ),
    ):
        DQN("MultiInputPolicy", env).learn(10, callback=IVFCallback(wrong))
    with pytest.raises(
        ValueError, match=re.escape("InitiationClassifierCallback(weighted=True) needs ivf=")
    ):
        InitiationClassifierCallback()
    with pytest.raises(
        ValueError, match=re.escape("bootstrap='ivf' needs a Discrete action space")
    ):
        TD3("MultiInputPolicy", make_point_mass()).learn(10, callback=IVFCallback(bootstrap="ivf"))


def test_callbacks_follow_options_added_at_run_time(tmp_path):
    env = make_point_mass(goal_tolerance=0.5)
    model = _model(TD3, env, tmp_path, learning_starts=100)
    ivf_cb = IVFCallback(ivf_kwargs={"net_arch": (32,)})
    clf_cb = InitiationClassifierCallback(ivf=ivf_cb, refit_every=3)
    with pytest.raises(RuntimeError, match=re.escape("the callback is not set up yet")):
        clf_cb.add_option()
    model.learn(60, callback=[ivf_cb, clf_cb])
    assert (ivf_cb.n_options, len(clf_cb.classifiers)) == (4, 4)
    dom = env.unwrapped
    from gym_options import Option

    dom.add_option(Option("centre", goal=np.zeros(2, np.float32), horizon=30))
    assert (ivf_cb.add_option(), clf_cb.add_option()) == (4, 4)
    model.learn(600, callback=[ivf_cb, clf_cb], reset_num_timesteps=False)
    c = clf_cb.classifiers[4]
    assert c.n_positive + c.n_negative > 0  # rollouts of the new option reached its classifier
    assert clf_cb.classifiers[0].reweight == c.reweight == "negatives"
    obs = {k: v[None] for k, v in env.reset(options={"option": 4})[0].items()}
    np.testing.assert_array_equal(
        clf_cb.predict_proba(obs, ["centre"]), clf_cb.predict_proba(obs, [4])
    )


def test_classifier_predict_proba_takes_option_names(tmp_path):
    env = gym.make("InitSet-FourRooms-Symbolic-v0")
    model = _model(DQN, env, tmp_path)
    cb = InitiationClassifierCallback(weighted=False)
    model.learn(100, callback=cb)
    obs, _ = env.reset(options={"option": 1, "start_state": 0})
    batch = {k: v[None].repeat(2, 0) for k, v in obs.items()}
    np.testing.assert_array_equal(
        cb.predict_proba(batch, ["top_right", "bottom_left"]), cb.predict_proba(batch, [1, 2])
    )
    with pytest.raises(ValueError, match=re.escape("Unknown option 'top_rigth'; options are")):
        cb.predict_proba(batch, ["top_rigth", 0])
    msg = "option index 7 is out of range: the env has 4 options (0..3)"
    with pytest.raises(ValueError, match=re.escape(msg)):
        cb.predict_proba(batch, [7, 0])


def test_ivf_callback_defaults_and_overrides(tmp_path):
    from sb3_initsets.callbacks import CALLBACK_IVF_DEFAULTS

    assert CALLBACK_IVF_DEFAULTS == {
        "gamma": 1.0,
        "learning_rate": 3e-3,
        "tau": 0.05,
        "batch_size": 128,
        "loss": "bce",
    }
    model = _model(DQN, gym.make("InitSet-FourRooms-Symbolic-v0"), tmp_path)
    default, custom = IVFCallback(), IVFCallback(ivf_kwargs={"gamma": 0.9, "batch_size": 16})
    model.learn(40, callback=[default, custom])
    assert (default.ivf.gamma, default.ivf.tau, default.ivf.batch_size) == (1.0, 0.05, 128)
    assert default.ivf.loss == "bce"
    assert default.ivf.optimizer.param_groups[0]["lr"] == 3e-3
    assert (custom.ivf.gamma, custom.ivf.tau, custom.ivf.batch_size) == (0.9, 0.05, 16)


def test_time_aware_ivf_sees_the_horizon_left(tmp_path):
    from sb3_initsets.learners.ivf import TIME_LEFT_KEY

    env = gym.make("InitSet-FourRooms-Symbolic-v0", horizon=5)
    model = _model(DQN, env, tmp_path)
    aware, plain = IVFCallback(), IVFCallback(time_aware=False)
    model.learn(40, callback=[aware, plain])
    assert TIME_LEFT_KEY not in plain.ivf.observation_space.spaces
    ivf = aware.ivf
    assert ivf.observation_space[TIME_LEFT_KEY] == spaces.Box(0.0, 1.0, (1,), np.float32)
    left = ivf._obs[TIME_LEFT_KEY][: ivf.size, 0]
    left_next = ivf._next_obs[TIME_LEFT_KEY][: ivf.size, 0]
    np.testing.assert_allclose(left - left_next, 0.2, atol=1e-6)  # one step of five
    done = ivf._done[: ivf.size] > 0
    starts = np.r_[0, np.flatnonzero(done[:-1]) + 1]
    np.testing.assert_allclose(left[starts], 1.0)  # every rollout starts with the whole horizon
    cut = done & (ivf._cumulant[: ivf.size] == 0)
    assert cut.any() and np.allclose(left_next[cut], 0.0)  # cut-offs: nothing left
    obs, _ = env.reset(options={"option": 0, "start_state": 3})
    state = {k: obs[k][None] for k in ("observation", "achieved_goal")}
    full = {**state, TIME_LEFT_KEY: np.ones((1, 1), np.float32)}
    goal = obs["desired_goal"][None]
    np.testing.assert_array_equal(ivf.value(state, goal), ivf.value(full, goal))  # s0 reading
    with pytest.raises(KeyError, match=re.escape("pass time_aware=False")):
        aware._time_left([{"is_success": False, "option": 0}])


def test_ivf_updates_at_half_the_models_rate(tmp_path):
    from sb3_initsets.callbacks import half_the_models_rate

    env = gym.make("InitSet-FourRooms-Symbolic-v0")
    rate = lambda **kw: half_the_models_rate(DQN("MultiInputPolicy", env, **kw), 4)  # noqa: E731
    assert rate() == 32  # SB3 DQN: 1 update per 4 steps -> 4 IVF updates per 32
    assert rate(train_freq=1) == 8 and rate(train_freq=2, gradient_steps=4) == 4
    assert rate(train_freq=8, gradient_steps=-1) == 8  # -1: as many updates as steps
    assert rate(train_freq=(1, "episode")) == 32  # no per-step schedule
    assert half_the_models_rate(DQN("MultiInputPolicy", env, train_freq=1), 1) == 2
    model = DQN("MultiInputPolicy", env, train_freq=1, learning_starts=1000)
    auto, fixed = IVFCallback(), IVFCallback(train_freq=32)
    model.learn(10, callback=[auto, fixed])
    assert (auto.train_freq, fixed.train_freq) == (8, 32)


def test_a_seeded_model_gives_the_same_ivf(tmp_path):
    def run(seed):
        env = gym.make("InitSet-FourRooms-Symbolic-v0", horizon=8)
        model = DQN("MultiInputPolicy", env, learning_starts=50, seed=seed)
        cb = IVFCallback(ivf_kwargs={"batch_size": 32})
        model.learn(400, callback=cb)
        return [p.detach().clone() for p in cb.ivf.online[0].parameters()], cb.ivf.n_updates

    (a, n), (b, _), (c, _) = run(0), run(0), run(1)
    assert n > 20  # the replay was sampled many times
    assert all(th.equal(x, y) for x, y in zip(a, b))
    assert not all(th.equal(x, y) for x, y in zip(a, c))


def test_classifier_callback_saves_and_resumes_its_classifiers(tmp_path):
    path = tmp_path / "run" / "clf.pt"
    env = gym.make("InitSet-FourRooms-Symbolic-v0", horizon=8, sampler="uniform")  # successes
    model = _model(DQN, env, tmp_path)
    cb = InitiationClassifierCallback(weighted=False, refit_every=3, save_path=path)
    model.learn(800, callback=cb)
    assert path.exists() and cb.n_rollouts > 10 and any(c.n_fits for c in cb.classifiers)
    obs = model.replay_buffer.observations
    batch = {k: obs[k][:30, 0] for k in ("observation", "achieved_goal", "desired_goal")}
    options = np.arange(30) % 4
    before = cb.predict_proba(batch, options)
    # a new callback on the same path resumes: same classifiers (exact), same rollout count
    again = InitiationClassifierCallback(weighted=False, refit_every=3, save_path=path)
    again.init_callback(DQN("MultiInputPolicy", env, seed=1))
    np.testing.assert_array_equal(again.predict_proba(batch, options), before)
    assert again.n_rollouts == cb.n_rollouts
    assert [c.n_fits for c in again.classifiers] == [c.n_fits for c in cb.classifiers]
    # resume=False starts over: fresh, unfitted classifiers
    fresh = InitiationClassifierCallback(weighted=False, save_path=path, resume=False)
    fresh.init_callback(DQN("MultiInputPolicy", env, seed=1))
    assert fresh.n_rollouts == 0 and not any(c.n_fits for c in fresh.classifiers)
