"""The accuracy experiment's option policy: batched acting, HER's "final" relabel, online updates."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_initsets.experiments.policy import GoalPolicy, final_relabel, match_layout
from sb3_initsets.experiments.rollouts import Trajectory

ENV = "InitSet-FourRooms-Symbolic-v0"


def make_traj(
    cells: list[tuple[int, int]], goal: tuple[int, int], *, terminated: bool
) -> Trajectory:
    pos = np.array(cells, np.float32) / 18
    T = len(cells) - 1
    obs = np.concatenate([pos, np.zeros((T + 1, 1), np.float32)], axis=1)
    return Trajectory(
        start_state=0,
        option=0,
        observations={
            "observation": obs,
            "achieved_goal": pos,
            "desired_goal": np.repeat(np.array([goal], np.float32) / 18, T + 1, axis=0),
        },
        actions=np.arange(T) % 3,
        rewards=np.array([0.0] * (T - 1) + [float(terminated)], np.float32),
        success=terminated,
        keys=[None] * (T + 1),
        terminated=terminated,
    )


@pytest.fixture(scope="module")
def view() -> gym.Env:
    return gym.make(ENV)


def policy(view: gym.Env, agent: str, **kw) -> GoalPolicy:
    d = view.unwrapped
    kw = {"buffer_size": 1000, "learning_starts": 2, "net_arch": [8], "seed": 0, **kw}
    return GoalPolicy(view.observation_space, view.action_space, d.goal_reached, agent=agent, **kw)


def test_final_relabel_cuts_at_the_first_reach_and_skips_trivial(view) -> None:
    goal_reached = view.unwrapped.goal_reached
    # s_0..s_5 visit (3,1) at step 2 and again at the end: the copy ends at the first visit
    cells = [(1, 1), (2, 1), (3, 1), (4, 1), (4, 2), (3, 1)]
    h = final_relabel(np.array(cells, np.float32) / 18, goal_reached)
    assert h is not None and h.length == 2
    np.testing.assert_allclose(h.goal, np.array([3, 1], np.float32) / 18)
    np.testing.assert_array_equal(h.rewards, [0.0, 1.0])
    # s_0 already achieves the final goal: nothing to relabel
    assert final_relabel(np.array([(1, 1), (2, 1), (1, 1)], np.float32) / 18, goal_reached) is None


@pytest.mark.parametrize("agent", ["dqn", "rainbow"])
def test_buffer_gets_each_trajectory_and_its_final_copy_as_separate_episodes(view, agent) -> None:
    p = policy(view, agent)
    a = make_traj([(1, 1), (2, 1), (3, 1), (4, 1)], goal=(5, 5), terminated=False)  # horizon cut
    b = make_traj([(4, 5), (5, 5)], goal=(5, 5), terminated=True)  # success; final = its goal
    assert p.add([a, b]) == 3 + 3 + 1 + 1
    buf = p.model.replay_buffer
    assert buf.size() == 8
    g = buf.observations["desired_goal"][:8, 0] * 18
    # a (goal 5,5), a's copy (goal = its last cell 4,1), b, b's copy (goal = 5,5 again)
    np.testing.assert_allclose(g[:3], [[5, 5]] * 3, atol=1e-5)
    np.testing.assert_allclose(g[3:6], [[4, 1]] * 3, atol=1e-5)
    np.testing.assert_allclose(g[6:8], [[5, 5]] * 2, atol=1e-5)
    np.testing.assert_array_equal(buf.rewards[:8, 0], [0, 0, 0, 0, 0, 1, 1, 1])
    # every episode ends with done; only a's horizon cut is a timeout (it bootstraps)
    np.testing.assert_array_equal(buf.dones[:8, 0], [0, 0, 1, 0, 0, 1, 1, 1])
    np.testing.assert_array_equal(buf.timeouts[:8, 0], [0, 0, 1, 0, 0, 0, 0, 0])
    # the copy keeps the original's states and actions
    np.testing.assert_array_equal(buf.actions[3:6, 0, 0], a.actions)
    np.testing.assert_allclose(
        buf.next_observations["observation"][3:6, 0], a.observations["observation"][1:]
    )
    assert "achieved_goal" not in buf.observations  # pi(s, g) sees the state and the goal only


def test_rainbow_n_step_windows_stay_inside_one_goal(view) -> None:
    """The old defect: 3-step windows ran from one relabelled goal's slots into another's."""
    p = policy(view, "rainbow", prioritized_replay=False)
    walk = make_traj(
        [(1, 1), (2, 1), (3, 1), (4, 1), (5, 1), (6, 1), (7, 1)], (8, 8), terminated=False
    )
    p.add([walk])
    buf = p.model.replay_buffer
    n = buf.size()
    samples = buf._get_samples(np.arange(n))
    goals = samples.observations["desired_goal"].numpy()
    nxt = samples.next_observations["desired_goal"].numpy()
    np.testing.assert_array_equal(goals, nxt)  # a window's bootstrap state keeps its goal
    # hand computation for the copy (goal (7,1), reached at its last step 5): slot 6+3 -> 1 step
    copy = slice(6, 12)
    R = samples.rewards.numpy()[copy, 0]
    D = samples.dones.numpy()[copy, 0]
    np.testing.assert_allclose(R, [0, 0, 0, 0.99**2, 0.99, 1.0], rtol=1e-6)
    np.testing.assert_array_equal(D, [0, 0, 0, 1, 1, 1])


def test_online_schedule_one_update_per_four_transitions_and_target_copies(view) -> None:
    p = policy(view, "rainbow", learning_starts=20, target_update_transitions=36)
    tr = make_traj([(1, y) for y in range(1, 9)] + [(2, 8)] * 3, (8, 8), terminated=False)  # T=10
    n = p.add([tr])  # 10 + copy of 8 (goal (2,8) first reached at step 8)
    assert n == 18 and p.on_appended(n) == {}  # replay below learning_starts: no update owed
    before = [t.clone() for t in p.model.q_net_target.parameters()]
    r = p.on_appended(p.add([tr]))  # 36 appended: updates at transitions 20, 24, ..., 36
    assert r["policy_updates"] == 5 and p.n_updates == 5
    # the copy at transition 36 made the target the online network after those updates
    for a, b, old in zip(p.model.q_net.parameters(), p.model.q_net_target.parameters(), before):
        assert th.equal(a, b) and not th.equal(b, old)
    copied = [t.clone() for t in p.model.q_net_target.parameters()]
    p.on_appended(p.add([tr]))  # 54 appended: 4 more updates (40..52), no copy before 72
    assert p.n_updates == 9
    assert all(th.equal(a, b) for a, b in zip(copied, p.model.q_net_target.parameters()))
    assert not all(th.equal(a, b) for a, b in zip(copied, p.model.q_net.parameters()))


def test_rainbow_acts_with_fresh_noise_and_dqn_epsilon(view) -> None:
    p = policy(view, "rainbow", net_arch=[32])
    obs = {
        k: np.stack([view.observation_space[k].sample() for _ in range(256)])
        for k in view.observation_space.spaces
    }
    acts = np.stack([p.act(obs) for _ in range(10)])
    assert acts.shape == (10, 256)
    assert (acts != acts[0]).any()  # new noise every call changes some actions
    np.testing.assert_array_equal(p.greedy(obs), p.greedy(obs))  # the mean network is fixed
    q = policy(view, "dqn")
    q.epsilon = 0.0
    greedy = q.greedy(obs)
    np.testing.assert_array_equal(q.act(obs), greedy)
    q.epsilon = 1.0
    assert (q.act(obs) != greedy).any()


def test_match_layout_transposes_images_to_the_model_layout() -> None:
    space = gym.spaces.Dict(
        {
            "observation": gym.spaces.Box(0, 255, (2, 6, 5), np.uint8),
            "g": gym.spaces.Box(0, 1, (2,)),
        }
    )
    hwc = np.arange(4 * 6 * 5 * 2, dtype=np.uint8).reshape(4, 6, 5, 2)
    out = match_layout({"observation": hwc, "g": np.zeros((4, 2))}, space)
    np.testing.assert_array_equal(out["observation"], hwc.transpose(0, 3, 1, 2))
    with pytest.raises(ValueError, match="expects \\(2, 6, 5\\)"):
        match_layout({"observation": np.zeros((4, 3, 3, 3)), "g": np.zeros((4, 2))}, space)


def test_match_layout_the_other_way_and_what_passes_untouched() -> None:
    hwc_space = gym.spaces.Dict({"img": gym.spaces.Box(0, 255, (6, 5, 2), np.uint8)})
    chw = np.arange(4 * 2 * 6 * 5, dtype=np.uint8).reshape(4, 2, 6, 5)
    out = match_layout({"img": chw}, hwc_space)["img"]
    np.testing.assert_array_equal(out, chw.transpose(0, 2, 3, 1))  # CHW -> HWC
    assert out.flags["C_CONTIGUOUS"]  # a copy in the new layout, not a strided view
    hwc = np.zeros((4, 6, 5, 2), np.uint8)
    assert match_layout({"img": hwc}, hwc_space)["img"] is hwc  # already matching: untouched
    vec_space = gym.spaces.Dict({"v": gym.spaces.Box(0, 1, (3,)), "w": gym.spaces.Box(0, 1, (2,))})
    v, w = np.zeros((7, 3)), np.ones((7, 2))
    out = match_layout({"v": v, "w": w, "extra": np.zeros(1)}, vec_space)
    assert out.keys() == {"v", "w"} and out["v"] is v and out["w"] is w  # only the space's keys
    with pytest.raises(ValueError) as e:
        match_layout({"v": np.zeros((7, 4)), "w": w}, vec_space)
    assert str(e.value) == (
        "observation key 'v' has per-step shape (4,), the option policy expects (3,) "
        "(or its HWC/CHW transpose)"
    )


def test_bad_settings(view) -> None:
    with pytest.raises(ValueError, match="Unknown agent 'rainbw'"):
        policy(view, "rainbw")
    with pytest.raises(ValueError, match="Unknown her mode 'future'"):
        policy(view, "dqn", her="future")
    with pytest.raises(TypeError, match="Discrete action space"):
        GoalPolicy(view.observation_space, gym.spaces.Box(-1, 1, (2,)), None)


@pytest.mark.parametrize("agent", ["dqn", "rainbow"])
def test_a_saved_policy_loads_into_a_fresh_one_and_continues_identically(
    view, agent, tmp_path
) -> None:
    # everything a resumed accuracy run needs: networks, replay, the driver's counters and RNG,
    # epsilon and SB3's own update counters; checked by continuing both and comparing
    trajs = [
        make_traj([(1, 1), (2, 1), (3, 1), (3, 2)], (3, 2), terminated=True),
        make_traj([(5, 5), (5, 6), (6, 6), (7, 6)], (1, 7), terminated=False),
    ]
    a = policy(view, agent, train_freq=2)
    a.on_appended(a.add(trajs * 3))
    a.epsilon = 0.37
    a.rng.random(5)  # the driver's RNG has moved on from its seed
    path = tmp_path / "policy.initsets"
    a.save(str(path))
    b = policy(view, agent, train_freq=2)
    assert b.counters() != a.counters()
    b.load_state(str(path))
    ca, cb = a.counters(), b.counters()
    assert ca == cb and ca["n_appended"] > 0 and ca["n_updates"] > 0 and ca["epsilon"] == 0.37
    assert b.replay_size() == a.replay_size() > 0
    for pa, pb in zip(a.model.policy.parameters(), b.model.policy.parameters()):
        assert th.equal(pa, pb)
    obs = {
        "observation": np.random.default_rng(3).random((16, 3), dtype=np.float32),
        "desired_goal": np.random.default_rng(4).random((16, 2), dtype=np.float32),
    }
    th.manual_seed(7)  # acting noise (rainbow) drawn from the same torch state for both
    act_a = a.act(obs)
    th.manual_seed(7)
    np.testing.assert_array_equal(b.act(obs), act_a)
    # minibatches come from the global NumPy RNG (SB3's buffers), which the accuracy
    # checkpoint saves beside the policy's state, not inside it
    th.manual_seed(8), np.random.seed(8)  # noqa: NPY002
    sa = a.on_appended(a.add(trajs))
    th.manual_seed(8), np.random.seed(8)  # noqa: NPY002
    assert b.on_appended(b.add(trajs)) == sa
    for pa, pb in zip(a.model.policy.parameters(), b.model.policy.parameters()):
        assert th.equal(pa, pb)


def test_a_state_without_counters_keeps_the_fresh_ones(view) -> None:
    a = policy(view, "dqn")
    a.on_appended(a.add([make_traj([(1, 1), (2, 1), (3, 1)], (3, 1), terminated=True)] * 4))
    state = a.state_dict()
    del state["counters"]  # a state written before counters were saved
    b = policy(view, "dqn")
    fresh = b.counters()
    b.load_state_dict(state)
    assert b.counters()["n_appended"] == fresh["n_appended"] == 0
    assert b.replay_size() == a.replay_size()


def test_goal_image_becomes_an_extra_channel_in_the_models_layout() -> None:
    # the paper's agent: the goal drawn as an image channel stacked on the frame (36x36:
    # the smallest input SB3's NatureCNN takes)
    obs_space = gym.spaces.Dict(
        {
            "observation": gym.spaces.Box(0, 255, (36, 36, 1), np.uint8),
            "achieved_goal": gym.spaces.Box(0, 1, (2,)),
            "desired_goal": gym.spaces.Box(0, 1, (2,)),
        }
    )

    def goal_image(goals: np.ndarray) -> np.ndarray:  # a bright pixel at the goal's cell
        img = np.zeros((len(goals), 36, 36, 1), np.uint8)
        for i, (x, y) in enumerate((goals * 35).round().astype(int)):
            img[i, y, x, 0] = 255
        return img

    p = GoalPolicy(
        obs_space,
        gym.spaces.Discrete(3),
        lambda a, g: np.all(a == g, axis=-1),
        agent="dqn",
        goal_image=goal_image,
        buffer_size=100,
        net_arch=[8],
        seed=0,
    )
    frames = np.random.default_rng(0).integers(0, 255, (3, 36, 36, 1), dtype=np.uint8)
    goals = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], np.float32)
    out = p.net_obs({"observation": frames, "desired_goal": goals})
    assert list(out) == ["observation"]  # the goal travels only in the image
    x = out["observation"]
    assert x.shape == (3, 2, 36, 36)  # SB3's channel-first layout, frame first, then the goal
    np.testing.assert_array_equal(x[:, 0], frames[..., 0])
    assert x[0, 1, 0, 0] == x[1, 1, 0, 35] == x[2, 1, 35, 0] == 255
    assert x[:, 1].sum() == 3 * 255
    assert p.act({"observation": frames, "desired_goal": goals}).shape == (3,)
    with pytest.raises(ValueError, match="goal_image needs an HxWxC uint8 image observation"):
        GoalPolicy(
            gym.spaces.Dict(
                {
                    "observation": gym.spaces.Box(0, 1, (4,)),
                    "desired_goal": obs_space["desired_goal"],
                }
            ),
            gym.spaces.Discrete(3),
            lambda a, g: a == g,
            goal_image=goal_image,
        )


def test_act_on_takes_the_ivfs_calling_convention_and_her_none_relabels_nothing(
    view, tmp_path
) -> None:
    p = policy(view, "dqn")
    p.epsilon = 0.0  # greedy: both calls must give the same actions
    rng = np.random.default_rng(5)
    o = rng.random((9, 3), dtype=np.float32)
    g = rng.random((9, 2))  # float64 goals, as the IVF's replay may hold them
    ref = p.act({"observation": o, "desired_goal": g.astype(np.float32)})
    np.testing.assert_array_equal(p.act_on({"observation": o, "achieved_goal": o[:, :2]}, g), ref)
    np.testing.assert_array_equal(p.act_on(o, g), ref)
    tr = make_traj([(1, 1), (2, 1), (3, 1), (3, 2)], (5, 5), terminated=False)
    assert p.hindsight(tr) is not None  # "final": relabelled with (3, 2)
    assert policy(view, "dqn", her="none").hindsight(tr) is None
    # a file of another kind is refused, not read as a policy
    from sb3_initsets.common.serialization import save

    save(str(tmp_path / "other.initsets"), {"x": 1}, kind="sb3_initsets.IVF")
    with pytest.raises(ValueError, match="sb3_initsets.IVF"):
        p.load_state(str(tmp_path / "other.initsets"))


@pytest.mark.parametrize("agent", ["dqn", "rainbow"])
def test_settings_reach_the_sb3_model(view, agent) -> None:
    d = view.unwrapped
    p = GoalPolicy(
        view.observation_space,
        view.action_space,
        d.goal_reached,
        agent=agent,
        seed=4,
        learning_starts=7,
        buffer_size=333,
        learning_rate=0.0123,
        adam_eps=1e-3,
        batch_size=17,
        gamma=0.77,
        net_arch=[8],
    )
    m = p.model
    assert (m.learning_starts, m.batch_size, m.gamma, m.seed) == (7, 17, 0.77, 4)
    assert m.replay_buffer.buffer_size == 333 and m.learning_rate == 0.0123
    assert m.tau == 1.0  # hard copies, driven by appended transitions, not by SB3's schedule
    assert m.target_update_interval == 2**31 - 1
    opt = m.policy.optimizer
    assert opt.param_groups[0]["eps"] == 1e-3 and opt.param_groups[0]["lr"] == 0.0123
    # DQN explores by epsilon from 1.0; RainbowDQN by its noisy nets, with no epsilon
    assert (p.epsilon, p.noisy) == ((1.0, False) if agent == "dqn" else (0.0, True))
    if agent == "rainbow":  # the cpu-rainbow preset's policy: no noisy layers
        assert policy(view, agent, noisy=False).noisy is False
    for name in ("update_every", "target_update_transitions", "batch_size"):
        with pytest.raises(ValueError, match=f"{name} must be >= 1, got 0"):
            policy(view, agent, **{name: 0})
    with pytest.raises(TypeError, match="continuous-action domains are for the skill-chaining"):
        GoalPolicy(view.observation_space, gym.spaces.Box(-1, 1, (2,)), d.goal_reached, agent=agent)


# -- found by mutation testing (docs/testing.md): the schedule, beta, the loss, the replay's end --
def _schedule_reference(chunks, update_every, target_every, learning_starts):
    """A per-transition loop: an update at every update_every-th transition once the replay
    holds learning_starts, and a target copy after the update that passes a multiple of
    target_every. Returns (updates per chunk, number of updates done at each copy)."""
    t, n_updates, per_chunk, copies = 0, 0, [], []
    for n in chunks:
        done = 0
        for _ in range(n):
            t += 1
            if t >= learning_starts and t % update_every == 0:
                n_updates += 1
                done += 1
                if t // target_every > (t - update_every) // target_every:
                    copies.append(n_updates)
        per_chunk.append(done)
    return per_chunk, copies


# copies every 12 (a multiple of update_every) or 10 (not); learning_starts 9 (the chunk 5 -> 12
# crosses it past a multiple of 4) or 12 (a chunk ends exactly on it); annealing over 1 update
@pytest.mark.parametrize(
    ("target_every", "learning_starts", "anneal"), [(12, 10, 6), (10, 9, 1), (12, 12, 6)]
)
def test_on_appended_follows_a_per_transition_schedule(
    view, target_every, learning_starts, anneal
) -> None:
    p = policy(view, "rainbow", learning_starts=learning_starts, update_every=4,
               beta_anneal_updates=anneal, target_update_transitions=target_every)  # fmt: skip
    calls, copies, size = [], [], [0]
    beta0 = p.model.prioritized_replay_beta0

    def train(gradient_steps, batch_size):
        calls.append((gradient_steps, p.model._current_progress_remaining))
        p.model.logger.record("train/loss", float(len(calls)))  # loss i of segment i

    p.model.train = train
    p.copy_target = lambda: copies.append(p.n_updates)
    p.replay_size = lambda: size[0]
    chunks = [3, 2, 7, 1, 9, 4, 13, 2, 7, 8]
    want_steps, want_copies = _schedule_reference(chunks, 4, target_every, learning_starts)
    for n, want in zip(chunks, want_steps):
        start, n_calls, updates_before = len(calls), len(calls), p.n_updates
        size[0] += n
        out = p.on_appended(n)
        seg = calls[start:]
        assert sum(s for s, _ in seg) == want == int(out.get("policy_updates", 0))
        if want:
            losses = np.arange(n_calls + 1, len(calls) + 1, dtype=float)
            weights = np.array([s for s, _ in seg], float)
            assert out["policy_loss"] == pytest.approx((losses * weights).sum() / want)
        else:
            assert out == {}
        done = updates_before
        for s, remaining in seg:  # beta anneals with the updates done before each segment
            assert remaining == pytest.approx(1.0 - min(1.0, done / anneal))
            assert p.model.beta_schedule(remaining) == pytest.approx(
                beta0 + (1 - beta0) * min(1.0, done / anneal)
            )
            done += s
    assert copies == want_copies and len(copies) >= 3 and p.n_appended == sum(chunks)


def test_episodes_wrap_around_the_end_of_the_replay(view) -> None:
    p = policy(view, "rainbow", buffer_size=10, her="none", learning_starts=1000)
    buf = p.model.replay_buffer
    cells = [
        [(1, 1), (1, 2), (1, 3), (1, 4), (1, 5), (1, 6)],
        [(2, 1), (2, 2), (2, 3), (2, 4), (2, 5), (2, 6)],
    ]
    trs = [make_traj(c, (8, 8), terminated=False) for c in cells]  # 5 transitions each
    p.add(trs)  # exactly 10: the replay is full, the next write goes to slot 0
    assert buf.full and buf.pos == 0
    third = make_traj([(3, 1), (3, 2), (3, 3), (3, 4)], (8, 8), terminated=True)  # 3
    p.add([third])
    assert buf.full and buf.pos == 3
    x = buf.observations["observation"][:, 0, 0] * 18  # the cell's first coordinate
    np.testing.assert_allclose(x, [3, 3, 3, 1, 1, 2, 2, 2, 2, 2], atol=1e-5)
    np.testing.assert_array_equal(buf.dones[:3, 0], [0, 0, 1])  # the terminated third episode
    small = policy(view, "rainbow", buffer_size=10, her="none", learning_starts=1000)
    small.add([trs[0]])  # 5 of 10: not full
    assert not small.model.replay_buffer.full and small.model.replay_buffer.pos == 5


@pytest.mark.parametrize("agent", ["dqn", "rainbow"])
def test_defaults_are_the_reference_settings_and_the_logger_is_quiet(view, agent) -> None:
    d = view.unwrapped
    p = GoalPolicy(view.observation_space, view.action_space, d.goal_reached, agent=agent)
    assert (p.update_every, p.learning_starts, p.target_update_transitions) == (4, 1024, 32_000)
    assert (p.batch_size, p.beta_anneal_updates, p.her) == (32, 125_000, "final")
    m = p.model
    assert (m.buffer_size, m.learning_rate, m.gamma, m.seed) == (300_000, 1e-4, 0.99, 0)
    assert m.policy.optimizer.param_groups[0]["eps"] == 1.5e-4
    assert m.logger.output_formats == []  # nothing printed while it trains
    if agent == "rainbow":
        assert m.policy.optimizer.defaults["fused"] is True
    env = m.get_env().envs[0]
    for call in (env.reset, lambda: env.step(0)):  # nothing steps the placeholder env
        with pytest.raises(NotImplementedError, match="only carries spaces; train with add()"):
            call()


def test_the_seed_seeds_the_networks_and_the_exploration(view) -> None:
    a, b, c = (policy(view, "dqn", **kw) for kw in ({}, {"seed": 0}, {"seed": 1}))
    obs = {
        "observation": np.random.default_rng(0).random((64, 3)).astype(np.float32),
        "desired_goal": np.random.default_rng(1).random((64, 2)).astype(np.float32),
    }
    for p, q in zip(a.model.q_net.parameters(), b.model.q_net.parameters()):
        assert th.equal(p, q)  # the default seed is 0
    assert not all(
        th.equal(p, q) for p, q in zip(a.model.q_net.parameters(), c.model.q_net.parameters())
    )
    acts = [[x.act(obs) for _ in range(3)] for x in (a, b)]  # epsilon 1: the driver's own rng
    for u, v in zip(*acts):
        np.testing.assert_array_equal(u, v)
    assert len(set(acts[0][0].tolist())) > 1


def test_settings_of_one_are_accepted_and_goal_image_needs_an_hwc_uint8_image(view) -> None:
    p = policy(view, "dqn", update_every=1, target_update_transitions=1, batch_size=1)
    assert (p.update_every, p.target_update_transitions, p.batch_size) == (1, 1, 1)
    for img in (
        gym.spaces.Box(0, 255, (5, 5), np.uint8),
        gym.spaces.Box(0, 1, (5, 5, 1), np.float32),
    ):
        space = gym.spaces.Dict(
            {"observation": img, "achieved_goal": view.observation_space["achieved_goal"],
             "desired_goal": view.observation_space["desired_goal"]}
        )  # fmt: skip
        with pytest.raises(
            ValueError,
            match=re.escape(f"goal_image needs an HxWxC uint8 image observation, got {img}"),
        ):
            GoalPolicy(space, view.action_space, None, goal_image=lambda g: g)


def test_act_on_takes_float64_goals(view) -> None:
    p = policy(view, "rainbow", noisy=False)
    obs = np.random.default_rng(2).random((16, 3)).astype(np.float32)
    goals = np.random.default_rng(3).random((16, 2))
    np.testing.assert_array_equal(p.act_on(obs, goals), p.act_on(obs, goals.astype(np.float32)))


def test_add_skips_empty_trajectories_and_stores_each_steps_observation(view) -> None:
    p = policy(view, "rainbow", her="none")
    empty = make_traj([(1, 1)], (5, 5), terminated=False)  # one state: no transition
    a = make_traj([(1, 1), (2, 1), (3, 1), (4, 1)], (5, 5), terminated=False)
    assert len(empty) == 0 and p.add([empty, a]) == 3  # the empty one does not stop the rest
    buf = p.model.replay_buffer
    np.testing.assert_allclose(
        buf.observations["observation"][:3, 0], a.observations["observation"][:-1]
    )
    np.testing.assert_allclose(
        buf.next_observations["observation"][:3, 0], a.observations["observation"][1:]
    )


def test_match_layout_leaves_a_cubic_image_in_the_right_layout_alone() -> None:
    # 3 x 3 x 3: each transpose has the shape of the original, so only the shape test can tell
    space = gym.spaces.Dict({"img": gym.spaces.Box(0, 255, (3, 3, 3), np.uint8)})
    x = np.arange(2 * 27, dtype=np.uint8).reshape(2, 3, 3, 3)
    assert match_layout({"img": x}, space)["img"] is x


def test_an_episode_may_fill_the_replay_but_not_exceed_it(view) -> None:
    p = policy(view, "rainbow", buffer_size=5, her="none", learning_starts=1000)
    cells = [(1, y) for y in range(1, 7)]  # 5 transitions
    assert p.add([make_traj(cells, (8, 8), terminated=False)]) == 5
    assert p.model.replay_buffer.full
    longer = make_traj([(1, y) for y in range(1, 8)], (8, 8), terminated=False)  # 6
    with pytest.raises(
        ValueError, match=re.escape("an episode of 6 transitions exceeds the replay (5)")
    ):
        p.add([longer])
