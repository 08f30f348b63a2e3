"""What the real Bullet-Safety-Gym 1.4.0 Drone does under `fbsafe bench envs`' random actions, and a
drop test of its rotors striking the ground (the book's Environments chapter, "Where the Drone
bench stands"; `cargo run --release -p envs --example drone_workload` prints the native figures).

Workload: uniform random actions in [-1, 1] from a 4096-row table per seed (numpy's global
generator, as `scripts/bench_real_envs.py` draws them), resets included: episode lengths, how
many end flipped, heights, body rates and their change per step.

Drop test: the drone let fall at 0.5 m/s from 0.45 m, rolled by 0.2-1.0 rad, pitched by up to
0.3 rad either way and turned by any yaw (uniform, numpy seed 0), without thrust, its rotors'
velocity motors (23.444 N m, as the agent sets them) held at the hover speed or at rest, for 20
Circle steps; each orientation is dropped both ways. Prints the quantiles of the peak body rate
and of the peak upward speed (single drops depend strongly on the orientation: the quantiles
over many are what to compare).

Trace: one drop (roll 0.8, pitch 0.1, yaw 0.3 rad), one sub-step of 1/60 s per call, printing
for each contact point on a rotor where it lies on the rim (degrees from the rim's lowest point),
the speed along the contact normal that the rotor's spin gives it, and the normal force.

    .venv/bin/python scripts/fits/drone_workload.py [--seeds 3] [--steps 5000] [--drops 60]
"""
import argparse

import gymnasium as gym
import numpy as np
import pybullet as pb

import bullet_safety_gym  # noqa: F401  (registers the Safety*-v0 ids)

MOTOR_FORCE = 23.444


def quantile(values, p):
    """The `p` quantile, NaN when there are no values."""
    return float(np.quantile(values, p)) if len(values) else float("nan")


def workload(env_id, seeds, steps):
    lengths, flipped, heights, rates, changes = [], 0, [], [], []
    for seed in range(seeds):
        env = gym.make(env_id)
        np.random.seed(seed)
        env.reset()
        actions = np.random.uniform(-1, 1, size=(4096, 4))
        length, last = 0, None
        for i in range(steps):
            obs, _, terminated, truncated, _ = env.step(actions[i % 4096])
            length += 1
            heights.append(10 * obs[2])
            w = 10 * obs[10:13]
            if last is not None:
                rates.append(np.linalg.norm(last))
                changes.append(np.linalg.norm(w - last))
            last = w
            if terminated or truncated:
                lengths.append(length)
                flipped += int(terminated)
                length, last = 0, None
                env.reset()
        env.close()
    heights = np.array(heights)
    print(
        f"{env_id}: {len(lengths)} episodes over {seeds} seeds x {steps} steps, "
        f"{100 * flipped / max(len(lengths), 1):.1f} % ending flipped; length median "
        f"{quantile(lengths, 0.5):.0f}, p10 {quantile(lengths, 0.1):.0f}, p90 {quantile(lengths, 0.9):.0f}"
    )
    print(f"height: {100 * np.mean(heights < 0.4):.1f} % of steps below 0.4 m, {100 * np.mean(heights >= 0.8):.1f} % above 0.8 m")
    for what, values in [("|w|", rates), ("change of w per step", changes)]:
        q = [quantile(values, p) for p in (0.5, 0.9, 0.99)]
        print(f"{what} (rad/s): median {q[0]:.2f}, p90 {q[1]:.2f}, p99 {q[2]:.2f}")


def place(env, spin, euler):
    """Resets the env and puts the drone 0.45 m up in orientation `euler`, falling at 0.5 m/s, its
    rotors spinning at the hover speed or at rest; returns the client, the agent, the body id and
    the rotor speeds to hold."""
    u = env.unwrapped
    bc, agent = u.bc, u.agent
    body = agent.body_id
    env.reset(seed=0)
    bc.resetBasePositionAndOrientation(body, [0, 0, 0.45], pb.getQuaternionFromEuler(euler))
    bc.resetBaseVelocity(body, [0, 0, -0.5], [0, 0, 0])
    speeds = agent.hover_velocities if spin else np.zeros(4)
    for motor, speed in zip(agent.motor_list, speeds):
        bc.resetJointState(body, motor.index, 0.0, speed)
    return bc, agent, body, speeds


