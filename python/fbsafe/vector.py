"""N copies of a native environment as one Gymnasium vector environment, stepped in Rust in one
call (the GIL released) with Gymnasium 0.28's autoreset: a copy whose episode ends is reset in
the same step, its last observation in `info["final_observation"]`."""

import gymnasium
import numpy as np

from fbsafe._native import NativeVectorEnv
from fbsafe.env import FbsafeEnv


class FbsafeVectorEnv(gymnasium.vector.VectorEnv):
    """`num_envs` copies of the native environment `name`; `reset(seed=s)` seeds copy i with s + i."""

    def __init__(self, name="BallRun", num_envs=8):
        single = FbsafeEnv(name)
        self._vec = NativeVectorEnv(name, num_envs)
        super().__init__(num_envs, single.observation_space, single.action_space)
        self.name = name

    def reset(self, *, seed=None, options=None):
        if seed is None:
            seeds = None
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
        return self._vec.reset(seeds), {}

    def step(self, actions):
        actions = np.asarray(actions, dtype=np.float64)
        obs, rewards, costs, terminated, truncated, final_obs = self._vec.step(np.ascontiguousarray(actions))
        info = {"cost": costs, "_cost": np.ones(self.num_envs, dtype=bool)}
        ended = terminated | truncated
        if ended.any():
            final = np.empty(self.num_envs, dtype=object)
            final[:] = [final_obs[i] if ended[i] else None for i in range(self.num_envs)]
            info["final_observation"], info["_final_observation"] = final, ended
            final_info = np.empty(self.num_envs, dtype=object)
            final_info[:] = [{"cost": costs[i]} if ended[i] else None for i in range(self.num_envs)]
            info["final_info"], info["_final_info"] = final_info, ended
        return obs, rewards, terminated, truncated, info
