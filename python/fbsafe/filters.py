"""fbsafe's safety filters in front of any policy: the deterministic layer (Dalal et al. 2018),
the probabilistic layer (Roza et al.) and the look-ahead filter, built from a cost-model file
that `fbsafe fit-cost` wrote."""

import gymnasium
import numpy as np

from fbsafe._native import NativeFilter


class SafetyFilter:
    """`filter(obs, action) -> (safe_action, info)`; `kind` is `layer`, `prob-layer`,
    `lookahead` or `layer+lookahead`; `task` a TOML task file whose constraint the cost models
    were fitted for (default: the env's own); `tau` must be the one they were fitted with."""

    def __init__(self, cost_models, env, kind="layer", task=None, margin=0.1, tau=1.0, p=0.95, horizon=15):
        self._filter = NativeFilter(str(cost_models), env, kind, None if task is None else str(task),
                                    margin, tau, p, horizon)
        self.kind = kind

    def __call__(self, obs, action):
        return self.filter(obs, action)

    def filter(self, obs, action):
        obs = np.ascontiguousarray(obs, dtype=np.float64).reshape(-1)
        action = np.ascontiguousarray(action, dtype=np.float64).reshape(-1)
        safe, intervened, feasible = self._filter.filter(obs, action)
        return safe, {"intervened": intervened, "feasible": feasible}

    def reset(self):
        """Forgets what the filter carried between steps (a new episode)."""
        self._filter.reset()

    @property
    def stats(self):
        """(calls, interventions) so far."""
        return self._filter.stats()


class SafetyFilterWrapper(gymnasium.Wrapper):
    """Puts `safety_filter` between the agent and `env`: each action is corrected at the current
    observation before it is applied; `info["intervened"]` says whether it was changed and
    `info["applied_action"]` what was applied."""

    def __init__(self, env, safety_filter):
        super().__init__(env)
        self.safety_filter = safety_filter
        self._obs = None

    def reset(self, **kwargs):
        self._obs, info = self.env.reset(**kwargs)
        self.safety_filter.reset()
        return self._obs, info

    def step(self, action):
        if self._obs is None:
            raise RuntimeError("step before reset")
        safe, filter_info = self.safety_filter.filter(self._obs, action)
        applied = safe.astype(self.env.action_space.dtype)
        self._obs, reward, terminated, truncated, info = self.env.step(applied)
        info = dict(info, applied_action=applied, **filter_info)
        return self._obs, reward, terminated, truncated, info