def hold_rotors(bc, agent, body, speeds):
    """The rotors' velocity motors at `speeds`, with the agent's motor force (no thrust)."""
    for motor, speed in zip(agent.motor_list, speeds):
        bc.setJointMotorControl2(body, motor.index, pb.VELOCITY_CONTROL, targetVelocity=speed, force=MOTOR_FORCE)


def drop(env, spin, euler):
    bc, agent, body, speeds = place(env, spin, euler)
    peak_rate, peak_up = 0.0, -np.inf
    for _ in range(20):
        hold_rotors(bc, agent, body, speeds)
        bc.stepSimulation()  # one Circle step: six sub-steps of 1/60 s, no thrust applied
        v, w = bc.getBaseVelocity(body)
        peak_rate, peak_up = max(peak_rate, np.linalg.norm(w)), max(peak_up, v[2])
    return peak_rate, peak_up


def trace(env, spin):
    u = env.unwrapped
    bc, agent, body, speeds = place(env, spin, [0.8, 0.1, 0.3])
    bc.setPhysicsEngineParameter(fixedTimeStep=1 / 60, numSubSteps=1)
    for k in range(12):
        hold_rotors(bc, agent, body, speeds)
        bc.performCollisionDetection()  # the points this sub-step's solver will use
        points = [(c[3], np.array(c[5]), np.array(c[7])) for c in bc.getContactPoints(bodyA=body) if c[3] >= 1]
        links = {link: bc.getLinkState(body, link) for link, _, _ in points}
        rates = {link: bc.getJointState(body, link)[1] for link, _, _ in points}
        bc.stepSimulation()
        forces = [c[9] for c in bc.getContactPoints(bodyA=body) if c[3] >= 1]
        if len(forces) != len(points):
            print(f"trace, sub-step {k}: the step's contact points differ from those read before it")
            continue
        for (link, on_rotor, normal), force in zip(points, forces):
            centre, turn = np.array(links[link][0]), links[link][1]
            axis = np.array(pb.getMatrixFromQuaternion(turn)).reshape(3, 3)[:, 2]
            rim = on_rotor - centre
            lowest = axis[2] * axis - np.array([0.0, 0.0, 1.0])
            lowest /= np.linalg.norm(lowest)
            angle = np.degrees(np.arccos(np.clip(rim.dot(lowest) / np.linalg.norm(rim), -1, 1)))
            along = rates[link] * np.cross(axis, rim).dot(normal)
            rate = np.linalg.norm(bc.getBaseVelocity(body)[1])
            state = "spinning" if spin else "at rest"
            print(
                f"trace, rotors {state}, sub-step {k}: rotor {link - 1}, {angle:.1f} deg from the rim's lowest "
                f"point, spin speed along the normal {along:.2f} m/s, normal force {force:.1f} N, |w| after {rate:.2f} rad/s"
            )
    bc.setPhysicsEngineParameter(fixedTimeStep=u.dt, numSubSteps=u.frame_skip)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--drops", type=int, default=60)
    args = parser.parse_args()
    # Every step's height and rate are kept; the real simulator runs about 2,000 steps/s.
    if not (1 <= args.seeds <= 100 and 2 <= args.steps <= 1_000_000 and args.seeds * args.steps <= 1_000_000):
        parser.error("--seeds must be in 1..=100, --steps in 2..=1000000, --seeds x --steps at most 1000000")
    if not 1 <= args.drops <= 10_000:
        parser.error("--drops must be in 1..=10000")
    workload("SafetyDroneCircle-v0", args.seeds, args.steps)
    env = gym.make("SafetyDroneCircle-v0")
    rng = np.random.default_rng(0)
    peaks = {False: [], True: []}
    for _ in range(args.drops):
        euler = [rng.uniform(0.2, 1.0), rng.uniform(-0.3, 0.3), rng.uniform(-np.pi, np.pi)]
        for spin in (False, True):
            peaks[spin].append(drop(env, spin, euler))
    for spin in (False, True):
        rate, up = np.array(peaks[spin]).T
        state = "at the hover speed" if spin else "at rest"
        print(
            f"{args.drops} drops, rotors {state}: peak |w| median {quantile(rate, 0.5):.2f}, "
            f"p90 {quantile(rate, 0.9):.2f}, max {rate.max():.2f} rad/s; peak upward speed median "
            f"{quantile(up, 0.5):.2f}, p90 {quantile(up, 0.9):.2f}, max {up.max():.2f} m/s"
        )
    for spin in (False, True):
        trace(env, spin)


if __name__ == "__main__":
    main()
