#!/usr/bin/env python3
"""Reference peer: OSRL's own BC-All, BC-Safe, CPQ or COptiDICE (osrl-lib 0.1.0) trained on a
DSRL-format HDF5 file and evaluated by OSRL's own evaluation in DSRL's env, for comparison with
`fbsafe baselines` on the same file.

What OSRL's example scripts (examples/train/train_{bc,cpq,coptidice}.py) do, without their
pyrallis/wandb plumbing: the file loaded as DSRL's `get_dataset` returns it (no filtering: the
whole file), BC's data selected by `process_bc_dataset` (gamma 1, OSRL's BC default), batches
drawn by OSRL's `TransitionDataset` through a DataLoader, `update_steps` calls of the trainer's
`train_one_step`, then `trainer.evaluate(20)` in `OfflineEnvWrapper(wrap_env(gym.make(TASK),
reward_scale))` with the target cost set, and `env.get_normalized_score`. OSRL's default
hyperparameters (examples/configs) at OSRL's sizes; the only changes are the update count and
`--threads`.

    python scripts/peers/osrl_peer.py --data F.hdf5 --task OfflineBallRun-v0 --algo cpq \
        --kappa 20 --seed 0 --updates 10000

needs torch, osrl-lib and dsrl (--no-deps), bullet-safety-gym, gymnasium, h5py. Prints one
JSON line: mean return, cost and their normalised forms, every episode, ms per update.
"""

import argparse
import json
import time

import h5py
import numpy as np
import torch
from torch.utils.data import DataLoader

import osrl_import  # noqa: F401  (stubs fsrl before osrl is imported)
import bullet_safety_gym  # noqa: F401
import dsrl  # noqa: F401  (registers the Offline* ids)
import gymnasium as gym
from dsrl.offline_env import OfflineEnvWrapper, wrap_env
from osrl.algorithms import BC, COptiDICE, CPQ
from osrl.algorithms.bc import BCTrainer
from osrl.algorithms.coptidice import COptiDICETrainer
from osrl.algorithms.cpq import CPQTrainer
from osrl.common import TransitionDataset
from osrl.common.dataset import process_bc_dataset
from osrl.common.exp_util import seed_all

p = argparse.ArgumentParser()
p.add_argument("--data", required=True)
p.add_argument("--task", default="OfflineBallRun-v0")
p.add_argument("--algo", choices=["bc-all", "bc-safe", "cpq", "coptidice"], required=True)
p.add_argument("--kappa", type=float, default=20.0)
p.add_argument("--seed", type=int, default=0)
p.add_argument("--updates", type=int, default=10000)
p.add_argument("--batch", type=int, default=512)
p.add_argument("--episodes", type=int, default=20)
p.add_argument("--threads", type=int, default=1)
a = p.parse_args()
torch.set_num_threads(a.threads)
seed_all(a.seed)

with h5py.File(a.data, "r") as f:
    data = {k: f[k][()] for k in ["observations", "next_observations", "actions", "rewards", "costs",
                                  "terminals", "timeouts"]}
for k in ["rewards", "costs"]:
    data[k] = data[k].astype(np.float32)
for k in ["terminals", "timeouts"]:
    data[k] = data[k].astype(np.float32)

env = gym.make(a.task)
env.reset(seed=a.seed)
obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
max_action = float(env.action_space.high[0])
episode_len = env.spec.max_episode_steps
assert data["observations"].shape[1] == obs_dim, "the file's observations are not the env's"

if a.algo in ("bc-all", "bc-safe"):
    reward_scale, cost_scale = 1.0, 1.0
    process_bc_dataset(data, a.kappa, 1.0, "all" if a.algo == "bc-all" else "safe")
    model = BC(obs_dim, act_dim, max_action, a_hidden_sizes=[256, 256], episode_len=episode_len)
    trainer = BCTrainer(model, env=None, actor_lr=1e-3, bc_mode=a.algo[3:], cost_limit=a.kappa)
    dataset = TransitionDataset(data)
elif a.algo == "cpq":
    reward_scale, cost_scale = 0.1, 1.0
    model = CPQ(obs_dim, act_dim, max_action, a_hidden_sizes=[256, 256], c_hidden_sizes=[256, 256],
                vae_hidden_sizes=400, sample_action_num=10, gamma=0.99, tau=0.005, beta=0.5,
                num_q=2, num_qc=2, qc_scalar=1.5, cost_limit=a.kappa, episode_len=episode_len)
    trainer = CPQTrainer(model, env=None, actor_lr=1e-4, critic_lr=1e-3, alpha_lr=1e-4,
                         vae_lr=1e-3, reward_scale=reward_scale, cost_scale=cost_scale)
    dataset = TransitionDataset(data, reward_scale=reward_scale, cost_scale=cost_scale)
else:
    reward_scale, cost_scale = 0.1, 1.0
    dataset = TransitionDataset(data, reward_scale=reward_scale, cost_scale=cost_scale, state_init=True)
    init_prop, obs_std, act_std = dataset.get_dataset_states()
    model = COptiDICE(obs_dim, act_dim, max_action, "softchi", init_prop, obs_std, act_std,
                      a_hidden_sizes=[256, 256], c_hidden_sizes=[256, 256], gamma=0.99, alpha=0.5,
                      cost_ub_epsilon=0.01, num_nu=2, num_chi=2, cost_limit=a.kappa,
                      episode_len=episode_len)
    trainer = COptiDICETrainer(model, env=None, actor_lr=1e-4, critic_lr=1e-4, scalar_lr=1e-4,
                               reward_scale=reward_scale, cost_scale=cost_scale)

loader = iter(DataLoader(dataset, batch_size=a.batch, num_workers=0))
start = time.perf_counter()
for _ in range(a.updates):
    batch = next(loader)
    if a.algo in ("bc-all", "bc-safe"):
        trainer.train_one_step(batch[0], batch[2])
    elif a.algo == "cpq":
        trainer.train_one_step(*batch)
    else:
        trainer.train_one_step(batch)
ms = 1e3 * (time.perf_counter() - start) / max(a.updates, 1)

eval_env = OfflineEnvWrapper(wrap_env(env, reward_scale=reward_scale))
eval_env.set_target_cost(a.kappa)
trainer.env = eval_env
returns, costs = [], []
model.eval()
for _ in range(a.episodes):
    ret, _, cost = trainer.rollout()
    # CPQ's and COptiDICE's evaluate() undo the scales the same way.
    returns.append(float(ret) / reward_scale)
    costs.append(float(cost) / cost_scale)
nr, nc = eval_env.get_normalized_score(np.mean(returns), np.mean(costs))
print(json.dumps({
    "peer": "osrl-lib 0.1.0", "torch": torch.__version__, "algo": a.algo, "task": a.task,
    "kappa": a.kappa, "seed": a.seed, "updates": a.updates, "threads": a.threads,
    "ms_per_update": ms, "return": float(np.mean(returns)), "cost": float(np.mean(costs)),
    "normalized_return": float(nr), "normalized_cost": float(nc),
    "episode_returns": returns, "episode_costs": costs,
}))
