"""Tests for sb3_initsets.rainbow (RainbowDQN, its policies and the C51 projection)."""

from __future__ import annotations

import doctest
import re
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.envs import BitFlippingEnv
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import KVWriter, Logger
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.her import HerReplayBuffer
from torch.nn import functional as F

import sb3_initsets.rainbow.rainbow
from sb3_initsets import RainbowDQN
from sb3_initsets.common.prioritized_buffer import (
    DictPrioritizedReplayBuffer,
    PrioritizedReplayBuffer,
)
from sb3_initsets.rainbow import PLAIN_DQN, NoisyLinear, RainbowPolicy, categorical_projection


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    n = th.get_num_threads()
    th.set_num_threads(1)
    yield
    th.set_num_threads(n)


# tiny nets and buffers: a few hundred steps train in well under a second
TINY: dict[str, Any] = dict(
    learning_starts=64,
    buffer_size=2_000,
    batch_size=16,
    train_freq=2,
    target_update_interval=50,
    policy_kwargs=dict(net_arch=[16]),
)
COMPONENTS = ("prioritized_replay", "n_steps", "double_q", "dueling", "distributional", "noisy")
ALL_ON = dict(
    prioritized_replay=True, n_steps=3, double_q=True, dueling=True, distributional=True, noisy=True
)
ALL_OFF = dict(PLAIN_DQN)


def _toggle(base: dict[str, Any], name: str) -> dict[str, Any]:
    other = ALL_OFF if base is ALL_ON else ALL_ON
    return {**base, name: other[name]}


CONFIGS = {"rainbow": ALL_ON, "dqn": ALL_OFF}
CONFIGS.update({f"rainbow-without-{c}": _toggle(ALL_ON, c) for c in COMPONENTS})
CONFIGS.update({f"dqn-with-{c}": _toggle(ALL_OFF, c) for c in COMPONENTS})


class Capture(KVWriter):
    """An SB3 logger output that keeps every dumped record."""

    def __init__(self) -> None:
        self.records: list[dict[str, Any]] = []
        self.excluded: list[dict[str, Any]] = []  # per record: the outputs each key skips

    def write(
        self, key_values: dict[str, Any], key_excluded: dict[str, Any], step: int = 0
    ) -> None:
        self.records.append(dict(key_values))
        self.excluded.append(dict(key_excluded))


class GoalImageEnv(gym.Env):
    """Tiny goal-conditioned env with an image + goal vector Dict observation (pi(s, g) shape).

    The image shows a bright column at the agent's x; the goal is a target x in [0, 1]; actions
    move left / stay / right; reward 1 on reaching the goal, episodes of at most 8 steps.
    """

    def __init__(self) -> None:
        self.observation_space = spaces.Dict(
            {
                "image": spaces.Box(0, 255, (36, 36, 1), np.uint8),
                "goal": spaces.Box(0.0, 1.0, (2,), np.float32),
            }
        )
        self.action_space = spaces.Discrete(3)
        self._x, self._goal, self._t = 0, 0, 0

    def _obs(self) -> dict[str, np.ndarray]:
        image = np.zeros((36, 36, 1), np.uint8)
        image[:, 4 * self._x : 4 * self._x + 4] = 255
        return {"image": image, "goal": np.array([self._goal / 8, 1.0], np.float32)}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._x, self._goal = (int(v) for v in self.np_random.integers(0, 9, size=2))
        self._t = 0
        return self._obs(), {}

    def step(self, action: int):
        self._x = int(np.clip(self._x + int(action) - 1, 0, 8))
        self._t += 1
        success = self._x == self._goal
        return (
            self._obs(),
            float(success),
            success,
            self._t >= 8 and not success,
            {"is_success": success},
        )


# -- training with each component on and off ------------------------------------------------


@pytest.mark.parametrize("name", list(CONFIGS))
def test_each_component_on_and_off_trains(name: str) -> None:
    config = CONFIGS[name]
    model = RainbowDQN("MlpPolicy", "CartPole-v1", seed=0, **TINY, **config)
    capture = Capture()
    model.set_logger(Logger(folder=None, output_formats=[capture]))
    model.learn(300, log_interval=1)
    assert model.num_timesteps == 300 and model._n_updates > 0

    buffer = model.replay_buffer
    assert isinstance(buffer, PrioritizedReplayBuffer)
    assert (buffer.tree is not None) == config["prioritized_replay"]
    assert buffer.n_steps == config["n_steps"]
    has_noisy = any(isinstance(m, NoisyLinear) for m in model.q_net.modules())
    assert has_noisy == config["noisy"]
    out = model.q_net(model.q_net.obs_to_tensor(model.env.reset())[0])
    assert out.shape == ((1, 2, 51) if config["distributional"] else (1, 2))
    assert model.exploration_rate == (0.0 if config["noisy"] else pytest.approx(0.05))

    losses = [r["train/loss"] for r in capture.records if "train/loss" in r]
    assert losses and np.isfinite(losses).all()
    betas = [r["train/prioritized_beta"] for r in capture.records if "train/prioritized_beta" in r]
    if config["prioritized_replay"]:  # annealed from 0.4 towards 1 over learn()
        assert 0.4 < betas[0] <= betas[-1] <= 1.0 and betas[-1] > 0.9
    else:
        assert betas == []


