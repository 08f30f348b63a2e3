"""FSRL's own TRPO-Lagrangian / PPO-Lagrangian (fast-safe-rl 0.1.0, tianshou 0.5.0) trained on a
Gymnasium env with DSRL's settings, printing one JSON line per epoch (mean training-episode
reward and cost, the multiplier, seconds). The peer of `onpolicy` in `fbsafe bench online`.

It runs the loop of FSRL's `OnpolicyTrainer` (collect `episode_per_collect` episodes, update
the multiplier with their mean cost, `policy.update(0, buffer, batch_size, repeat)`, reset the
buffer) with FSRL's own policy, networks, initialisation and collector, as DSRL's
`scripts/train_trpol_expert.py` builds them, at a fixed cost limit.

    python scripts/peers/fsrl_peer.py --env SafetyBallRun-v0 --algo trpo-lag --epochs 10 \
        --cost-limit 10 --seed 0

`--reset-obs fixed` mends FSRL's collector quirk (after an episode ends, `BasicCollector.collect`
resets the env and then overwrites the reset observation with the finished episode's last next
observation, so the next episode's first action is taken on a stale state): the reset
observation is written to `obs_next` too, so the line that copies it over keeps it. The default,
`fsrl`, runs FSRL as published.

needs torch, tianshou 0.5.0, fast-safe-rl 0.1.0, bullet-safety-gym, gymnasium 0.28.1.
"""

import argparse
import json
import sys
import time

import types

try:
    import wandb  # noqa: F401
except ImportError:  # FSRL's logger imports wandb; training here does not use it
    sys.modules["wandb"] = types.ModuleType("wandb")

import bullet_safety_gym  # noqa: F401,E402  (registers the Safety*-v0 ids)
import gymnasium as gym
import numpy as np
import torch
from fsrl.data import BasicCollector
from fsrl.policy import PPOLagrangian, TRPOLagrangian
from fsrl.utils.net.common import ActorCritic
from tianshou.data import ReplayBuffer
from tianshou.utils.net.common import Net
from tianshou.utils.net.continuous import ActorProb, Critic
from torch.distributions import Independent, Normal


class ResetObsCollector(BasicCollector):
    """FSRL's collector with every episode starting from its reset observation."""

    def reset_env(self, gym_reset_kwargs=None):
        super().reset_env(gym_reset_kwargs)
        self.data.obs_next = self.data.obs


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--env", default="SafetyBallRun-v0")
    p.add_argument("--algo", default="trpo-lag", choices=["trpo-lag", "ppo-lag"])
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--steps-per-epoch", type=int, default=10000)
    p.add_argument("--cost-limit", type=float, default=10.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--reset-obs", default="fsrl", choices=["fsrl", "fixed"])
    a = p.parse_args()
    torch.manual_seed(a.seed)
    np.random.seed(a.seed)
    torch.set_num_threads(a.threads)
    env = gym.make(a.env)
    obs_shape, act_shape = env.observation_space.shape, env.action_space.shape
    hidden = (128, 128)
    actor = ActorProb(Net(obs_shape, hidden_sizes=hidden), act_shape, max_action=env.action_space.high[0], unbounded=False)
    critics = [Critic(Net(obs_shape, hidden_sizes=hidden)) for _ in range(2)]
    torch.nn.init.constant_(actor.sigma_param, -0.5)
    ac = ActorCritic(actor, critics)
    for m in ac.modules():
        if isinstance(m, torch.nn.Linear):
            torch.nn.init.orthogonal_(m.weight)
            torch.nn.init.zeros_(m.bias)
    optim = torch.optim.Adam(ac.parameters(), lr=5e-4)

    def dist(*logits):
        return Independent(Normal(*logits), 1)

    common = dict(cost_limit=a.cost_limit, gamma=0.99, deterministic_eval=False, action_scaling=True,
                  action_bound_method="clip", observation_space=env.observation_space,
                  action_space=env.action_space, lagrangian_pid=(0.05, 0.005, 0.1), rescaling=True)
    if a.algo == "trpo-lag":
        policy = TRPOLagrangian(actor, critics, optim, dist, target_kl=0.001, backtrack_coeff=0.8,
                                max_backtracks=10, optim_critic_iters=20, gae_lambda=0.95,
                                advantage_normalization=True, **common)
        episodes, batch = 10, 99999
    else:
        policy = PPOLagrangian(actor, critics, optim, dist, target_kl=0.02, vf_coef=0.25, max_grad_norm=0.5,
                               gae_lambda=0.95, eps_clip=0.2, advantage_normalization=True, **common)
        episodes, batch = 20, 256
    make_collector = ResetObsCollector if a.reset_obs == "fixed" else BasicCollector
    collector = make_collector(policy, env, ReplayBuffer(100000))
    steps = 0
    for epoch in range(1, a.epochs + 1):
        t0 = time.time()
        done, rews, costs, collect_secs = 0, [], [], 0.0
        policy.train()
        while done < a.steps_per_epoch:
            c0 = time.time()
            stats = collector.collect(n_episode=episodes)
            collect_secs += time.time() - c0
            done += int(stats["n/st"])
            rews.append(stats["rew"])
            costs.append(stats["cost"])
            policy.pre_update_fn(stats_train=stats)
            policy.update(0, collector.buffer, batch_size=batch, repeat=4)
            collector.reset_buffer(keep_statistics=True)
        steps += done
        lag = policy.lag_optims[0].get_lag()
        print(json.dumps({"epoch": epoch, "env_steps": steps, "reward": float(np.mean(rews)),
                          "cost": float(np.mean(costs)), "lambda": float(lag), "secs": time.time() - t0,
                          "collect_secs": collect_secs,
                          "action_std": float(actor.sigma_param.exp().mean())}))
        sys.stdout.flush()


if __name__ == "__main__":
    main()
