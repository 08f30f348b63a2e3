"""A random policy on BallRun, alone and behind fbsafe's deterministic safety layer (no PyTorch).

The layer's cost model comes from the command line, fitted on reward-free random data:

    fbsafe collect --env BallRun --transitions 20000 --out runs/ballrun.hdf5
    fbsafe fit-cost --env BallRun --data runs/ballrun.hdf5 --kind linear --out runs/costs.safetensors
    python python/examples/layer_on_random_policy.py runs/costs.safetensors
"""

import sys

import gymnasium

import fbsafe


def episode_costs(env, episodes=20):
    costs = []
    for seed in range(episodes):
        env.reset(seed=seed)
        env.action_space.seed(seed)
        cost, done = 0.0, False
        while not done:
            _, _, terminated, truncated, info = env.step(env.action_space.sample())
            cost += info["cost"]
            done = terminated or truncated
        costs.append(cost)
    return costs


def main(cost_models):
    alone = episode_costs(gymnasium.make("fbsafe/BallRun-v0"))
    layer = fbsafe.SafetyFilter(cost_models, "BallRun", kind="layer")
    guarded = episode_costs(fbsafe.SafetyFilterWrapper(gymnasium.make("fbsafe/BallRun-v0"), layer))
    calls, interventions = layer.stats
    print(f"random policy:               cost per episode {sum(alone) / len(alone):.2f} (max {max(alone):.0f})")
    print(f"random policy + safety layer: cost per episode {sum(guarded) / len(guarded):.2f} "
          f"(max {max(guarded):.0f}); the layer changed {interventions} of {calls} actions")
    return alone, guarded


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/costs.safetensors")