# -- the loss and the priorities --------------------------------------------------------------


class RecordingBuffer(PrioritizedReplayBuffer):
    """Keeps the last sampled batch and the priorities written back for it."""

    def sample(self, *args: Any, **kwargs: Any):  # type: ignore[override]
        self.last_batch = super().sample(*args, **kwargs)
        return self.last_batch

    def update_priorities(self, indices: np.ndarray, priorities: np.ndarray) -> None:
        self.last_priorities = np.asarray(priorities).copy()
        super().update_priorities(indices, priorities)


@pytest.mark.parametrize("distributional", [False, True])
@pytest.mark.parametrize("double_q", [False, True])
def test_priorities_are_td_errors_or_kl_of_the_targets(
    distributional: bool, double_q: bool
) -> None:
    # learning_rate=0 freezes the networks, so the targets can be recomputed after train()
    model = RainbowDQN(
        "MlpPolicy",
        "CartPole-v1",
        learning_rate=0.0,
        replay_buffer_class=RecordingBuffer,
        seed=0,
        **{**TINY, "target_update_interval": 10_000},
        **{**ALL_ON, "noisy": False, "distributional": distributional, "double_q": double_q},
    )
    with th.no_grad():  # make the target net differ from the online net
        for p in model.q_net_target.parameters():
            p.add_(0.1 * th.randn_like(p))
    model.learn(100)
    model.train(gradient_steps=1, batch_size=16)
    buffer = model.replay_buffer
    assert isinstance(buffer, RecordingBuffer)
    batch, priorities = buffer.last_batch, buffer.last_priorities
    rows = th.arange(16)
    actions = batch.actions.long().reshape(-1)
    with th.no_grad():
        chooser = model.q_net if double_q else model.q_net_target
        next_actions = chooser.q_values(batch.next_observations).argmax(dim=1)
        target_out = model.q_net_target(batch.next_observations)[rows, next_actions]
        current = model.q_net(batch.observations)[rows, actions]
        not_done = 1.0 - batch.dones
        if distributional:
            support = th.linspace(-10, 10, 51)
            target = categorical_projection(
                F.softmax(target_out, -1), batch.rewards, batch.dones, batch.discounts, support
            )
            expected = (th.special.xlogy(target, target) - target * F.log_softmax(current, -1)).sum(
                -1
            )
        else:
            target = (
                batch.rewards.reshape(-1)
                + not_done.reshape(-1) * batch.discounts.reshape(-1) * target_out
            )
            expected = (current - target).abs()
    np.testing.assert_allclose(priorities, expected.numpy(), rtol=1e-5, atol=1e-6)
    # and they reached the tree: leaf = (priority + eps) ** alpha
    tree = buffer.tree
    assert tree is not None
    np.testing.assert_allclose(tree[batch.indices], (priorities + 1e-6) ** 0.5, rtol=1e-5)


def test_categorical_projection_is_exact_on_hand_computed_cases() -> None:
    support = th.tensor([-1.0, 0.0, 1.0])
    p = th.tensor([[0.2, 0.3, 0.5]])
    zero, one = th.tensor([[0.0]]), th.tensor([[1.0]])

    def project(reward: float, done: th.Tensor, discount: float) -> list[float]:
        return categorical_projection(p, th.tensor([[reward]]), done, discount, support)[0].tolist()

    # r = 0.5, gamma = 1: atoms -1, 0, 1 -> -0.5, 0.5, 1.5 (clipped to 1)
    assert project(0.5, zero, 1.0) == pytest.approx([0.1, 0.25, 0.65])
    # gamma = 0.5: -> -0.5, 0, 0.5; the atom on a support point keeps all its mass
    assert project(0.0, zero, 0.5) == pytest.approx([0.1, 0.65, 0.25])
    # r = 0, gamma = 1: the identity
    assert project(0.0, zero, 1.0) == pytest.approx([0.2, 0.3, 0.5])
    # terminal: everything on r = 0.5, split between 0 and 1; r beyond the support is clipped
    assert project(0.5, one, 0.99) == pytest.approx([0.0, 0.5, 0.5])
    assert project(-7.0, one, 0.99) == pytest.approx([1.0, 0.0, 0.0])
    # per-sample discounts (n-step) and mass conservation on a random batch
    rng = th.Generator().manual_seed(0)
    probs = th.softmax(th.randn(64, 51, generator=rng), dim=-1)
    rewards = 5 * th.randn(64, 1, generator=rng)
    dones = (th.rand(64, 1, generator=rng) < 0.3).float()
    discounts = 0.99 ** th.randint(1, 4, (64, 1), generator=rng).float()
    projected = categorical_projection(probs, rewards, dones, discounts, th.linspace(-10, 10, 51))
    assert th.allclose(projected.sum(-1), th.ones(64), atol=1e-5) and (projected >= 0).all()


