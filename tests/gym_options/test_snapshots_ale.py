"""The ALE snapshot backend: exact restores of emulator + frame stack, bytes, RNG, errors."""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap

import numpy as np
import pytest

pytest.importorskip("ale_py")

from gym_options.domains.montezuma import MontezumaRevengeEnv  # noqa: E402
from gym_options.snapshots.ale import AleBackend, AleState  # noqa: E402

ACTIONS = np.random.default_rng(0).integers(0, 18, 40)


@pytest.fixture(scope="module")
def env() -> MontezumaRevengeEnv:
    e = MontezumaRevengeEnv(start_states=())
    e.reset(seed=0)
    for a in [5] * 8:  # down the ladder: not the new-game state
        e.step(a)
    return e


def _play(env: MontezumaRevengeEnv, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    frames, rams = [], []
    for a in actions:
        frames.append(env.step(int(a))[0])
        rams.append(env.ale.getRAM())
    return np.array(frames), np.array(rams)


def test_capture_restore_is_exact(env: MontezumaRevengeEnv) -> None:
    backend = AleBackend()
    ram_at = env.ale.getRAM()
    state = backend.capture(env)
    assert isinstance(state, AleState) and state.rgb is None
    np.testing.assert_array_equal(backend.observe(env), env.frame_stack)
    a = _play(env, ACTIONS)
    backend.restore(env, state)
    np.testing.assert_array_equal(backend.observe(env), state.frames)  # before any step
    np.testing.assert_array_equal(env.ale.getRAM(), ram_at)
    b = _play(env, ACTIONS)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    # the snapshot is a copy: stepping did not change it
    assert not np.array_equal(state.frames, env.frame_stack)


def test_bytes_round_trip_in_a_fresh_process(env: MontezumaRevengeEnv, tmp_path) -> None:
    state = AleBackend(keep_rgb=True).capture(env)
    assert state.rgb is not None and state.rgb.shape == (210, 160, 3)
    path = tmp_path / "state.bin"
    path.write_bytes(state.to_bytes())
    back = AleState.from_bytes(path.read_bytes())
    np.testing.assert_array_equal(back.frames, state.frames)
    np.testing.assert_array_equal(back.rgb, state.rgb)
    AleBackend().restore(env, state)
    ram0 = env.ale.getRAM()
    frames, rams = _play(env, ACTIONS)
    script = textwrap.dedent(
        f"""
        import numpy as np, sys
        from gym_options.domains.montezuma import MontezumaRevengeEnv
        from gym_options.snapshots.ale import AleBackend, AleState
        env = MontezumaRevengeEnv(start_states=())
        AleBackend().restore(env, AleState.from_bytes(open({str(path)!r}, "rb").read()))
        out = [env.ale.getRAM()]
        frames = []
        for a in {ACTIONS.tolist()}:
            frames.append(env.step(a)[0]); out.append(env.ale.getRAM())
        np.savez({str(tmp_path / "out.npz")!r}, ram=np.array(out), frames=np.array(frames))
        """
    )
    subprocess.run([sys.executable, "-c", script], check=True, capture_output=True)
    with np.load(tmp_path / "out.npz") as z:
        np.testing.assert_array_equal(z["ram"][0], ram0)
        np.testing.assert_array_equal(z["ram"][1:], rams)
        np.testing.assert_array_equal(z["frames"], frames)


def test_include_rng_makes_sticky_replays_exact() -> None:
    env = MontezumaRevengeEnv(repeat_action_probability=0.25, start_states=())
    env.reset(seed=3)
    actions = np.random.default_rng(3).integers(0, 18, 80)
    results = {}
    for include_rng in (True, False, None):  # None: the default
        backend = AleBackend() if include_rng is None else AleBackend(include_rng=include_rng)
        state = backend.capture(env)
        a = _play(env, actions)
        backend.restore(env, state)
        b = _play(env, actions)
        results[include_rng] = np.array_equal(a[1], b[1]) and np.array_equal(a[0], b[0])
        backend.restore(env, state)
    # with the RNG the replay is exact; without it (the default) the sticky draws differ
    assert results == {True: True, False: False, None: False}


def test_errors(env: MontezumaRevengeEnv) -> None:
    import gymnasium as gym

    backend = AleBackend()
    with pytest.raises(
        TypeError,
        match=re.escape(
            "AleBackend needs an env with `ale` and `frame_stack` attributes, got CartPoleEnv"
        ),
    ):
        backend.capture(gym.make("CartPole-v1"))

    class OnlyAle(gym.Env):  # an ALE env without the frame stack this backend restores
        ale = env.ale

    with pytest.raises(TypeError, match="got OnlyAle"):
        backend.capture(OnlyAle())
    with pytest.raises(TypeError, match=re.escape("AleBackend restores an AleState, got dict")):
        backend.restore(env, {})
    bad = AleState(env.ale.cloneState(), np.zeros((2, 84, 84), np.uint8))
    with pytest.raises(
        ValueError,
        match=re.escape("snapshot frame stack has shape (2, 84, 84), this env's is (4, 84, 84)"),
    ):
        backend.restore(env, bad)


def test_a_state_without_rgb_round_trips_without_it(env: MontezumaRevengeEnv) -> None:
    state = AleBackend().capture(env)
    back = AleState.from_bytes(state.to_bytes())
    assert back.rgb is None
    np.testing.assert_array_equal(back.frames, state.frames)


def test_loading_without_ale_py_names_the_extra(monkeypatch) -> None:
    from gym_options.errors import DependencyNotInstalled

    monkeypatch.setitem(sys.modules, "ale_py", None)  # import ale_py now raises ImportError
    with pytest.raises(DependencyNotInstalled, match=re.escape('pip install "initsets[atari]"')):
        AleState.from_bytes(b"")
