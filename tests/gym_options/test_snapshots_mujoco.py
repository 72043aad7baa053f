"""The MuJoCo snapshot backend: layout, bit-exact replays, generic MujocoEnv use, errors."""

from __future__ import annotations

import re
import sys

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from gym_options.snapshots.mujoco import MujocoBackend, MujocoState, capture_state, restore_state

# a free body falling onto a floor (contacts -> the solver's warm start matters), a hinge driven by
# an actuator with activation dynamics (act), and a mocap body welded to a second free body.
XML = """
<mujoco>
  <worldbody>
    <geom type="plane" size="5 5 .1"/>
    <body name="ball" pos="0 0 .5"><freejoint/><geom size=".1" mass="1"/></body>
    <body name="arm" pos="1 0 .3">
      <joint name="hinge" type="hinge" axis="0 1 0"/><geom type="capsule" fromto="0 0 0 .3 0 0" size=".03"/>
    </body>
    <body name="target" mocap="true" pos="-1 0 .5"><geom size=".05" contype="0" conaffinity="0"/></body>
    <body name="follower" pos="-1 0 .5"><freejoint/><geom size=".05"/></body>
  </worldbody>
  <equality><weld body1="target" body2="follower"/></equality>
  <actuator><general joint="hinge" dyntype="filter" dynprm=".05" gainprm="2"/></actuator>
</mujoco>
"""


@pytest.fixture()
def sim() -> tuple[mujoco.MjModel, mujoco.MjData]:
    m = mujoco.MjModel.from_xml_string(XML)
    return m, mujoco.MjData(m)


def _run(m: mujoco.MjModel, d: mujoco.MjData, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        d.ctrl[:] = rng.uniform(-1, 1, m.nu)
        d.mocap_pos[0] += rng.normal(0, 0.01, 3)
        mujoco.mj_step(m, d)
        out.append(np.concatenate([[d.time], d.qpos, d.qvel, d.act, d.mocap_pos.ravel()]))
    return np.array(out)


def test_layout_names_every_component(sim) -> None:
    m, d = sim
    _run(m, d, 20, seed=0)
    s = capture_state(m, d)
    assert s.names[:3] == ["time", "qpos", "qvel"] and {"act", "warmstart", "ctrl"} <= set(s.names)
    assert s.time == d.time
    np.testing.assert_array_equal(s.qpos, d.qpos)
    np.testing.assert_array_equal(s.qvel, d.qvel)
    np.testing.assert_array_equal(s["act"], d.act)
    np.testing.assert_array_equal(s["warmstart"], d.qacc_warmstart)
    np.testing.assert_array_equal(s["mocap_pos"], d.mocap_pos.ravel())
    np.testing.assert_array_equal(s["mocap_quat"], d.mocap_quat.ravel())
    assert s.vector.size == mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_INTEGRATION)
    assert not s.vector.flags.writeable
    assert d.act.size == 1 and np.abs(d.act).sum() > 0  # the filter actuator really has state


def test_restore_replays_bit_exactly(sim) -> None:
    m, d = sim
    _run(m, d, 50, seed=0)  # the ball lands: contacts are active
    s = capture_state(m, d)
    first = _run(m, d, 100, seed=1)
    _run(m, d, 30, seed=2)  # wander off
    restore_state(m, d, s)
    np.testing.assert_array_equal(capture_state(m, d).vector, s.vector)
    np.testing.assert_array_equal(_run(m, d, 100, seed=1), first)


def test_mj_forward_leaves_the_integration_state_alone(sim) -> None:
    m, d = sim
    _run(m, d, 50, seed=0)
    s = capture_state(m, d)
    mujoco.mj_forward(m, d)
    np.testing.assert_array_equal(capture_state(m, d).vector, s.vector)