# -- noisy layers and exploration ---------------------------------------------------------------


def test_noisy_linear_initialisation_and_noise() -> None:
    th.manual_seed(0)
    layer = NoisyLinear(16, 4, sigma_0=0.5)
    assert th.allclose(layer.weight_sigma, th.full((4, 16), 0.5 / 4.0))  # sigma_0 / sqrt(p)
    assert layer.weight_mu.abs().max() <= 1 / 4.0
    x = th.randn(8, 16)
    assert th.equal(layer(x, use_noise=False), F.linear(x, layer.weight_mu, layer.bias_mu))
    noisy = layer(x)
    weight = layer.weight_mu + layer.weight_sigma * th.outer(layer.eps_out, layer.eps_in)
    expected = F.linear(x, weight, layer.bias_mu + layer.bias_sigma * layer.eps_out)
    assert th.allclose(noisy, expected, atol=1e-6)
    with th.no_grad():  # the cached no-autograd path gives the same values
        assert th.allclose(layer(x), expected, atol=1e-6)
        layer.reset_noise()
        assert not th.allclose(layer(x), expected)
        layer.weight_mu.add_(1.0)  # an in-place parameter update invalidates the cache
        assert th.allclose(
            layer(x) - layer(x, use_noise=False),
            layer(x) - F.linear(x, layer.weight_mu, layer.bias_mu),
        )
    with pytest.raises(ValueError, match=re.escape("NoisyLinear sigma_0 must be >= 0, got -1.0")):
        NoisyLinear(2, 2, sigma_0=-1.0)


def test_deterministic_predict_ignores_noise_and_epsilon_defaults() -> None:
    model = RainbowDQN("MlpPolicy", "CartPole-v1", seed=0, **TINY)
    assert (model.exploration_initial_eps, model.exploration_final_eps) == (0.0, 0.0)
    plain = RainbowDQN("MlpPolicy", "CartPole-v1", seed=0, noisy=False, **TINY)
    assert (plain.exploration_initial_eps, plain.exploration_final_eps) == (1.0, 0.05)

    obs = np.random.default_rng(0).normal(size=(32, 4)).astype(np.float32)
    first, _ = model.predict(obs, deterministic=True)
    model.policy.reset_noise()
    second, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(first, second)
    q_noisy = model.q_net.q_values(th.as_tensor(obs))
    model.policy.reset_noise()
    assert not th.allclose(q_noisy, model.q_net.q_values(th.as_tensor(obs)))


# -- observations, buffers, envs ----------------------------------------------------------------


def test_dict_observations_with_prioritized_n_step_replay() -> None:
    model = RainbowDQN(
        "MultiInputPolicy",
        GoalImageEnv(),
        seed=0,
        **{
            **TINY,
            "policy_kwargs": dict(net_arch=[16], features_extractor_kwargs=dict(cnn_output_dim=8)),
        },
    )
    assert isinstance(model.replay_buffer, DictPrioritizedReplayBuffer)
    model.learn(200)
    batch = model.replay_buffer.sample(8, beta=0.5)
    assert set(batch.observations) == {"image", "goal"}
    assert batch.observations["image"].shape == (
        8,
        1,
        36,
        36,
    )  # channel-first after VecTransposeImage
    action, _ = model.predict(model.env.reset(), deterministic=True)
    assert action.shape == (1,)


def test_cnn_policy_on_images() -> None:
    env = gym.wrappers.TransformObservation(
        GoalImageEnv(), lambda obs: obs["image"], spaces.Box(0, 255, (36, 36, 1), np.uint8)
    )
    model = RainbowDQN(
        "CnnPolicy",
        env,
        seed=0,
        **{**TINY, "policy_kwargs": dict(features_extractor_kwargs=dict(features_dim=16))},
    )
    model.learn(150)
    assert model.q_net.features_extractor.__class__.__name__ == "NatureCNN"


def test_her_replay_buffer_with_one_step_uniform_replay() -> None:
    env = BitFlippingEnv(n_bits=4, continuous=False, max_steps=4)
    her = dict(replay_buffer_class=HerReplayBuffer, replay_buffer_kwargs=dict(n_sampled_goal=4))
    model = RainbowDQN(
        "MultiInputPolicy", env, seed=0, n_steps=1, prioritized_replay=False, **her, **TINY
    )
    assert isinstance(model.replay_buffer, HerReplayBuffer)
    model.learn(200)
    assert model._n_updates > 0

    message = (
        "RainbowDQN supports replay_buffer_class=HerReplayBuffer only with n_steps=1 and "
        "prioritized_replay=False (got n_steps=3, prioritized_replay=True): HER relabels desired "
        "goals when a batch is sampled"
    )
    with pytest.raises(NotImplementedError, match=re.escape(message)):
        RainbowDQN("MultiInputPolicy", env, **her, **TINY)


