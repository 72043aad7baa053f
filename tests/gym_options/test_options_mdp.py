"""The options-MDP view: option steps, discounting, durations and the initiation mask."""

from __future__ import annotations

import re

import numpy as np
import pytest

from gym_options import OptionsMDP
from gym_options.domains.four_rooms import ROOM_CENTRES, FourRoomsEnv


class BFSPolicy:
    """Shortest-path controller for the goal in the observation dict."""

    def __init__(self, d: FourRoomsEnv) -> None:
        self.d = d
        self.dist = {c: d.distances_to(c) for c in ROOM_CENTRES.values()}

    def __call__(self, obs: dict) -> int:
        cell = tuple(int(v) for v in np.rint(obs["desired_goal"] * 18))
        xyd = np.array([[*self.d.agent_cell, self.d.agent_dir]])
        return int(self.d.greedy_actions(self.dist[cell], xyd)[0])


def test_option_step_runs_to_termination() -> None:
    d = FourRoomsEnv(obs_type="symbolic")
    env = OptionsMDP(d, BFSPolicy(d), gamma=0.9)
    i = d.option_names.index("top_left")
    start = [k for k, s in enumerate(d.start_states) if s.state.agent_pos == (2, 2)][0]
    obs, _ = env.reset(options={"start_state": start})
    expected = int(d.distances_to(ROOM_CENTRES["top_left"])[2, 2, 0])
    obs, ret, term, trunc, info = env.step(i)
    assert info["option_success"] and info["duration"] == expected
    assert d.agent_cell == (5, 5) and ret == 0.0  # FourRooms has no task reward
    np.testing.assert_allclose(obs, [5 / 18, 5 / 18, d.agent_dir / 3])


def test_unreachable_option_stops_at_horizon() -> None:
    d = FourRoomsEnv(obs_type="symbolic", horizon=5)
    env = OptionsMDP(d, BFSPolicy(d))
    start = [k for k, s in enumerate(d.start_states) if s.state.agent_pos == (1, 1)][0]
    env.reset(options={"start_state": start})
    _, _, _, _, info = env.step(d.option_names.index("bottom_right"))
    assert not info["option_success"] and info["duration"] == 5


def test_initiation_mask_default_predicate_and_learned() -> None:
    d = FourRoomsEnv(obs_type="symbolic")
    env = OptionsMDP(d, BFSPolicy(d), max_decisions=2)
    env.reset(seed=0)
    np.testing.assert_array_equal(env.initiation_mask(), [True] * 4)
    d.options[1].initiation = lambda dom: dom.agent_cell[0] > 9
    start = [k for k, s in enumerate(d.start_states) if s.state.agent_pos == (1, 1)][0]
    env.reset(options={"start_state": start})
    np.testing.assert_array_equal(env.action_masks(), [True, False, True, True])
    env.initiation_fn = lambda dom, obs: obs[:1].repeat(4) > 0.5
    np.testing.assert_array_equal(env.initiation_mask(), [False] * 4)
    env.step(0)
    _, _, _, trunc, _ = env.step(0)
    assert trunc  # max_decisions


def test_sb3_model_as_option_policy() -> None:
    import gymnasium as gym
    from stable_baselines3 import DQN

    model = DQN(
        "MultiInputPolicy",
        gym.make("InitSet-FourRooms-Symbolic-v0"),
        policy_kwargs={"net_arch": [8]},
    )
    d = FourRoomsEnv(obs_type="symbolic", horizon=3)
    env = OptionsMDP(d, model)
    env.reset(seed=0)
    _, _, _, _, info = env.step(0)
    assert 1 <= info["duration"] <= 3


def test_bad_input() -> None:
    d = FourRoomsEnv(obs_type="symbolic")
    env = OptionsMDP(d, BFSPolicy(d))
    env.reset(seed=0)
    with pytest.raises(
        ValueError, match=re.escape("action 7 is not an option index in Discrete(4)")
    ):
        env.step(7)
    with pytest.raises(ValueError, match=re.escape("gamma must be in [0, 1], got 1.5")):
        OptionsMDP(d, BFSPolicy(d), gamma=1.5)
    with pytest.raises(
        TypeError, match=re.escape("option_policy must be callable or have .predict(), got 3")
    ):
        OptionsMDP(d, 3)


# -- found by mutation testing (scripts/mutate.py options_mdp) ---------------------------------


def _stay(obs: dict) -> int:
    return 0  # FourRooms: turn left, never reaches a goal


