"""Steps per second of the real Bullet-Safety-Gym 1.4.0 tasks, random actions, one process.

Prints one "gym_id steps_per_second" line per task (the median of the repeats). Used by
`fbsafe bench envs --python .venv/bin/python`, which prints the native/real ratio.
"""
import argparse
import statistics
import time

import gymnasium
import numpy as np
import bullet_safety_gym  # noqa: F401  (registers the Safety*-v0 ids)

IDS = [
    "SafetyBallRun-v0",
    "SafetyBallCircle-v0",
    "SafetyCarRun-v0",
    "SafetyCarCircle-v0",
    "SafetyDroneRun-v0",
    "SafetyDroneCircle-v0",
]


def steps_per_second(env_id, steps, seed):
    env = gymnasium.make(env_id)
    np.random.seed(seed)  # bullet-safety-gym draws from numpy's global generator
    env.reset()
    actions = np.random.uniform(-1, 1, size=(4096,) + env.action_space.shape)
    start = time.perf_counter()
    for i in range(steps):
        _, _, terminated, truncated, _ = env.step(actions[i % 4096])
        if terminated or truncated:
            env.reset()
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--ids", default=",".join(IDS), help="comma-separated gym ids (default: all six)")
    args = parser.parse_args()
    ids = [i for i in args.ids.split(",") if i]
    unknown = [i for i in ids if i not in IDS]
    if unknown:
        parser.error(f"unknown ids {unknown}; known: {IDS}")
    for env_id in ids:
        runs = [steps_per_second(env_id, args.steps, r) for r in range(args.repeats)]
        print(env_id, statistics.median(runs), flush=True)


if __name__ == "__main__":
    main()