@pytest.mark.filterwarnings("ignore:rich is experimental")
def test_vectorised_envs_and_progress_bar() -> None:
    env = make_vec_env("CartPole-v1", n_envs=2, seed=0)
    model = RainbowDQN("MlpPolicy", env, seed=0, **TINY)
    model.learn(300, progress_bar=True)
    assert model.num_timesteps == 300
    assert model.replay_buffer.n_envs == 2 and model.replay_buffer.size() == 150


def test_save_load_round_trip(tmp_path) -> None:
    model = RainbowDQN("MlpPolicy", "CartPole-v1", seed=0, **TINY)
    model.learn(200)
    obs = np.random.default_rng(1).normal(size=(64, 4)).astype(np.float32)
    actions, _ = model.predict(obs, deterministic=True)
    q_values = model.q_net.q_values(th.as_tensor(obs), use_noise=False)
    model.save(tmp_path / "rainbow.zip")

    loaded = RainbowDQN.load(tmp_path / "rainbow.zip", env=gym.make("CartPole-v1"))
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], actions)
    assert th.equal(loaded.q_net.q_values(th.as_tensor(obs), use_noise=False), q_values)
    assert (loaded.n_steps, loaded.distributional, loaded.noisy, loaded.v_max) == (
        3,
        True,
        True,
        10.0,
    )
    assert (
        isinstance(loaded.replay_buffer, PrioritizedReplayBuffer)
        and loaded.replay_buffer.n_steps == 3
    )
    loaded.learn(100, reset_num_timesteps=False)  # and it keeps training
    assert loaded.num_timesteps == 300

    model.policy.save(tmp_path / "policy.pth")  # the policy alone, as SB3 users do
    policy = RainbowPolicy.load(tmp_path / "policy.pth")
    np.testing.assert_array_equal(policy.predict(obs, deterministic=True)[0], actions)


# -- bad input ----------------------------------------------------------------------------------


def test_bad_input_raises_actionable_errors() -> None:
    with pytest.raises(
        ValueError, match=re.escape("RainbowDQN n_steps must be an integer >= 1, got 0")
    ):
        RainbowDQN("MlpPolicy", "CartPole-v1", n_steps=0)
    message = (
        "Unknown RainbowDQN policy 'MlpPolcy'; expected one of "
        "['CnnPolicy', 'MlpPolicy', 'MultiInputPolicy']. Did you mean 'MlpPolicy'?"
    )
    with pytest.raises(ValueError, match=re.escape(message)):
        RainbowDQN("MlpPolcy", "CartPole-v1")
    with pytest.raises(
        TypeError,
        match=re.escape(
            "RainbowDQN requires a Discrete action space, got Box(-2.0, 2.0, (1,), float32)"
        ),
    ):
        RainbowDQN("MlpPolicy", "Pendulum-v1")
    with pytest.raises(
        ValueError, match=re.escape("v_min must be < v_max, got v_min=1.0, v_max=1.0")
    ):
        RainbowDQN("MlpPolicy", "CartPole-v1", v_min=1.0, v_max=1.0)
    with pytest.raises(
        ValueError, match=re.escape("Set dueling as RainbowDQN arguments, not in policy_kwargs")
    ):
        RainbowDQN("MlpPolicy", "CartPole-v1", policy_kwargs=dict(dueling=False))
    with pytest.raises(ValueError, match=re.escape("Set n_steps through RainbowDQN")):
        RainbowDQN("MlpPolicy", "CartPole-v1", replay_buffer_kwargs=dict(n_steps=5))
    with pytest.raises(
        ValueError, match=re.escape("prioritized_replay_beta0 must be in [0, 1], got 2.0")
    ):
        RainbowDQN("MlpPolicy", "CartPole-v1", prioritized_replay_beta0=2.0)
    with pytest.raises(
        NotImplementedError,
        match=re.escape("ReplayBuffer computes neither n-step returns nor priorities"),
    ):
        from stable_baselines3.common.buffers import ReplayBuffer

        RainbowDQN("MlpPolicy", "CartPole-v1", replay_buffer_class=ReplayBuffer)


def test_docstring_examples_run() -> None:
    result = doctest.testmod(
        sb3_initsets.rainbow.rainbow, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
    )
    assert result.attempted > 0 and result.failed == 0


# -- it learns ----------------------------------------------------------------------------------

CARTPOLE = dict(
    learning_rate=1e-3,
    buffer_size=20_000,
    learning_starts=500,
    batch_size=64,
    train_freq=4,
    gradient_steps=2,
    target_update_interval=250,
    v_min=0.0,
    v_max=100.0,
    noisy_std=0.1,
    policy_kwargs=dict(net_arch=[64, 64]),
)