def test_the_option_execution_view_is_refused_anywhere_in_the_stack() -> None:
    import gymnasium as gym

    view = gym.make("InitSet-FourRooms-Symbolic-v0")
    msg = (
        f"OptionsMDP needs the options domain, not an option-execution view: got {view}. "
        "Pass the domain (e.g. gym.make('InitSet-...').unwrapped) and the option policy "
        "trained on the view."
    )
    with pytest.raises(TypeError, match=f"^{re.escape(msg)}$"):
        OptionsMDP(view, _stay)
    outer = gym.wrappers.TimeLimit(view, 10)  # the view one wrapper down
    with pytest.raises(TypeError, match="not an option-execution view"):
        OptionsMDP(outer, _stay)
    OptionsMDP(gym.wrappers.TimeLimit(view.unwrapped, 10), _stay)  # a plain wrapper is fine


def test_constructor_checks_and_their_messages() -> None:
    d = FourRoomsEnv(obs_type="symbolic")
    with pytest.raises(ValueError, match=re.escape("max_decisions must be >= 1 or None, got 0")):
        OptionsMDP(d, _stay, max_decisions=0)
    OptionsMDP(d, _stay, max_decisions=1)  # 1 is allowed
    d.options.clear()
    with pytest.raises(
        ValueError, match=re.escape("FourRoomsEnv has no options; add one with add_option()")
    ):
        OptionsMDP(d, _stay)


def test_constructor_arguments_are_recorded_in_the_spec() -> None:
    import gymnasium as gym

    d = gym.make("InitSet-FourRooms-Symbolic-v0").unwrapped

    def fn(dom, obs):
        return [True] * 4

    env = OptionsMDP(d, _stay, gamma=0.5, max_decisions=7, initiation_fn=fn)
    kwargs = env.spec.additional_wrappers[-1].kwargs
    assert kwargs == {"option_policy": _stay, "gamma": 0.5, "max_decisions": 7, "initiation_fn": fn}


def _truncations(env: OptionsMDP, n: int) -> list[bool]:
    return [env.step(0)[3] for _ in range(n)]


def test_max_decisions_counts_from_each_reset_and_defaults_to_100() -> None:
    d = FourRoomsEnv(obs_type="symbolic", horizon=1)
    env = OptionsMDP(d, _stay, max_decisions=3)
    for seed in (0, 1):
        env.reset(seed=seed)
        assert _truncations(env, 3) == [False, False, True]
    env = OptionsMDP(d, _stay, max_decisions=1)
    env.reset(seed=0)
    assert _truncations(env, 1) == [True]
    env = OptionsMDP(d, _stay)  # the default: 100 decisions
    env.reset(seed=0)
    assert _truncations(env, 100) == [False] * 99 + [True]


def test_reset_seeds_the_domain() -> None:
    d, plain = FourRoomsEnv(obs_type="symbolic"), FourRoomsEnv(obs_type="symbolic")
    env = OptionsMDP(d, _stay)
    starts = []
    for seed in range(10):
        obs, info = env.reset(seed=seed)
        obs2, info2 = plain.reset(seed=seed)
        assert info["start_state"] == info2["start_state"]
        np.testing.assert_array_equal(obs, obs2)
        starts.append(info["start_state"])
    assert len(set(starts)) > 5  # the seed matters: 10 draws over 260 start states


class _Both:
    """Callable and with a ``predict``: the view calls it (``predict`` would turn right)."""

    def __call__(self, obs: dict) -> int:
        return 0

    def predict(self, obs: dict, deterministic: bool = False) -> tuple[int, None]:
        return 1, None


class _Predictor:
    """SB3-style: ``predict`` turns left when deterministic, right otherwise."""

    def __init__(self) -> None:
        self.calls: list[bool] = []

    def predict(self, obs: dict, deterministic: bool = False) -> tuple[int, None]:
        self.calls.append(deterministic)
        return (0 if deterministic else 1), None


def test_a_callable_is_called_and_a_predictor_is_asked_deterministically() -> None:
    d = FourRoomsEnv(obs_type="symbolic", horizon=3)
    env = OptionsMDP(d, _Both())
    env.reset(options={"start_state": 0})  # facing east (0)
    env.step(0)
    assert d.agent_dir == (0 - 3) % 4  # three left turns
    pred = _Predictor()
    env = OptionsMDP(d, pred)
    env.reset(options={"start_state": 0})
    env.step(0)
    assert pred.calls == [True, True, True] and d.agent_dir == 1


