"""Refusals before the accuracy experiment builds anything costly: env ids, domains, memory."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import gymnasium as gym

from gym_options.domain import find_domain
from gym_options.errors import suggest

if TYPE_CHECKING:
    from sb3_initsets.experiments.accuracy import AccuracyConfig

CONTINUOUS_HINT = (
    "continuous-action domains (InitSet-Door-v0, InitSet-Lever-v0, InitSet-Slide-v0, "
    "InitSet-AntMediumMaze-v0) are run by the manipulation experiment (docs/manipulation.md)"
)

# entry-point modules of domains with continuous actions: refused from the registry alone
# (building one robosuite env takes seconds); other domains are checked on one instance
_CONTINUOUS_MODULES = (
    "gym_options.domains.manipulation",
    "gym_options.domains.ant_maze",
    "gym_options.domains.point_maze",
)


def check_env_id(env_id: str) -> None:
    """Refuse an env id this experiment cannot run, from its registry entry (no env is built).

    Raises:
        ValueError: unknown id. TypeError: a known continuous-action domain.
    """
    if env_id not in gym.registry:
        raise ValueError(f"Unknown env id {env_id!r}.{suggest(env_id, list(gym.registry))}")
    ep = gym.registry[env_id].entry_point
    if isinstance(ep, str) and ep.startswith("gym_options.registration:"):
        from gym_options import registration  # a ViewCreator names its domain's module

        ep = getattr(getattr(registration, ep.split(":")[1], None), "domain_entry_point", ep)
    module = ep.split(":")[0] if isinstance(ep, str) else getattr(ep, "__module__", "")
    if module.startswith(_CONTINUOUS_MODULES):
        raise TypeError(
            f"the accuracy experiment trains a DQN option policy, which needs Discrete actions; "
            f"{env_id} has continuous actions. {CONTINUOUS_HINT}"
        )


def rss_bytes() -> int:
    """This process's resident memory (0 where /proc is missing: the check is then skipped)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def available_bytes() -> int | None:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def fit_n_envs(cfg: AccuracyConfig, n_envs: int, env_bytes: int) -> int:
    """``n_envs``, shrunk (with a warning) so the envs fit in 70% of the available memory.

    ``env_bytes`` is the memory one env instance took when it was built (an overestimate:
    it includes the modules its first build imported).

    Raises:
        MemoryError: not even one more env fits.
    """
    avail = available_bytes()
    if avail is None or env_bytes * n_envs <= 0.7 * avail:
        return n_envs
    fit = int(0.7 * avail // env_bytes)
    if fit < 1:
        raise MemoryError(
            f"one {cfg.env_id} env took {env_bytes / 1e6:.0f} MB and only "
            f"{avail / 1e6:.0f} MB are available: free memory and rerun"
        )
    import warnings

    warnings.warn(
        f"--n-envs {n_envs}: {n_envs} {cfg.env_id} envs of about {env_bytes / 1e6:.0f} MB each "
        f"would not fit in the {avail / 1e6:.0f} MB available; stepping {fit} at a time "
        "instead (the results are the same, only slower)",
        stacklevel=2,
    )
    return fit


def check_domain(cfg: AccuracyConfig, probe: gym.Env, *, needs_policy: bool = True) -> None:
    """Refuse, from one env instance, a domain this experiment cannot run (before building more).

    Raises:
        ValueError: no start states. TypeError: not a Discrete action space.
    """
    domain = find_domain(probe)
    if not domain.start_states:
        raise ValueError(
            f"{cfg.env_id} has no start states S0: the accuracy experiment resets to each of them"
        )
    if needs_policy and not isinstance(probe.action_space, gym.spaces.Discrete):
        raise TypeError(
            f"the accuracy experiment trains a DQN option policy, which needs a Discrete action "
            f"space; {cfg.env_id} has {probe.action_space}. {CONTINUOUS_HINT}"
        )