def test_without_the_warm_start_replays_only_agree_to_tolerance() -> None:
    """Why the default spec is mjSTATE_INTEGRATION: the Ant's contacts need the warm start."""
    env = gym.make("Ant-v5").unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(30):
        env.step(rng.uniform(-1, 1, 8))
    full, phys = MujocoBackend(), MujocoBackend(spec="physics")
    s_full, s_phys = full.capture(env), phys.capture(env)
    acts = rng.uniform(-1, 1, (60, 8))

    def roll() -> np.ndarray:
        return np.array([env.step(a)[0] for a in acts])

    ref = roll()
    full.restore(env, s_full)
    np.testing.assert_array_equal(roll(), ref)
    env.data.qacc_warmstart[:] = 0.0  # what a qpos/qvel-only restore leaves behind in general
    phys.restore(env, s_phys)
    drift = np.abs(roll() - ref).max()
    assert 0 < drift < 1e-4


def test_backend_on_a_gymnasium_mujoco_env() -> None:
    env = gym.make("Hopper-v5")
    backend = MujocoBackend()
    env.reset(seed=0)
    for _ in range(10):
        env.step(env.action_space.sample())
    obs_before = env.unwrapped._get_obs()
    s = backend.capture(env)
    for _ in range(10):
        env.step(env.action_space.sample())
    backend.restore(env, s)
    np.testing.assert_array_equal(backend.observe(env), obs_before)
    # derived quantities are recomputed at the restored state
    d = env.unwrapped.data
    probe = mujoco.MjData(env.unwrapped.model)
    probe.qpos[:], probe.qvel[:] = d.qpos, d.qvel
    mujoco.mj_forward(env.unwrapped.model, probe)
    np.testing.assert_array_equal(d.xpos, probe.xpos)


def test_replace_builds_new_states(sim) -> None:
    m, d = sim
    s = capture_state(m, d)
    q = s.qpos.copy()
    q[:3] = (0.5, 0.25, 1.0)
    t = s.replace(qpos=q, qvel=0.0)
    assert s.qpos[0] == 0.0 and not t.vector.flags.writeable
    restore_state(m, d, t)
    np.testing.assert_array_equal(d.qpos[:3], [0.5, 0.25, 1.0])
    assert "MujocoState(time=0" in repr(t)


def test_errors(sim) -> None:
    m, d = sim
    s = capture_state(m, d)
    other = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='.1'/></body></worldbody></mujoco>"
    )
    with pytest.raises(ValueError, match=re.escape("MujocoState does not fit this model")):
        restore_state(other, mujoco.MjData(other), s)
    with pytest.raises(TypeError, match=re.escape("expected a MujocoState, got ndarray")):
        restore_state(m, d, s.vector)
    with pytest.raises(KeyError, match=re.escape("'qpso' is not in this MuJoCo state")):
        s["qpso"]
    with pytest.raises(
        ValueError, match=re.escape("MujocoState.replace: qpos has shape (15,), got (3,)")
    ):
        s.replace(qpos=np.zeros(3))
    with pytest.raises(
        ValueError,
        match=re.escape(
            "Unknown MuJoCo state spec 'phsyics'; choose from ['integration', 'physics', 'fullphysics']"
        ),
    ):
        MujocoBackend(spec="phsyics")
    with pytest.raises(ValueError, match=re.escape("spec 0 is not a mask of mujoco.mjtState bits")):
        MujocoBackend(spec=0)
    with pytest.raises(TypeError, match=re.escape("has no MuJoCo .model/.data")):
        MujocoBackend().capture(gym.make("CartPole-v1"))
    assert isinstance(capture_state(m, d, "physics"), MujocoState)


# -- found by mutation testing (docs/testing.md) --------------------------------------------
def test_a_smaller_spec_holds_only_its_components(sim) -> None:
    m, d = sim
    _run(m, d, 20, seed=0)
    p = capture_state(m, d, "physics")
    assert p.layout == (("qpos", 0, 15), ("qvel", 15, 28), ("act", 28, 29), ("history", 29, 29))
    assert p.vector.size == 29
    np.testing.assert_array_equal(p.qpos, d.qpos)
    np.testing.assert_array_equal(p["act"], d.act)
    t = capture_state(m, d, 1)  # the smallest mask: mjSTATE_TIME alone
    assert t.names == ["time"] and t.time == d.time


