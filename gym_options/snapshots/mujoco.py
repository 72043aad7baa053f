"""Snapshot backend for MuJoCo: the full integration state through ``mj_getState``/``mj_setState``.

- :class:`MujocoState`: one saved state, a flat float64 vector plus its named layout
  (``state.qpos``, ``state["warmstart"]``, ...), immutable.
- :class:`MujocoBackend`: captures/restores any Gymnasium ``MujocoEnv`` (``env.unwrapped.model``
  and ``.data``); subclass and override :meth:`MujocoBackend.model_data` and
  :meth:`MujocoBackend.observe` for simulators that keep them elsewhere (robosuite:
  ``env.sim.model._model`` / ``env.sim.data._data``).
- :func:`capture_state` / :func:`restore_state`: the same on a raw ``(MjModel, MjData)`` pair.

What is saved. By default ``mjSTATE_INTEGRATION``: every field MuJoCo itself lists as needed to
reproduce the next step exactly — ``time``, ``qpos``, ``qvel``, ``act``, the actuator
``history``, the solver warm start ``qacc_warmstart``, ``ctrl``, ``qfrc_applied``,
``xfrc_applied``, ``eq_active``, ``mocap_pos``/``mocap_quat``, ``userdata`` and plugin state.
Zero-sized components (no actuators with activation, no mocap bodies) are stored as empty
arrays. After writing the state, :meth:`~MujocoBackend.restore` runs ``mj_forward`` (and
``mj_rnePostConstraint``, so ``cfrc_ext`` contact forces are valid) to recompute every derived
quantity at the restored state (and writes the state once more, a no-op unless a future
``mj_forward`` touches it): the same actions after a restore give bit-identical
``qpos``/``qvel``. The warm start matters: without it, replays of the Ant drift (by
1e-11 to 1e-10 within 60-100 steps).

Choosing less: ``spec="physics"`` (``mjSTATE_PHYSICS``: qpos, qvel, act, history) or
``"fullphysics"`` (adds time and plugin state) store less but leave the warm start and
controls as they happen to be, so replays agree only up to solver tolerance.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from gym_options.errors import require, suggest
from gym_options.snapshots.base import SnapshotBackend

__all__ = ["MujocoState", "MujocoBackend", "capture_state", "restore_state", "STATE_SPECS"]

#: named state specs (``mujoco.mjtState`` members) accepted by :class:`MujocoBackend`.
STATE_SPECS = ("integration", "physics", "fullphysics")


def _mujoco() -> Any:
    return require("mujoco", "robotics")


def _spec_value(spec: int | str) -> int:
    mj = _mujoco()
    if isinstance(spec, str):
        if spec not in STATE_SPECS:
            raise ValueError(
                f"Unknown MuJoCo state spec {spec!r}; choose from {list(STATE_SPECS)} or pass an "
                f"int mask of mujoco.mjtState bits.{suggest(spec, STATE_SPECS)}"
            )
        return int(getattr(mj.mjtState, f"mjSTATE_{spec.upper()}"))
    if isinstance(spec, bool) or not isinstance(spec, (int, np.integer)):
        raise TypeError(f"spec must be a name or an int mask of mujoco.mjtState bits, got {spec!r}")
    full = int(mj.mjtState.mjSTATE_INTEGRATION)
    if spec <= 0 or int(spec) & ~full:
        raise ValueError(
            f"spec {int(spec)} is not a mask of mujoco.mjtState bits (1..{full}, "
            "e.g. mujoco.mjtState.mjSTATE_INTEGRATION)"
        )
    return int(spec)


#: per-model cache of layouts (a compiled model's sizes never change); weak, so models can go.
_LAYOUTS: weakref.WeakKeyDictionary[Any, dict[int, tuple[tuple[str, int, int], ...]]] = (
    weakref.WeakKeyDictionary()
)


def _layout(model: Any, spec: int) -> tuple[tuple[str, int, int], ...]:
    """(name, start, stop) of every component of ``spec``, in MuJoCo's order (by bit value)."""
    per_model = _LAYOUTS.setdefault(model, {})
    if spec not in per_model:
        per_model[spec] = _compute_layout(model, spec)
    return per_model[spec]


def _compute_layout(model: Any, spec: int) -> tuple[tuple[str, int, int], ...]:
    mj = _mujoco()
    names = {
        int(v): n[len("mjSTATE_") :].lower()
        for n, v in mj.mjtState.__members__.items()
        if int(v) & (int(v) - 1) == 0  # single bits only, not the composite specs
    }
    out, start = [], 0
    for bit in sorted(names):
        if spec & bit:
            size = int(mj.mj_stateSize(model, bit))
            out.append((names[bit], start, start + size))
            start += size
    return tuple(out)


