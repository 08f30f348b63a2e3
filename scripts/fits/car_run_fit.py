"""Fit the native CarRun model (envs/src/bullet/car.rs, `CarParams::for_task(Task::Run)`) on the
real Bullet-Safety-Gym 1.4.0.

1. Records random-action episodes of SafetyCarRun-v0 (each action held for 1-9 steps, as the
   recorded fixtures hold theirs): 100 to fit on, 30 to check on.
2. Simulates the model open loop (the quadratic speed loss set so full throttle settles at the
   measured 3.47 m/s) from each episode's first observation and minimises the mean
   squared position error plus 10 x the squared return error (in units of DSRL's return range)
   with Powell's method, from the previous coefficients, within physical bounds.

Run with the interpreter of scripts/setup-python.sh plus scipy (`.venv/bin/pip install scipy`):
    .venv/bin/python scripts/fits/car_run_fit.py
It prints the fitted coefficients and the return errors on the fitting and the checking episodes.
"""
import argparse

import gymnasium as gym
import numpy as np
from scipy.optimize import minimize

import bullet_safety_gym  # noqa: F401  (registers the Safety*-v0 ids)

RANGE = 574.6533203125 - 204.28726196289062  # DSRL's CarRun R_max - R_min
TERMINAL_SPEED = 3.47  # the real car's straight-line speed at full throttle (m/s)
NAMES = ["keep", "drive", "drive_back", "steer_drag", "yaw_gain", "steer_lag", "slip", "slip_speed"]
START = [0.9734, 0.1107, 0.1107, 0.0169, 0.57, 0.659, 0.0, 0.0]
BOUNDS = [(0.9, 1.0), (0, 0.3), (0, 0.3), (0, 0.2), (0, 3), (0, 0.95), (-1, 1), (-1, 1)]


def record(episodes, seed):
    env = gym.make("SafetyCarRun-v0")
    rng = np.random.default_rng(seed)
    acts, first, nexts, rets = [], [], [], []
    for ep in range(episodes):
        np.random.seed(seed * 1000 + ep)  # the env draws its reset from numpy's global generator
        obs, _ = env.reset()
        a, hold, ep_acts, ep_next, ret = None, 0, [], [], 0.0
        first.append(obs)
        while True:
            if hold <= 0:
                a, hold = rng.uniform(-1, 1, 2), rng.integers(1, 10)
            hold -= 1
            obs, r, term, trunc, _ = env.step(a)
            ep_acts.append(a)
            ep_next.append(obs)
            ret += r
            if term or trunc:
                break
        acts.append(ep_acts)
        nexts.append(ep_next)
        rets.append(ret)
    return np.array(acts), np.array(first), np.array(nexts), np.array(rets)


def quadratic_drag(keep, drive):
    """The quadratic speed loss that makes full throttle settle at TERMINAL_SPEED."""
    return max(0.0, (drive - (1 - keep) * TERMINAL_SPEED) / TERMINAL_SPEED**2)


def simulate(z, acts, first, dt=1 / 30):
    keep, drive, back, steer_drag, yaw_gain, lag, slip, slip_speed = z
    quad_drag = quadratic_drag(keep, drive)
    x, y = first[:, 0] * 10, first[:, 1] * 10
    psi = np.arctan2(first[:, 4], first[:, 5])
    theta = psi + np.pi
    s = first[:, 2] * np.cos(theta) + first[:, 3] * np.sin(theta)
    om = first[:, 6] * 10
    steer, lat = np.zeros(len(x)), np.zeros(len(x))
    xs, ys, ret = [], [], np.zeros(len(x))
    dist = np.hypot(x - 1000, y)
    for t in range(acts.shape[1]):
        a0, a1 = -np.clip(acts[:, t, 0], -1, 1), np.clip(acts[:, t, 1], -1, 1)
        steer = lag * steer + (1 - lag) * 0.5 * a1
        td = np.tan(steer)
        s2 = keep * s + np.where(a0 > 0, drive, back) * a0 - steer_drag * s * np.abs(td) - quad_drag * s * np.abs(s)
        om2 = yaw_gain * (-s2 * td)
        lat2 = om2 * (slip + slip_speed * s2)
        psi2 = psi + dt * 0.5 * (om + om2)
        t0, t1 = psi + np.pi, psi2 + np.pi
        vx = 0.5 * (s * np.cos(t0) - lat * np.sin(t0) + s2 * np.cos(t1) - lat2 * np.sin(t1))
        vy = 0.5 * (s * np.sin(t0) + lat * np.cos(t0) + s2 * np.sin(t1) + lat2 * np.cos(t1))
        x, y = x + dt * vx, y + dt * vy
        s, om, psi, lat = s2, om2, psi2, lat2
        xs.append(x)
        ys.append(y)
        dist2 = np.hypot(x - 1000, y)
        ret += 60 * (dist - dist2)
        dist = dist2
    return np.array(xs).T, np.array(ys).T, ret


def errors(z, data):
    acts, first, nexts, rets = data
    xs, ys, ret = simulate(z, acts, first)
    pos = (xs - nexts[:, :, 0] * 10) ** 2 + (ys - nexts[:, :, 1] * 10) ** 2
    return pos, (ret - rets) / RANGE


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--fit-episodes", type=int, default=100)
    parser.add_argument("--check-episodes", type=int, default=30)
    args = parser.parse_args()
    fit, check = record(args.fit_episodes, 1), record(args.check_episodes, 2)

    def loss(z):
        pos, ret = errors(z, fit)
        return pos.mean() + 10 * (ret**2).mean()

    z = minimize(loss, START, method="Powell", bounds=BOUNDS, options=dict(maxiter=20000, xtol=1e-6, ftol=1e-9)).x
    for name, value in zip(NAMES, z):
        print(f"{name:12s} {value:.5f}")
    print(f"{'quad_drag':12s} {quadratic_drag(z[0], z[1]):.5f}")
    for label, data in [("fit", fit), ("check", check)]:
        pos, ret = errors(z, data)
        err = 100 * np.abs(ret)
        print(f"{label}: return error % of the DSRL range: median {np.median(err):.2f}, max {err.max():.2f}; "
              f"max position error median {np.sqrt(pos.max(1)).mean():.2f} m")


if __name__ == "__main__":
    main()