def test_spec_must_be_a_name_or_an_int_mask() -> None:
    for bad in (True, 3.0, None):
        with pytest.raises(
            TypeError,
            match=re.escape(
                f"spec must be a name or an int mask of mujoco.mjtState bits, got {bad!r}"
            ),
        ):
            MujocoBackend(spec=bad)
    full = int(mujoco.mjtState.mjSTATE_INTEGRATION)
    with pytest.raises(
        ValueError,
        match=re.escape(
            f"spec {full + 1} is not a mask of mujoco.mjtState bits (1..{full}, "
            "e.g. mujoco.mjtState.mjSTATE_INTEGRATION)"
        ),
    ):
        MujocoBackend(spec=full + 1)
    assert MujocoBackend(spec=np.int64(1)).spec == 1


def test_a_state_of_another_model_names_each_size_that_differs(sim) -> None:
    m, d = sim
    other = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='.1'/></body></worldbody></mujoco>"
    )
    # (this state's size, the other model's): nq 15 / 7, nv 13 / 6, 5 / 2 bodies of 6 forces,
    # one actuator, weld and mocap body here and none there
    diff = {
        "qpos": (15, 7), "qvel": (13, 6), "act": (1, 0), "warmstart": (13, 6), "ctrl": (1, 0),
        "qfrc_applied": (13, 6), "xfrc_applied": (30, 12), "eq_active": (1, 0),
        "mocap_pos": (3, 0), "mocap_quat": (4, 0),
    }  # fmt: skip
    with pytest.raises(ValueError, match=re.escape(f"(state, model) differ: {diff}")):
        restore_state(other, mujoco.MjData(other), capture_state(m, d))


def _contact_forces(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    probe = mujoco.MjData(m)
    mujoco.mj_setState(m, probe, capture_state(m, d).vector, mujoco.mjtState.mjSTATE_INTEGRATION)
    mujoco.mj_forward(m, probe)
    mujoco.mj_rnePostConstraint(m, probe)
    return probe.cfrc_ext.copy()


def test_contact_forces_are_recomputed_by_default_and_left_when_asked(sim) -> None:
    m, d = sim
    _run(m, d, 50, seed=0)  # the ball rests on the floor: contact forces are non-zero
    s = capture_state(m, d)
    _run(m, d, 30, seed=2)
    mujoco.mj_rnePostConstraint(m, d)
    stale = d.cfrc_ext.copy()
    restore_state(m, d, s)
    np.testing.assert_array_equal(d.cfrc_ext, _contact_forces(m, d))
    assert not np.array_equal(d.cfrc_ext, stale) and np.abs(d.cfrc_ext).max() > 0

    class Sim:  # an env exposing the pair, as gymnasium's MujocoEnv does
        unwrapped = None

    env = Sim()
    env.unwrapped, env.model, env.data = env, m, d
    _run(m, d, 30, seed=3)
    mujoco.mj_rnePostConstraint(m, d)
    stale = d.cfrc_ext.copy()
    MujocoBackend(contact_forces=False).restore(env, s)
    np.testing.assert_array_equal(d.cfrc_ext, stale)  # not recomputed
    MujocoBackend().restore(env, s)
    np.testing.assert_array_equal(d.cfrc_ext, _contact_forces(m, d))


def test_an_env_needs_both_model_and_data(sim) -> None:
    m, _ = sim

    class ModelOnly(gym.Env):
        model = m

    with pytest.raises(
        TypeError,
        match=re.escape(
            "ModelOnly has no MuJoCo .model/.data (MjModel/MjData); subclass MujocoBackend and "
            "override model_data(env) for this simulator"
        ),
    ):
        MujocoBackend().capture(ModelOnly())


def test_a_missing_mujoco_names_the_extra(monkeypatch) -> None:
    from gym_options.errors import DependencyNotInstalled

    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(DependencyNotInstalled, match=re.escape('pip install "initsets[robotics]"')):
        MujocoBackend()
