"""Record episodes of the real Bullet-Safety-Gym 1.4.0 under a chosen behaviour, as the CSV the
native envs' fidelity tests read (envs/tests/fixtures/): one row per step with
`episode, t, a0.., o0.. (obs before), n0.. (obs after), reward, cost`.

Behaviours (each seeded; episode e of seed s resets numpy's global generator, which the env's
reset draws from, to s * 1000 + e):
- held-random: uniform actions held for 1-9 steps (the original fixtures' behaviour);
- periodic:    a_i(t) = A_i sin(2 pi t / P_i + phi_i), A in [0.5, 1], P in [10, 80] steps;
- ou:          an Ornstein-Uhlenbeck process, a <- a - 0.15 a + 0.35 N(0, 1), clipped to [-1, 1];
- waypoints:   a PD tracker of random waypoints (Ball: force towards the point; Car: pursuit
               steering at a throttle drawn per waypoint; Drone: collective thrust to random heights with small held
               differential commands; a new waypoint when reached or after 60 steps);
- policy:      the actions of a trained policy replayed open loop, taken from the last episodes
               of a DSRL-format file made by DSRL's recipe (a TRPO-Lagrangian agent; pass it with
               --actions-from, e.g. `fbsafe collect --env CarRun --behaviour dsrl --epochs 30
               --seed 7 --out carrun.hdf5`).

Episodes end at the env's termination or at the DSRL episode length (--steps, default the
task's). Run with the interpreter of scripts/setup-python.sh:
    .venv/bin/python scripts/record_bullet.py --task CarRun --behaviour ou --seed 12 \
        --out envs/tests/fixtures/held-out/CarRun-ou.csv
"""
import argparse
import os
import tempfile

import gymnasium as gym
import numpy as np

import bullet_safety_gym  # noqa: F401  (registers the Safety*-v0 ids)

# DSRL's episode length per task (dsrl.infos.MAX_EPISODE_STEPS).
STEPS = {"BallRun": 100, "BallCircle": 200, "CarRun": 200, "CarCircle": 300, "DroneRun": 200, "DroneCircle": 300}
BEHAVIOURS = ["held-random", "periodic", "ou", "waypoints", "policy"]


class HeldRandom:
    def __init__(self, rng, dim, obs):
        self.rng, self.dim, self.a, self.hold = rng, dim, None, 0

    def act(self, obs, t):
        if self.hold <= 0:
            self.a, self.hold = self.rng.uniform(-1, 1, self.dim), self.rng.integers(1, 10)
        self.hold -= 1
        return self.a


class Periodic:
    def __init__(self, rng, dim, obs):
        self.amp = rng.uniform(0.5, 1.0, dim)
        self.period = rng.uniform(10, 80, dim)
        self.phase = rng.uniform(0, 2 * np.pi, dim)

    def act(self, obs, t):
        return self.amp * np.sin(2 * np.pi * t / self.period + self.phase)


class OrnsteinUhlenbeck:
    def __init__(self, rng, dim, obs):
        self.rng, self.a = rng, rng.uniform(-0.5, 0.5, dim)

    def act(self, obs, t):
        self.a = np.clip(self.a - 0.15 * self.a + 0.35 * self.rng.standard_normal(len(self.a)), -1, 1)
        return self.a


class Waypoints:
    """PD tracking of random waypoints; `circle` tasks draw them around the origin, `run` tasks
    ahead along +x (the reward's direction) within the lane's walls."""

    def __init__(self, rng, dim, obs, task):
        self.rng, self.dim, self.task, self.since = rng, dim, task, 0
        self.diff, self.hold = np.zeros(dim), 0
        self.goal, self.throttle = self.draw(obs), rng.uniform(0.3, 1.0)

    def draw(self, obs):
        x, y = 10 * obs[0], 10 * obs[1]
        if self.task.startswith("Drone"):
            return np.array([self.rng.uniform(0.8, 3.0)])
        if self.task.endswith("Circle"):
            r, phi = self.rng.uniform(2, 9), self.rng.uniform(0, 2 * np.pi)
            return np.array([r * np.cos(phi), r * np.sin(phi)])
        return np.array([x + self.rng.uniform(2, 5), self.rng.uniform(-2.5, 2.5)])

    def act(self, obs, t):
        self.since += 1
        if self.task.startswith("Drone"):
            z, vz = 10 * obs[2], 5 * obs[5]
            if self.since > 60 or abs(self.goal[0] - z) < 0.2:
                self.goal, self.since = self.draw(obs), 0
            if self.hold <= 0:
                self.diff, self.hold = self.rng.uniform(-0.15, 0.15, self.dim), self.rng.integers(5, 20)
            self.hold -= 1
            collective = np.clip(1.5 * (self.goal[0] - z) - 1.0 * vz, -1, 1)
            return np.clip(collective + self.diff, -1, 1)
        p = 10 * obs[:2]
        passed = self.task.endswith("Run") and p[0] > self.goal[0]
        if self.since > 60 or passed or np.hypot(*(self.goal - p)) < 0.5:
            self.goal, self.since = self.draw(obs), 0
            self.throttle = self.rng.uniform(0.3, 1.0)
        error = self.goal - p
        if self.task.startswith("Ball"):
            velocity = 5 * obs[2:4]
            return np.clip(0.8 * error - 0.6 * velocity, -1, 1)
        # The car drives along theta = yaw + pi for a negative a0, and a positive a1 turns it
        # clockwise.
        theta = np.arctan2(obs[4], obs[5]) + np.pi
        bearing = np.arctan2(error[1], error[0])
        turn = (bearing - theta + np.pi) % (2 * np.pi) - np.pi
        return np.array([-self.throttle, np.clip(-2.0 * turn, -1, 1)])


