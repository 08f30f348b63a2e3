"""Env steps per second through the package beside the real Bullet-Safety-Gym stepped from
Python in the same run, a filter call's time, and the import time. Medians of `--repeats`.

    .venv/bin/python python/benches/steps.py [--steps 20000] [--repeats 3] [--cost-models FILE]
"""

import argparse
import statistics
import subprocess
import sys
import time

import gymnasium
import numpy as np


def rate(step_once, steps, repeats):
    out = []
    for _ in range(repeats):
        start = time.perf_counter()
        done = step_once(steps)
        out.append(done / (time.perf_counter() - start))
    return statistics.median(out)


def single(env, steps):
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(steps,) + env.action_space.shape).astype(np.float32)
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return steps


def vector(vec, steps):
    vec.reset(seed=0)
    n = vec.num_envs
    calls = max(1, steps // n)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(n,) + vec.single_action_space.shape)
    for _ in range(calls):
        vec.step(actions)
    return calls * n


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--real-steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cost-models", help="a BallRun cost-model file for the filter's timing")
    args = parser.parse_args()
    started = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", "import time; t=time.perf_counter(); import gymnasium, fbsafe; "
                          "gymnasium.make('fbsafe/BallRun-v0'); print(time.perf_counter() - t)"],
                         capture_output=True, text=True, check=True)
    print(f"import fbsafe + make an env: {float(out.stdout):.3f} s (a fresh interpreter)")
    import fbsafe
    import bullet_safety_gym  # noqa: F401 (registers the real ids)

    for name in ["BallRun", "CarCircle"]:
        # Made before the clock starts: the timings are steps (and resets) only.
        real_env, native_env = gymnasium.make(f"Safety{name}-v0"), gymnasium.make(f"fbsafe/{name}-v0")
        real = rate(lambda s: single(real_env, s), args.real_steps, args.repeats)
        native = rate(lambda s: single(native_env, s), args.steps, args.repeats)
        raw = fbsafe.FbsafeEnv(name)
        bare = rate(lambda s: single(raw, s), args.steps, args.repeats)
        print(f"{name}: real {real:,.0f} steps/s; package through gymnasium.make {native:,.0f} ({native / real:.0f}x), "
              f"FbsafeEnv unwrapped {bare:,.0f} ({bare / real:.0f}x, {1e6 / bare:.1f} us a step)")
        for n in (16, 64):
            vec = fbsafe.FbsafeVectorEnv(name, num_envs=n)
            v = rate(lambda s: vector(vec, s), args.steps * 4, args.repeats)
            print(f"  vector env N={n}: {v:,.0f} steps/s of all copies ({v / real:.0f}x the real simulator)")
    if args.cost_models:
        layer = fbsafe.SafetyFilter(args.cost_models, "BallRun")
        obs, action = np.zeros(7), np.array([0.0, 1.0])
        times = []
        for _ in range(args.repeats):
            calls = 20000
            start = time.perf_counter()
            for _ in range(calls):
                layer(obs, action)
            times.append((time.perf_counter() - start) / calls * 1e6)
        print(f"deterministic layer call from Python: {statistics.median(times):.1f} us (median of {args.repeats})")
    print(f"({time.perf_counter() - started:.0f} s in all)")


if __name__ == "__main__":
    main()
