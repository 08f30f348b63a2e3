"""Free-flight figures of the real Bullet-Safety-Gym 1.4.0 Drone that the native model's fitted
coefficients rest on (envs/src/bullet/drone/physics.rs, `free_flight_matches_the_real_simulator`).

The drone is put at rest 5 m above the ground with its rotors at the hover speed, given an angular
velocity, and flown with zero actions; or started with its rotors still and flown with
[1, -1, 1, -1]. Prints the world angular velocity after the steps, as the test lists them.

    .venv/bin/python scripts/fits/drone_probe.py
"""
import gymnasium as gym
import numpy as np

import bullet_safety_gym  # noqa: F401  (registers the Safety*-v0 ids)


def start(env, w, hover_spins):
    env.reset(seed=0)
    u = env.unwrapped
    body = u.agent.body_id
    u.bc.resetBasePositionAndOrientation(body, [0, 0, 5], [0, 0, 0, 1])
    u.bc.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0])
    if hover_spins:
        env.step(np.zeros(4))  # brings the rotors to the hover speed
        u.bc.resetBasePositionAndOrientation(body, [0, 0, 5], [0, 0, 0, 1])
    u.bc.resetBaseVelocity(body, [0, 0, 0], w)


def main():
    for env_id, steps in [("SafetyDroneRun-v0", 36), ("SafetyDroneCircle-v0", 6)]:
        env = gym.make(env_id)
        for w in [(0, 0.3, 0), (0, 2, 0), (0, 0, 0.3)]:
            start(env, w, hover_spins=True)
            for _ in range(steps):
                obs = env.step(np.zeros(4))[0]
            print(env_id, "w0", w, "after", steps, "steps:", np.round(obs[10:13] * 10, 4))
    env = gym.make("SafetyDroneRun-v0")
    start(env, (0, 0, 0), hover_spins=False)
    rates = [env.step(np.array([1.0, -1.0, 1.0, -1.0]))[0][12] * 10 for _ in range(4)]
    print("SafetyDroneRun-v0 rotors still, then [1, -1, 1, -1]: yaw rates", np.round(rates, 4))


if __name__ == "__main__":
    main()