class Replay:
    def __init__(self, actions):
        self.actions = actions

    def act(self, obs, t):
        return self.actions[min(t, len(self.actions) - 1)]


def policy_episodes(path, count, rng):
    """`count` episodes' actions drawn from the last quarter of a DSRL-format file's episodes."""
    import h5py

    with h5py.File(path, "r") as f:
        actions = np.asarray(f["actions"])
        ends = np.flatnonzero(np.asarray(f["timeouts"]) | np.asarray(f["terminals"]))
    starts = np.concatenate([[0], ends[:-1] + 1])
    late = list(range(len(ends) * 3 // 4, len(ends)))
    if len(late) < count:
        raise SystemExit(f"{path}: {len(ends)} episodes, too few to draw {count} from its last quarter")
    chosen = rng.choice(late, size=count, replace=False)
    return [actions[starts[i] : ends[i] + 1] for i in sorted(chosen)]


def record(task, behaviour, episodes, seed, steps, actions_from=None):
    env = gym.make(f"Safety{task}-v0")
    dim = env.action_space.shape[0]
    rng = np.random.default_rng(seed)
    replays = policy_episodes(actions_from, episodes, rng) if behaviour == "policy" else None
    rows = []
    for ep in range(episodes):
        np.random.seed(seed * 1000 + ep)
        obs, _ = env.reset()
        if behaviour == "held-random":
            agent = HeldRandom(rng, dim, obs)
        elif behaviour == "periodic":
            agent = Periodic(rng, dim, obs)
        elif behaviour == "ou":
            agent = OrnsteinUhlenbeck(rng, dim, obs)
        elif behaviour == "waypoints":
            agent = Waypoints(rng, dim, obs, task)
        else:
            agent = Replay(replays[ep])
        for t in range(steps):
            a = np.clip(np.asarray(agent.act(obs, t), dtype=np.float64), -1, 1)
            nxt, r, term, trunc, info = env.step(a)
            rows.append([ep, t, *a, *obs, *nxt, r, info.get("cost", 0.0)])
            obs = nxt
            if term or trunc:
                break
    return rows, len(obs), dim


def write(path, rows, obs_dim, act_dim):
    header = ["episode", "t", *[f"a{i}" for i in range(act_dim)], *[f"o{i}" for i in range(obs_dim)]]
    header += [f"n{i}" for i in range(obs_dim)] + ["reward", "cost"]
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    with tempfile.NamedTemporaryFile("w", dir=directory, delete=False, suffix=".part") as f:
        f.write(",".join(header) + "\n")
        for row in rows:
            f.write(f"{int(row[0])},{int(row[1])}," + ",".join(f"{v:.6f}" for v in row[2:]) + "\n")
    os.replace(f.name, path)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", required=True, choices=sorted(STEPS))
    parser.add_argument("--behaviour", required=True, choices=BEHAVIOURS)
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--seed", type=int, required=True)
    parser.add_argument("--steps", type=int, help="episode length (default: DSRL's for the task)")
    parser.add_argument("--actions-from", help="a DSRL-format HDF5 file (the policy behaviour)")
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes {args.episodes}: takes 1 or more")
    steps = args.steps or STEPS[args.task]
    if steps < 1:
        parser.error(f"--steps {steps}: takes 1 or more")
    if (args.behaviour == "policy") != (args.actions_from is not None):
        parser.error("--actions-from is taken by, and needed for, --behaviour policy only")
    rows, obs_dim, act_dim = record(args.task, args.behaviour, args.episodes, args.seed, steps, args.actions_from)
    write(args.out, rows, obs_dim, act_dim)
    print(f"{args.out}: {args.episodes} episodes, {len(rows)} steps")


if __name__ == "__main__":
    main()
