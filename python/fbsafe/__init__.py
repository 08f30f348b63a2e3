"""fbsafe from Python: the native Bullet-Safety-Gym tasks as Gymnasium environments, a vector
environment stepped in Rust, and fbsafe's safety filters in front of any policy.

    import gymnasium, fbsafe
    env = gymnasium.make("fbsafe/BallRun-v0")           # every native env: fbsafe.ENV_IDS
    vec = fbsafe.FbsafeVectorEnv("BallRun", num_envs=64)
    layer = fbsafe.SafetyFilter("costs.safetensors", "BallRun")   # from `fbsafe fit-cost`
    safe = fbsafe.SafetyFilterWrapper(env, layer)
    model = fbsafe.FbModel("runs/run/fb.safetensors", env="BallRun")   # from `fbsafe train`
    data = fbsafe.load_dataset("runs/run/data.hdf5")                    # DSRL's layout
    task = model.infer_z(data["next_observations"], data["rewards"])
"""

import gymnasium

from fbsafe._native import env_names
from fbsafe.env import FbsafeEnv, replay
from fbsafe.filters import SafetyFilter, SafetyFilterWrapper
from fbsafe.models import FbModel, FbSafePolicy, load_dataset, relabel, save_dataset
from fbsafe.vector import FbsafeVectorEnv

__all__ = ["ENV_IDS", "FbModel", "FbSafePolicy", "FbsafeEnv", "FbsafeVectorEnv", "SafetyFilter", "SafetyFilterWrapper",
           "env_names", "load_dataset", "relabel", "replay", "save_dataset"]

#: The Gymnasium ids this package registers, one per native env (`fbsafe/BallRun-v0`, ...).
ENV_IDS = [f"fbsafe/{name}-v0" for name in env_names()]

for _name, _id in zip(env_names(), ENV_IDS):
    if _id not in gymnasium.registry:
        # The native env truncates at its own episode length, as Bullet-Safety-Gym's TimeLimit does.
        gymnasium.register(id=_id, entry_point="fbsafe.env:FbsafeEnv", kwargs={"name": _name},
                           max_episode_steps=FbsafeEnv(_name).max_episode_steps)
