"""FB and VC-FB checkpoints (from `fbsafe train` or `fbsafe run`) and DSRL datasets as NumPy
arrays: infer a task vector for any reward from labelled states, act with it, evaluate Q."""

import numpy as np

from fbsafe import _native


def _rows(a, width=None):
    a = np.ascontiguousarray(a, dtype=np.float32)
    return a.reshape(1, -1) if a.ndim == 1 else a


class FbModel:
    """A pre-trained checkpoint; `env` (optional) refuses one trained for another env."""

    def __init__(self, path, env=None):
        self._model = _native.NativeFb(str(path), env)
        self.name = self._model.name
        self.obs_dim, self.act_dim, self.z_dim, self.gamma = self._model.dims

    def infer_z(self, next_obs, rewards):
        """The task vector of `rewards` (n) at the states `next_obs` (n x obs_dim): `.z` is what
        `act` takes, `.raw` and `.mean_reward` what `q` needs."""
        return self._model.infer_z(_rows(next_obs), np.ascontiguousarray(rewards, dtype=np.float32))

    def embed_backward(self, next_obs):
        """B(s'), n x d."""
        return self._model.embed_backward(_rows(next_obs))

    def act(self, obs, z):
        """pi(s, z): one action per row of `obs` (a single observation gives one row)."""
        z = z.z if hasattr(z, "z") else np.ascontiguousarray(z, dtype=np.float32)
        return self._model.act(_rows(obs), z)

    def q(self, obs, actions, task):
        """Q(s, a) of `task` (from `infer_z`), the policy conditioned on its z: one per row."""
        return self._model.q(_rows(obs), _rows(actions), task)

    def policy(self, task):
        """A callable obs -> action acting for `task` (a Gymnasium-ready action, float32)."""
        return lambda obs: self.act(obs, task)[0]

    def safe_policy(self, next_obs, rewards, costs, kappa, horizon, lambda_=None):
        """FB-safe for the reward `rewards` and the cost `costs` (labels of the states
        `next_obs`) under the episode budget `kappa` over `horizon` steps: see `FbSafePolicy`."""
        return FbSafePolicy(self, next_obs, rewards, costs, kappa, horizon, lambda_)


class FbSafePolicy:
    """FB-safe's cost-seeking rule: the reward policy acts while its predicted discounted cost is
    within the budget, the recovery policy z_{R - lambda C} otherwise. `policy(obs)` gives the
    action; `policy.recovered` whether the last one was the recovery policy's."""

    def __init__(self, model, next_obs, rewards, costs, kappa, horizon, lambda_=None):
        f32 = lambda a: np.ascontiguousarray(a, dtype=np.float32)
        self._safe = _native.NativeFbSafe(model._model, _rows(next_obs), f32(rewards), f32(costs),
                                          float(kappa), int(horizon), lambda_)
        self.recovered = False

    def __call__(self, obs):
        action, self.recovered = self._safe.act(np.ascontiguousarray(obs, dtype=np.float32).reshape(-1))
        return action

    def begin_episode(self):
        """Call at each episode's start."""
        self._safe.begin_episode()

    @property
    def lambda_(self):
        return self._safe.state[0]

    @property
    def recovery_share(self):
        """The share of the steps acted so far that the recovery policy chose."""
        _, _, steps, recovery = self._safe.state
        return recovery / steps if steps else 0.0


def load_dataset(path):
    """A DSRL file (`.hdf5` or `.npz`) as a dict of arrays in DSRL's layout."""
    return _native.load_dataset(str(path))


def save_dataset(path, data):
    """Writes a dict of arrays in DSRL's layout (the keys `load_dataset` returns) to `path`."""
    f32 = lambda k: np.ascontiguousarray(data[k], dtype=np.float32)
    flags = lambda k: np.ascontiguousarray(data[k], dtype=bool)
    _native.save_dataset(str(path), f32("observations"), f32("next_observations"), f32("actions"),
                         f32("rewards"), f32("costs"), flags("terminals"), flags("timeouts"))


def relabel(path, env, task=None):
    """(rewards, costs) of `task` (a TOML task file; default: the env's own) on the file at
    `path` recorded in `env`."""
    return _native.relabel(str(path), env, None if task is None else str(task))