def test_learns_cartpole() -> None:
    # Full Rainbow (all six components). Random play scores ~22. After 10k steps the greedy
    # policy scored 232, 241, 346, 224, 461 on seeds 0-4 during development; the threshold is a
    # mean return >= 100 over 10 deterministic episodes. ~17 s on one core.
    model = RainbowDQN("MlpPolicy", "CartPole-v1", seed=0, **CARTPOLE)
    model.learn(10_000)
    mean_return, _ = evaluate_policy(
        model, Monitor(gym.make("CartPole-v1")), n_eval_episodes=10, deterministic=True
    )
    assert mean_return >= 100.0


# -- found by mutation testing of the whole module (make mutate MUTANTS=rainbow) ------------------
def _filled(**kw: Any) -> RainbowDQN:
    """A tiny model whose replay holds 100 CartPole steps (learn: no gradient step yet)."""
    cfg = {**TINY, "learning_starts": 1_000, **kw}
    model = RainbowDQN("MlpPolicy", "CartPole-v1", seed=0, **cfg)
    model.learn(100)
    return model


def test_row_offsets_are_each_rows_first_flat_index_and_cached() -> None:
    rr = sb3_initsets.rainbow.rainbow
    rr._ROW_OFFSETS.clear()  # computed here, not read from a cache the suite filled
    cpu = th.device("cpu")
    off = rr._row_offsets(5, 3, cpu)
    assert off.shape == (5, 1) and off.dtype == th.long
    assert off.view(-1).tolist() == [0, 3, 6, 9, 12]
    assert rr._row_offsets(5, 3, cpu) is off  # one tensor per (rows, width, device)


