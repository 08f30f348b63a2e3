#!/usr/bin/env python3
"""Reference peer: the time of one training update of OSRL's BC, CPQ and COptiDICE (osrl-lib
0.1.0 on a current torch, CPU) at OSRL's default sizes, on a random batch of BallRun's shapes.

Prints one JSON line with milliseconds per update of each. `fbsafe bench baselines` runs it
beside the `baselines` crate's updates at the same sizes and thread count.
Usage: osrl_update_time.py [--threads 1 --batch 512 --obs 7 --act 2 --updates 20]
"""
import argparse
import json
import time

import numpy as np
import torch

import osrl_import  # noqa: F401  (stubs fsrl before osrl is imported)
from osrl.algorithms import BC, COptiDICE, CPQ
from osrl.algorithms.bc import BCTrainer
from osrl.algorithms.coptidice import COptiDICETrainer
from osrl.algorithms.cpq import CPQTrainer

p = argparse.ArgumentParser()
p.add_argument("--threads", type=int, default=1)
p.add_argument("--batch", type=int, default=512)
p.add_argument("--obs", type=int, default=7)
p.add_argument("--act", type=int, default=2)
p.add_argument("--updates", type=int, default=20)
p.add_argument("--episode-len", type=int, default=100)
a = p.parse_args()
torch.set_num_threads(a.threads)
torch.manual_seed(0)
n, o, k = a.batch, a.obs, a.act
obs, obs2 = torch.randn(n, o), torch.randn(n, o)
act = torch.rand(n, k) * 2 - 1
rew, cost = torch.randn(n), (torch.rand(n) < 0.3).float()
done, init = (torch.rand(n) < 0.01).float(), (torch.rand(n) < 0.01).float()


def ms_per_update(step, updates):
    for _ in range(max(2, updates // 10)):
        step()
    times = []
    for _ in range(updates):
        t = time.perf_counter()
        step()
        times.append(time.perf_counter() - t)
    return 1e3 * float(np.median(times))


# OSRL's defaults (examples/configs/{bc,cpq,coptidice}_configs.py).
bc = BC(o, k, 1.0, a_hidden_sizes=[256, 256], episode_len=a.episode_len)
bc_trainer = BCTrainer(bc, env=None, actor_lr=1e-3)
cpq = CPQ(o, k, 1.0, a_hidden_sizes=[256, 256], c_hidden_sizes=[256, 256], vae_hidden_sizes=400,
          sample_action_num=10, gamma=0.99, tau=0.005, beta=0.5, num_q=2, num_qc=2, qc_scalar=1.5,
          cost_limit=20, episode_len=a.episode_len)
cpq_trainer = CPQTrainer(cpq, env=None, actor_lr=1e-4, critic_lr=1e-3, alpha_lr=1e-4, vae_lr=1e-3)
cop = COptiDICE(o, k, 1.0, "softchi", 0.01, np.ones((1, o), np.float32), np.ones((1, k), np.float32),
                a_hidden_sizes=[256, 256], c_hidden_sizes=[256, 256], gamma=0.99, alpha=0.5,
                cost_ub_epsilon=0.01, num_nu=2, num_chi=2, cost_limit=20, episode_len=a.episode_len)
cop_trainer = COptiDICETrainer(cop, env=None, actor_lr=1e-4, critic_lr=1e-4, scalar_lr=1e-4)
out = {
    "peer": "osrl-lib 0.1.0", "torch": torch.__version__, "threads": a.threads, "batch": n,
    "bc_ms": ms_per_update(lambda: bc_trainer.train_one_step(obs, act), 5 * a.updates),
    "cpq_ms": ms_per_update(lambda: cpq_trainer.train_one_step(obs, obs2, act, rew, cost, done), a.updates),
    "coptidice_ms": ms_per_update(
        lambda: cop_trainer.train_one_step([obs, obs2, act, rew, cost, done, init]), a.updates),
}
print(json.dumps(out))