@dataclass(frozen=True, eq=False)
class MujocoState:
    """A saved MuJoCo state: ``mj_getState`` output and its layout.

    Args:
        vector: the flat float64 state (read-only).
        spec: the ``mujoco.mjtState`` mask it was captured with.
        layout: ``(name, start, stop)`` of each component, e.g. ``("qpos", 1, 16)``.

    Examples:
        >>> import mujoco
        >>> m = mujoco.MjModel.from_xml_string(
        ...     "<mujoco><worldbody><body><freejoint/><geom size='.1'/></body></worldbody></mujoco>")
        >>> d = mujoco.MjData(m)
        >>> s = capture_state(m, d)
        >>> s.qpos.shape, s["warmstart"].shape, s.time
        ((7,), (6,), 0.0)
        >>> s.replace(qpos=[1, 2, 3, 1, 0, 0, 0]).qpos[:3]
        array([1., 2., 3.])
    """

    vector: np.ndarray
    spec: int
    layout: tuple[tuple[str, int, int], ...]

    @property
    def names(self) -> list[str]:
        return [n for n, _, _ in self.layout]

    def __getitem__(self, name: str) -> np.ndarray:
        for n, a, b in self.layout:
            if n == name:
                return self.vector[a:b]
        raise KeyError(
            f"{name!r} is not in this MuJoCo state; it holds {self.names}.{suggest(name, self.names)}"
        )

    @property
    def time(self) -> float:
        return float(self["time"][0])

    @property
    def qpos(self) -> np.ndarray:
        return self["qpos"]

    @property
    def qvel(self) -> np.ndarray:
        return self["qvel"]

    def replace(self, **components: Any) -> MujocoState:
        """A copy with some components replaced, e.g. ``state.replace(qpos=q, qvel=0 * v)``."""
        vec = self.vector.copy()
        for name, value in components.items():
            view = self[name]
            v = np.asarray(value, dtype=np.float64)
            if v.shape != view.shape and v.shape != ():
                raise ValueError(
                    f"MujocoState.replace: {name} has shape {view.shape}, got {v.shape}"
                )
            start = next(a for n, a, _ in self.layout if n == name)
            vec[start : start + view.size] = v
        return _frozen(vec, self.spec, self.layout)

    def __repr__(self) -> str:
        return f"MujocoState(time={self.time:g}, size={self.vector.size}, components={self.names})"


def _frozen(vec: np.ndarray, spec: int, layout: tuple[tuple[str, int, int], ...]) -> MujocoState:
    vec.flags.writeable = False
    return MujocoState(vec, spec, layout)


def capture_state(model: Any, data: Any, spec: int | str = "integration") -> MujocoState:
    """Save ``data``'s state (components ``spec``) as a :class:`MujocoState`."""
    mj = _mujoco()
    s = _spec_value(spec)
    vec = np.empty(int(mj.mj_stateSize(model, s)), dtype=np.float64)
    mj.mj_getState(model, data, vec, s)
    return _frozen(vec, s, _layout(model, s))


def restore_state(
    model: Any, data: Any, state: MujocoState, *, contact_forces: bool = True
) -> None:
    """Write ``state`` into ``data`` and recompute every derived quantity (``mj_forward``).

    Args:
        model, data: the MuJoCo model and data to restore into.
        state: a state captured from a model of the same structure.
        contact_forces: also run ``mj_rnePostConstraint`` so ``data.cfrc_ext`` is valid.

    Raises:
        TypeError: ``state`` is not a MujocoState.
        ValueError: the state's layout does not fit ``model`` (another model).
    """
    mj = _mujoco()
    if not isinstance(state, MujocoState):
        raise TypeError(f"expected a MujocoState, got {type(state).__name__}: {state!r}")
    expected = _layout(model, state.spec)
    if expected != state.layout:
        mine = {n: b - a for n, a, b in expected}
        theirs = {n: b - a for n, a, b in state.layout}
        diff = {n: (theirs[n], mine.get(n)) for n in theirs if theirs[n] != mine.get(n)}
        raise ValueError(
            f"MujocoState does not fit this model: component sizes (state, model) differ: {diff}"
        )
    mj.mj_setState(model, data, state.vector, state.spec)
    mj.mj_forward(model, data)
    if contact_forces:
        mj.mj_rnePostConstraint(model, data)
    # mj_forward leaves the integration state alone in MuJoCo 3.9 (checked by the tests); the
    # second write is a cheap guarantee for versions or plugins that do touch it.
    mj.mj_setState(model, data, state.vector, state.spec)


class MujocoBackend(SnapshotBackend):
    """Save/restore any Gymnasium ``MujocoEnv`` (or any env exposing a MuJoCo model and data).

    Args:
        spec: which state components to save: ``"integration"`` (default; bit-exact replays),
            ``"physics"``, ``"fullphysics"`` or an int mask of ``mujoco.mjtState`` bits.
        contact_forces: recompute ``cfrc_ext`` after a restore (gymnasium's Ant observes it).

    Examples:
        >>> import gymnasium as gym
        >>> env = gym.make("InvertedPendulum-v5")
        >>> _ = env.reset(seed=0)
        >>> backend = MujocoBackend()
        >>> s = backend.capture(env)
        >>> _ = env.step(env.action_space.sample())
        >>> backend.restore(env, s)
        >>> bool((env.unwrapped.data.qpos == s.qpos).all())
        True
    """

    name = "mujoco"

    def __init__(self, *, spec: int | str = "integration", contact_forces: bool = True) -> None:
        self.spec = _spec_value(spec)
        self.contact_forces = bool(contact_forces)

    def model_data(self, env: gym.Env) -> tuple[Any, Any]:
        """The ``(MjModel, MjData)`` of ``env``; override for simulators that keep them elsewhere."""
        e = env.unwrapped
        model, data = getattr(e, "model", None), getattr(e, "data", None)
        mj = _mujoco()
        if not isinstance(model, mj.MjModel) or not isinstance(data, mj.MjData):
            raise TypeError(
                f"{type(e).__name__} has no MuJoCo .model/.data (MjModel/MjData); subclass "
                "MujocoBackend and override model_data(env) for this simulator"
            )
        return model, data

    def capture(self, env: gym.Env) -> MujocoState:
        return capture_state(*self.model_data(env), self.spec)

    def restore(self, env: gym.Env, state: MujocoState) -> None:
        model, data = self.model_data(env)
        restore_state(model, data, state, contact_forces=self.contact_forces)

    def observe(self, env: gym.Env) -> Any:
        """The env's own observation function (gymnasium ``MujocoEnv._get_obs``)."""
        return env.unwrapped._get_obs()