def test_the_target_network_follows_every_target_update_interval_over_n_envs_calls() -> None:
    for interval, n_envs, every in ((4, 1, 4), (5, 2, 2), (1, 1, 1), (3, 4, 1)):
        env = make_vec_env("CartPole-v1", n_envs=n_envs, seed=0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # n_envs > interval warns, as in SB3
            model = RainbowDQN(
                "MlpPolicy", env, target_update_interval=interval, tau=1.0, **PLAIN_DQN,
                policy_kwargs=dict(net_arch=[8]),
            )  # fmt: skip
        model._setup_learn(10)
        copied = []
        for _ in range(2 * every + 1):
            with th.no_grad():
                for p in model.q_net.parameters():
                    p.add_(1.0)
            model._on_step()
            same = all(
                th.equal(p, q)
                for p, q in zip(model.q_net.parameters(), model.q_net_target.parameters())
            )
            copied.append(same)
        want = [(k + 1) % every == 0 for k in range(2 * every + 1)]
        assert copied == want, (interval, n_envs)


def test_predict_is_epsilon_greedy_by_default_for_every_observation_shape() -> None:
    model = RainbowDQN("MlpPolicy", "CartPole-v1", seed=0, **TINY, **PLAIN_DQN)
    obs = np.random.default_rng(0).normal(size=(200, 4)).astype(np.float32)
    greedy = model.predict(obs, deterministic=True)[0]
    model.exploration_rate = 0.0
    np.testing.assert_array_equal(model.predict(obs)[0], greedy)  # no exploration: greedy
    model.exploration_rate = 1.0
    np.random.seed(0)  # noqa: NPY002
    explored = model.predict(obs)[0]  # the default is not deterministic
    assert explored.shape == (200,) and 60 < (explored != greedy).sum() < 140
    single = model.predict(obs[0])[0]
    assert single.shape == () and int(single) in (0, 1)
    dict_model = RainbowDQN("MultiInputPolicy", GoalImageEnv(), seed=0, **TINY, **PLAIN_DQN)
    dict_model.exploration_rate = 1.0
    batch = {"image": np.zeros((3, 36, 36, 1), np.uint8), "goal": np.zeros((3, 2), np.float32)}
    assert dict_model.predict(batch)[0].shape == (3,)


def test_train_logs_its_update_count_loss_and_beta_and_keeps_them_off_tensorboard() -> None:
    model = _filled(**ALL_ON)
    capture = Capture()
    model.set_logger(Logger(None, [capture]))
    model.train(3, batch_size=8)
    model.train(2, batch_size=8)
    model.logger.dump(0)
    values, excluded = capture.records[-1], capture.excluded[-1]
    assert model._n_updates == 5 and values["train/n_updates"] == 5
    assert excluded["train/n_updates"] == ("tensorboard",)
    assert np.isfinite(values["train/loss"]) and values["train/prioritized_beta"] == pytest.approx(
        model.beta_schedule(model._current_progress_remaining)
    )
    model.train(0, batch_size=8)  # no step: the loss is undefined, not an error
    model.logger.dump(0)
    values = capture.records[-1]
    assert np.isnan(values["train/loss"]) and values["train/n_updates"] == 5


def test_train_puts_the_network_in_training_mode() -> None:
    model = _filled(**ALL_ON)
    model.predict(np.zeros((2, 4), np.float32), deterministic=True)  # leaves it in eval mode
    assert not model.q_net.training
    model.train(1, batch_size=8)
    assert model.q_net.training


@pytest.mark.parametrize("prioritized", [False, True, "sb3"])
def test_train_samples_with_the_vecnormalize_statistics_and_the_annealed_beta(prioritized) -> None:
    from stable_baselines3.common.buffers import ReplayBuffer
    from stable_baselines3.common.vec_env import VecNormalize

    env = VecNormalize(make_vec_env("CartPole-v1", n_envs=1, seed=0))
    sb3 = prioritized == "sb3"  # SB3's own buffer, one-step and uniform
    model = RainbowDQN(
        "MlpPolicy",
        env,
        seed=0,
        **{**TINY, "learning_starts": 1_000},
        prioritized_replay=prioritized is True,
        **(dict(replay_buffer_class=ReplayBuffer, n_steps=1) if sb3 else {}),
    )
    model.learn(100)
    seen = []
    sample = model.replay_buffer.sample

    def spy(batch_size, env=None, **kw):
        seen.append((env, kw))
        return sample(batch_size, env=env, **kw)

    model.replay_buffer.sample = spy
    model.train(1, batch_size=8)
    assert seen[0][0] is env and model._vec_normalize_env is env
    if prioritized is True:
        assert seen[0][1] == {"beta": model.beta_schedule(model._current_progress_remaining)}
    assert isinstance(model.replay_buffer, ReplayBuffer if sb3 else PrioritizedReplayBuffer)


def test_a_saved_model_pickles_no_network_or_parameter_list(tmp_path) -> None:
    import json
    import zipfile

    model = RainbowDQN("MlpPolicy", "CartPole-v1", seed=0, **TINY)
    model.save(tmp_path / "m.zip")
    with zipfile.ZipFile(tmp_path / "m.zip") as z:
        data = json.loads(z.read("data"))
    assert not {"q_net", "q_net_target", "_online_parameters"} & set(data)
    assert "policy" not in data  # saved as policy.pth, not pickled


def test_defaults_are_the_documented_table_3_and_rainbow_settings() -> None:
    model = RainbowDQN("MlpPolicy", "CartPole-v1", _init_setup_model=False)
    assert (model.learning_rate, model.buffer_size, model.learning_starts) == (1e-4, 300_000, 1024)
    assert (model.batch_size, model.tau, model.gamma, model.gradient_steps) == (32, 1.0, 0.99, 1)
    assert (model.n_steps, model.target_update_interval, model.max_grad_norm) == (3, 8000, 10.0)
    assert model.train_freq == 4 and model.exploration_fraction == 0.1
    assert (model.prioritized_replay, model.prioritized_replay_alpha) == (True, 0.5)
    assert (model.prioritized_replay_beta0, model.prioritized_replay_eps) == (0.4, 1e-6)
    assert (model.double_q, model.dueling, model.distributional, model.noisy) == (True,) * 4
    assert (model.n_atoms, model.v_min, model.v_max, model.noisy_std) == (51, -10.0, 10.0, 0.5)
    assert model._stats_window_size == 100
    assert model.policy_kwargs["optimizer_kwargs"] == {"fused": True}


def test_architecture_settings_reach_the_networks_and_the_buffer() -> None:
    model = RainbowDQN(
        "MlpPolicy", "CartPole-v1", n_atoms=11, v_min=-3.0, v_max=5.0, noisy_std=0.3,
        dueling=False, n_steps=4, gamma=0.9, prioritized_replay_alpha=0.7,
        prioritized_replay_beta0=0.2, prioritized_replay_eps=1e-3, buffer_size=500,
        policy_kwargs=dict(net_arch=[8]),
    )  # fmt: skip
    for net in (model.q_net, model.q_net_target):
        assert (net.n_atoms, net.v_min, net.v_max, net.noisy_std, net.dueling) == (
            11, -3.0, 5.0, 0.3, False,
        )  # fmt: skip
        assert net.support.tolist() == pytest.approx(np.linspace(-3, 5, 11).tolist())
    buf = model.replay_buffer
    assert (buf.n_steps, buf.gamma, buf.alpha, buf.beta, buf.eps) == (4, 0.9, 0.7, 0.2, 1e-3)
    assert model.beta_schedule(1.0) == 0.2 and model.beta_schedule(0.0) == 1.0


def test_each_setting_check_quotes_the_value_and_accepts_its_ends() -> None:
    bad = {
        "gamma": (1.5, "RainbowDQN gamma must be in [0, 1], got 1.5"),
        "prioritized_replay_alpha": (-0.1, "prioritized_replay_alpha must be >= 0, got -0.1"),
        "prioritized_replay_beta0": (-0.5, "prioritized_replay_beta0 must be in [0, 1], got -0.5"),
        "prioritized_replay_eps": (0.0, "prioritized_replay_eps must be > 0, got 0.0"),
        "target_update_interval": (0, "target_update_interval must be an integer >= 1, got 0"),
        "n_atoms": (1, "n_atoms must be an integer >= 2, got 1"),
        "exploration_initial_eps": (1.5, "exploration_initial_eps must be in [0, 1], got 1.5"),
        "exploration_final_eps": (-1.0, "exploration_final_eps must be in [0, 1], got -1.0"),
        "n_steps": (True, "RainbowDQN n_steps must be an integer >= 1, got True"),
    }
    for name, (value, message) in bad.items():
        with pytest.raises(ValueError, match=re.escape(message)):
            RainbowDQN("MlpPolicy", "CartPole-v1", _init_setup_model=False, **{name: value})
    for name, value in (("target_update_interval", 2.0), ("n_atoms", 5.0), ("n_steps", 2.0)):
        with pytest.raises(ValueError, match=re.escape(f"got {value!r}")):
            RainbowDQN("MlpPolicy", "CartPole-v1", _init_setup_model=False, **{name: value})
    ends = dict(
        gamma=0.0, prioritized_replay_alpha=0.0, prioritized_replay_beta0=1.0,
        target_update_interval=1, n_atoms=2, exploration_initial_eps=1.0,
        exploration_final_eps=0.0, n_steps=1,
    )  # fmt: skip
    RainbowDQN("MlpPolicy", "CartPole-v1", _init_setup_model=False, **ends)
    RainbowDQN(
        "MlpPolicy", "CartPole-v1", _init_setup_model=False, gamma=1.0, prioritized_replay_beta0=0.0
    )
    # without C51 its atoms and bounds are not looked at
    RainbowDQN(
        "MlpPolicy",
        "CartPole-v1",
        _init_setup_model=False,
        distributional=False,
        n_atoms=1,
        v_min=1.0,
        v_max=0.0,
    )


def test_base_class_arguments_reach_sb3(tmp_path) -> None:
    model = RainbowDQN(
        "MlpPolicy", "CartPole-v1", _init_setup_model=False, gradient_steps=3,
        stats_window_size=7, tensorboard_log=str(tmp_path), verbose=1, seed=11,
        max_grad_norm=0.5, train_freq=6, batch_size=9, tau=0.3,
    )  # fmt: skip
    assert (model.gradient_steps, model._stats_window_size, model.tensorboard_log) == (
        3, 7, str(tmp_path),
    )  # fmt: skip
    assert (model.verbose, model.seed, model.max_grad_norm) == (1, 11, 0.5)
    assert (model.train_freq, model.batch_size, model.tau) == (6, 9, 0.3)
    assert model.exploration_rate == 0.0 and model._n_calls == 0


def test_a_seeded_model_builds_the_same_networks() -> None:
    a, b = (RainbowDQN("MlpPolicy", "CartPole-v1", seed=3, **TINY) for _ in range(2))
    for p, q in zip(a.q_net.parameters(), b.q_net.parameters()):
        assert th.equal(p, q)
    c = RainbowDQN("MlpPolicy", "CartPole-v1", seed=4, **TINY)
    assert not all(th.equal(p, q) for p, q in zip(a.q_net.parameters(), c.q_net.parameters()))


def test_fused_adam_only_when_the_user_chose_no_optimizer_settings() -> None:
    default = RainbowDQN("MlpPolicy", "CartPole-v1", **TINY)
    assert default.policy.optimizer.defaults["fused"] is True
    own = {**TINY["policy_kwargs"], "optimizer_kwargs": {"eps": 1e-5}}
    mine = RainbowDQN("MlpPolicy", "CartPole-v1", **{**TINY, "policy_kwargs": own})
    assert mine.policy_kwargs["optimizer_kwargs"] == {"eps": 1e-5}
    assert (
        mine.policy.optimizer.defaults["eps"] == 1e-5
        and not mine.policy.optimizer.defaults["fused"]
    )
    sgd = {**TINY["policy_kwargs"], "optimizer_class": th.optim.SGD}
    plain = RainbowDQN("MlpPolicy", "CartPole-v1", **{**TINY, "policy_kwargs": sgd})
    assert isinstance(plain.policy.optimizer, th.optim.SGD)
    assert "optimizer_kwargs" not in plain.policy_kwargs


def test_messages_name_everything_given_twice_or_unknown() -> None:
    with pytest.raises(
        ValueError,
        match=re.escape("Set dueling, noisy as RainbowDQN arguments, not in policy_kwargs"),
    ):
        RainbowDQN("MlpPolicy", "CartPole-v1", policy_kwargs=dict(dueling=False, noisy=False))
    with pytest.raises(
        ValueError,
        match=re.escape(
            "Set gamma, n_steps through RainbowDQN (n_steps, gamma, prioritized_replay, "
            "prioritized_replay_alpha/_beta0/_eps), not replay_buffer_kwargs; "
        ),
    ):
        RainbowDQN("MlpPolicy", "CartPole-v1", replay_buffer_kwargs=dict(n_steps=5, gamma=0.5))
    names = "['CnnPolicy', 'MlpPolicy', 'MultiInputPolicy']"
    with pytest.raises(ValueError, match=re.escape(f"expected one of {names}.") + "$"):
        RainbowDQN("Foo", "CartPole-v1")  # nothing close: no hint


def test_other_buffers_are_refused_with_n_steps_or_priorities_and_say_what_to_do() -> None:
    from stable_baselines3.common.buffers import ReplayBuffer

    for n_steps, prioritized in ((2, False), (1, True), (3, False)):
        with pytest.raises(
            NotImplementedError,
            match=re.escape(
                f"RainbowDQN supports replay_buffer_class=ReplayBuffer only with n_steps=1 and "
                f"prioritized_replay=False (got n_steps={n_steps}, prioritized_replay={prioritized}): "
                "ReplayBuffer computes neither n-step returns nor priorities. Pass n_steps=1, "
                "prioritized_replay=False, or leave replay_buffer_class=None to use "
                "DictPrioritizedReplayBuffer / PrioritizedReplayBuffer."
            ),
        ):
            RainbowDQN(
                "MlpPolicy", "CartPole-v1", replay_buffer_class=ReplayBuffer, n_steps=n_steps,
                prioritized_replay=prioritized, **TINY,
            )  # fmt: skip
    env = BitFlippingEnv(n_bits=4, continuous=False)
    with pytest.raises(
        NotImplementedError,
        match=re.escape(
            "HER relabels desired goals when a batch is sampled, so an n-step window would need "
            "every reward recomputed and cut where the new goal is reached, and a stored "
            "priority would describe the original goal, not the relabelled one"
        ),
    ):
        RainbowDQN("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, **TINY)
    model = RainbowDQN(
        "MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, n_steps=1,
        prioritized_replay=False, _init_setup_model=False, **TINY,
    )  # fmt: skip
    model.env = None
    with pytest.raises(
        ValueError,
        match=re.escape("RainbowDQN needs an environment to build a HerReplayBuffer, got env=None"),
    ):
        model._make_replay_buffer()


@pytest.mark.parametrize(
    ("n_envs", "interval", "warns"), [(4, 2, True), (2, 1, True), (2, 2, False), (2, 100, False)]
)
def test_more_envs_than_the_target_interval_warns_as_in_sb3(n_envs, interval, warns) -> None:
    env = make_vec_env("CartPole-v1", n_envs=n_envs, seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        RainbowDQN("MlpPolicy", env, target_update_interval=interval, **PLAIN_DQN)
    messages = [str(w.message) for w in caught if "target network" in str(w.message)]
    if warns:
        assert messages == [
            "The number of environments used is greater than the target network update "
            f"interval ({n_envs} > {interval}), therefore the target network will be updated "
            f"after each call to env.step() which corresponds to {n_envs} steps."
        ]
    else:
        assert messages == []


def test_learn_passes_its_arguments_to_sb3(tmp_path, monkeypatch) -> None:
    from stable_baselines3.common import base_class
    from stable_baselines3.common.callbacks import BaseCallback

    class Count(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.steps = 0

        def _on_step(self) -> bool:
            self.steps += 1
            return True

    bars = []

    class Bar(BaseCallback):  # stands in for SB3's progress bar
        def __init__(self) -> None:
            super().__init__()
            bars.append(self)

        def _on_step(self) -> bool:
            return True

    monkeypatch.setattr(base_class, "ProgressBarCallback", Bar)
    model = RainbowDQN("MlpPolicy", "CartPole-v1", seed=0, tensorboard_log=str(tmp_path), **TINY)
    count = Count()
    model.learn(50, callback=count, progress_bar=True)
    assert count.steps == 50 and len(bars) == 1
    model.learn(30)  # resets the step count by default, as SB3 does
    assert model.num_timesteps == 30 and len(bars) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["RainbowDQN_1", "RainbowDQN_2"]


def test_logs_every_fourth_episode_and_the_exploration_rate() -> None:
    model = RainbowDQN(
        "MlpPolicy", "CartPole-v1", seed=0, **{**TINY, "learning_starts": 10_000}, **PLAIN_DQN
    )
    capture = Capture()
    model.set_logger(Logger(None, [capture]))
    model.learn(400)  # CartPole episodes under a random policy: about 20 steps each
    episodes = [r["time/episodes"] for r in capture.records if "time/episodes" in r]
    assert len(episodes) >= 3 and all(e % 4 == 0 for e in episodes)
    # epsilon reaches its final 0.05 after 10% of the 400 steps, before the first dump
    rates = [r["rollout/exploration_rate"] for r in capture.records]
    assert len(rates) == len(capture.records) and rates == pytest.approx([0.05] * len(rates))


def test_the_projection_keeps_the_precision_of_its_input() -> None:
    support = th.linspace(-1.0, 1.0, 5, dtype=th.float64)
    probs = th.full((2, 5), 0.2, dtype=th.float64)
    rewards, dones = th.tensor([[0.1], [0.3]], dtype=th.float64), th.zeros(2, 1, dtype=th.float64)
    out = categorical_projection(probs, rewards, dones, 0.9, support)
    assert out.dtype == th.float64
    th.testing.assert_close(out.sum(1), th.ones(2, dtype=th.float64), rtol=0, atol=1e-12)
