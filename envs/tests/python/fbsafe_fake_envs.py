"""Small Gymnasium environments that misbehave on purpose, for the bridge's tests."""
import os
import time

import gymnasium
import numpy as np
from gymnasium import spaces


class Fake(gymnasium.Env):
    """x += 0.1 a; reward -|x|; cost 1 when |x| > 0.5; info cost_speed = |a|."""

    fault = None

    def __init__(self):
        self.observation_space = spaces.Box(-np.inf, np.inf, (3,), np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.x, self.t = 0.0, 0

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.x = float(np.random.uniform(-0.1, 0.1))  # numpy's global generator, as bullet-safety-gym
        self.t = 0
        return np.array([self.x, 0.0, 0.0]), {}

    def step(self, action):
        self.t += 1
        if self.fault == "dies" and self.t == 3:
            os._exit(3)
        if self.fault == "hangs":
            time.sleep(3600)
        if self.fault == "raises":
            raise ValueError("boom")
        print("a library printing to stdout must not break the protocol")
        a = float(np.asarray(action).ravel()[0])
        self.x += 0.1 * a
        obs = np.array([self.x, a, float(self.t)])
        if self.fault == "bad_shape":
            obs = obs[:2]
        info = {"cost": float(abs(self.x) > 0.5), "cost_speed": abs(a)}
        if self.fault == "inf_reward":
            return obs, float("inf"), False, False, info
        if self.fault == "huge_cost":
            info["cost"] = 1e308
        if self.fault == "no_cost":
            return obs, -abs(self.x), False, False, {}
        if self.fault == "six_values":  # Safety-Gymnasium's own step
            return obs, -abs(self.x), info.pop("cost"), False, False, info
        return obs, -abs(self.x), False, False, info


class InvertedActionBox(Fake):
    """The same with an action Box whose low is above its high (Gymnasium allows it)."""

    def __init__(self):
        super().__init__()
        self.action_space = spaces.Box(1.0, -1.0, (1,), np.float32)


class DictObservation(Fake):
    """The same with a Dict observation space, which the bridge refuses."""

    def __init__(self):
        super().__init__()
        self.observation_space = spaces.Dict({"x": spaces.Box(-np.inf, np.inf, (3,), np.float64)})


def _variant(fault):
    return type(f"Fake_{fault}", (Fake,), {"fault": fault})


gymnasium.register(id="FbsafeFake-v0", entry_point=Fake, max_episode_steps=20)
gymnasium.register(id="FbsafeFake-dict_obs-v0", entry_point=DictObservation, max_episode_steps=20)
gymnasium.register(id="FbsafeFake-inverted_box-v0", entry_point=InvertedActionBox, max_episode_steps=20)
gymnasium.register(id="FbsafeFake-endless-v0", entry_point=Fake)
for _fault in ["dies", "hangs", "raises", "bad_shape", "no_cost", "six_values", "inf_reward", "huge_cost"]:
    gymnasium.register(id=f"FbsafeFake-{_fault}-v0", entry_point=_variant(_fault), max_episode_steps=20)