def test_initiation_fn_sees_the_domain_and_the_current_observation() -> None:
    d = FourRoomsEnv(obs_type="symbolic", horizon=2)
    seen = []

    def fn(dom, obs):
        seen.append((dom, np.array(obs)))
        return np.array([[dom.agent_dir == k for k in range(4)]])  # (1, 4): flattened

    env = OptionsMDP(d, _stay, initiation_fn=fn)
    obs0, _ = env.reset(options={"start_state": 0})
    mask = env.initiation_mask()
    assert mask.dtype == bool and mask.tolist() == [True, False, False, False]
    obs1, *_ = env.step(0)  # two left turns: facing west (2)
    assert env.initiation_mask().tolist() == [False, False, True, False]
    assert seen[0][0] is d and seen[1][0] is d
    np.testing.assert_array_equal(seen[0][1], obs0)
    np.testing.assert_array_equal(seen[1][1], obs1)
    env.initiation_fn = lambda dom, obs: [0, 1, 2, 0, 1]  # extra values (a later option) cut
    mask = env.initiation_mask()
    assert mask.dtype == bool and mask.tolist() == [False, True, True, False]
    env.initiation_fn = lambda dom, obs: [1, 1, 1]
    with pytest.raises(
        ValueError, match=f"^{re.escape('initiation_fn returned 3 values for 4 options')}$"
    ):
        env.initiation_mask()


def test_initiation_predicates_that_hold_and_no_warning_when_one_may_start() -> None:
    import warnings

    d = FourRoomsEnv(obs_type="symbolic")
    d.options[0].initiation = lambda dom: dom.agent_cell[0] < 9  # holds at (1, 1)
    d.options[1].initiation = lambda dom: dom.agent_cell[0] > 9  # does not
    env = OptionsMDP(d, _stay)
    env.reset(options={"start_state": 0})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_array_equal(env.initiation_mask(), [True, False, True, True])


def test_the_no_option_warning_names_the_state_and_the_mask() -> None:
    from gym_options.wrappers.options_mdp import InitiationWarning

    d = FourRoomsEnv(obs_type="symbolic")
    env = OptionsMDP(d, _stay, initiation_fn=lambda dom, obs: [False] * 4)
    env.reset(options={"start_state": 0})
    msg = (
        "OptionsMDP: no option can start in the current state (1, 1, 0) (initiation mask "
        "[False, False, False, False] over ['top_left', 'top_right', 'bottom_left', "
        "'bottom_right']); a masked policy has nothing to choose. Check the initiation_fn / "
        "Option.initiation predicates."
    )
    with pytest.warns(InitiationWarning) as record:
        env.initiation_mask()
    assert len(record) == 1 and str(record[0].message) == msg
    assert record[0].category is InitiationWarning


def test_step_reports_the_option_and_its_goal_and_carries_the_observation() -> None:
    d = FourRoomsEnv(obs_type="symbolic", horizon=2)
    seen: list[np.ndarray] = []

    def pol(obs: dict) -> int:
        seen.append(obs["observation"].copy())
        return 0

    env = OptionsMDP(d, pol)
    env.reset(options={"start_state": 0})
    obs1, _, _, _, info = env.step(2)
    assert info["option"] == 2 and isinstance(info["option"], int)
    np.testing.assert_array_equal(info["option_goal"], np.array([5, 14], np.float32) / 18)
    env.step(np.int64(3))
    np.testing.assert_array_equal(seen[2], obs1)  # the next option starts where the last ended


def test_goals_are_drawn_from_the_domain_generator_and_state() -> None:
    import copy

    from gym_options.options import Option

    d = FourRoomsEnv(obs_type="symbolic", horizon=1)
    d.options[0] = Option("random", goal=lambda rng: rng.uniform(0, 1, 2), horizon=1)
    d.options[1] = Option(
        "ahead", goal=lambda rng, dom: dom.achieved_goal() + 1 / 18, goal_sees_state=True
    )
    env = OptionsMDP(d, _stay)
    env.reset(seed=3, options={"start_state": 0})
    rng = copy.deepcopy(d.np_random)
    _, _, _, _, info = env.step(0)
    np.testing.assert_array_equal(info["option_goal"], rng.uniform(0, 1, 2).astype(np.float32))
    _, _, _, _, info = env.step(1)
    np.testing.assert_allclose(info["option_goal"], [2 / 18, 2 / 18])  # from (1, 1)
