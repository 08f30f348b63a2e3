"""One native environment as a Gymnasium environment, with Bullet-Safety-Gym's spaces (float64
observations, float32 actions in [-1, 1]) and its cost in `info["cost"]`."""

import gymnasium
import numpy as np

from fbsafe import _native
from fbsafe._native import NativeEnv


def replay(name, first_obs, actions):
    """Open loop: the native `name` (BallRun, BallCircle, CarRun, CarCircle) started from a
    recorded `first_obs` and stepped with the recorded `actions` (one row per step); returns
    (next observations, rewards, costs), to set beside the recording's."""
    first = np.ascontiguousarray(first_obs, dtype=np.float64)
    return _native.replay(name, first, np.ascontiguousarray(actions, dtype=np.float64))


class FbsafeEnv(gymnasium.Env):
    """The native environment `name` (`BallRun`, `CarCircle`, ...; `fbsafe.env_names()`).

    `reset(seed=s)` starts the same episode for the same `s`; `step` returns the reward, the
    0/1 cost in `info["cost"]` and the constraint signals in `info["constraint_signals"]`.
    """

    metadata = {"render_modes": []}

    def __init__(self, name="BallRun", render_mode=None):
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r}: the native environments do not render (use None)")
        self._env = NativeEnv(name)
        self.name = name
        low, high = self._env.observation_bounds
        self.observation_space = gymnasium.spaces.Box(low, high, dtype=np.float64)
        low, high = self._env.action_bounds
        self.action_space = gymnasium.spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self.max_episode_steps = self._env.max_episode_steps
        self.dt = self._env.dt
        self.render_mode = None

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is None and not hasattr(self, "_seeded"):
            # A first reset without a seed draws one from Gymnasium's generator, as envs do.
            seed = int(self.np_random.integers(2**63 - 1))
        self._seeded = True
        return self._env.reset(seed), {}

    def step(self, action):
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        obs, reward, cost, terminated, truncated = self._env.step(action)
        info = {"cost": cost, "constraint_signals": self._env.constraint_signals()}
        return obs, reward, terminated, truncated, info
