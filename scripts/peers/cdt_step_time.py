#!/usr/bin/env python3
"""Reference peer: the time of one training step of OSRL's CDT (osrl-lib 0.1.0,
`CDTTrainer.train_one_step` on a current torch, CPU, float32) at OSRL's default size
(embedding 128, 3 layers, 8 heads, context 10, dropout 0.1, stochastic head) on a random batch
of BallRun's shapes.

Prints one JSON line with milliseconds per step. `fbsafe bench cdt` runs it beside ours.
Usage: cdt_step_time.py [--threads 1 --batch 2048 --obs 7 --act 2 --updates 5]
"""
import argparse
import json
import time

import numpy as np
import torch

import osrl_import  # noqa: F401  (stubs fsrl before osrl is imported)
from osrl.algorithms.cdt import CDT, CDTTrainer

p = argparse.ArgumentParser()
p.add_argument("--threads", type=int, default=1)
p.add_argument("--batch", type=int, default=2048)
p.add_argument("--obs", type=int, default=7)
p.add_argument("--act", type=int, default=2)
p.add_argument("--updates", type=int, default=5)
p.add_argument("--episode-len", type=int, default=100)
a = p.parse_args()
torch.set_num_threads(a.threads)
torch.manual_seed(0)
n, o, k, K = a.batch, a.obs, a.act, 10
model = CDT(o, k, 1.0, seq_len=K, episode_len=a.episode_len, embedding_dim=128, num_layers=3,
            num_heads=8, attention_dropout=0.1, residual_dropout=0.1, embedding_dropout=0.1,
            time_emb=True, use_rew=True, use_cost=True, cost_transform=True, action_head_layers=1,
            stochastic=True, init_temperature=0.1, target_entropy=-k)
trainer = CDTTrainer(model, None, learning_rate=1e-4, weight_decay=1e-4, clip_grad=0.25,
                     lr_warmup_steps=500, reward_scale=0.1, cost_scale=1.0, loss_cost_weight=0.02)
states, actions = torch.randn(n, K, o), torch.rand(n, K, k) * 2 - 1
returns, costs_return = torch.rand(n, K) * 100, torch.rand(n, K) * 40
time_steps = torch.randint(0, a.episode_len, (n, 1)) + torch.arange(K)
mask = torch.ones(n, K)
costs = (torch.rand(n, K) < 0.2).float()
episode_cost = costs_return[:, 0]


def step():
    trainer.train_one_step(states, actions, returns, costs_return, time_steps, mask, episode_cost, costs)


for _ in range(2):
    step()
times = []
for _ in range(a.updates):
    t = time.perf_counter()
    step()
    times.append(time.perf_counter() - t)
print(json.dumps({"peer": "osrl-lib 0.1.0", "torch": torch.__version__, "threads": a.threads,
                  "batch": n, "cdt_ms": 1e3 * float(np.median(times))}))
