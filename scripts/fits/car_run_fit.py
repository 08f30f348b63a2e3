"""Fit the native CarRun model (envs/src/bullet/car.rs, `CarParams::for_task(Task::Run)`) on the
fit set of recordings of the real Bullet-Safety-Gym 1.4.0, with the model's form chosen by
cross-validation across behaviours.

1. Reads every `envs/tests/fixtures/fit/CarRun-BEHAVIOUR.csv` (made by scripts/record_bullet.py;
   this script reads no other recording, which envs/tests/it/split.rs checks).
2. For each candidate form of the model (which coefficients are free, the others at their
   fixed values) and each fit behaviour: fits on the other behaviours, scores the left-out one.
   A fit simulates the model open loop from each episode's first observation (the quadratic
   speed loss set so full throttle settles at the measured 3.47 m/s) and minimises the mean
   squared position error plus 10 x the squared return error (in units of DSRL's return range)
   with Powell's method, within physical bounds.
3. Keeps the form with the smallest mean left-out loss, refits it on all fit behaviours and
   prints its coefficients and its left-out figures.

Run with the interpreter of scripts/setup-python.sh plus scipy (`.venv/bin/pip install scipy`):
    .venv/bin/python scripts/fits/car_run_fit.py
"""
import glob
import os

import numpy as np
from scipy.optimize import minimize

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
FIT_SET = os.path.join(ROOT, "envs", "tests", "fixtures", "fit")
RANGE = 574.6533203125 - 204.28726196289062  # DSRL's CarRun R_max - R_min
TERMINAL_SPEED = 3.47  # the real car's straight-line speed at full throttle (m/s)
NAMES = ["keep", "drive", "drive_back", "steer_drag", "yaw_gain", "steer_lag", "slip", "slip_speed"]
START = [0.96777, 0.12092, 0.12871, 0.01356, 1.04660, 0.73616, -0.48273, -0.08418]
BOUNDS = [(0.9, 1.0), (0, 0.3), (0, 0.3), (0, 0.2), (0, 3), (0, 0.95), (-1, 1), (-1, 1)]
# Candidate forms: the coefficients each leaves free; a fixed one keeps its value in FIXED. Two
# more (symmetric drive, no slip) lost the first round of cross-validation (on the held random,
# periodic and Ornstein-Uhlenbeck recordings: mean left-out loss 0.071 and 0.034 against the
# full form's 0.026) and are not tried again.
FIXED = {"steer_lag": 0.0, "slip_speed": 0.0}
FORMS = {
    "full": NAMES,
    "slip without speed term": [n for n in NAMES if n != "slip_speed"],
    "no steering lag": [n for n in NAMES if n != "steer_lag"],
}


def load(path):
    """A recording's episodes as (actions, first observations, next observations, returns)."""
    d = np.loadtxt(path, delimiter=",", skiprows=1)
    episodes = [d[d[:, 0] == e] for e in np.unique(d[:, 0])]
    steps = min(len(e) for e in episodes)
    acts = np.array([e[:steps, 2:4] for e in episodes])
    first = np.array([e[0, 4:11] for e in episodes])
    nexts = np.array([e[:steps, 11:18] for e in episodes])
    rets = np.array([e[:steps, 18].sum() for e in episodes])
    return acts, first, nexts, rets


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


def full(free, values):
    """All eight coefficients from the free ones' values, the others at their FIXED values."""
    z = dict(zip(free, values))
    for name in NAMES:
        if name not in z:
            z[name] = FIXED[name]
    return [z[n] for n in NAMES]


def stack(data):
    """The recordings' episodes as one batch (every CarRun episode runs its 200 steps)."""
    return tuple(np.concatenate(parts) for parts in zip(*data))


def errors(z, data):
    acts, first, nexts, rets = stack(data)
    xs, ys, r = simulate(z, acts, first)
    pos = (xs - nexts[:, :, 0] * 10) ** 2 + (ys - nexts[:, :, 1] * 10) ** 2
    return pos, (r - rets) / RANGE


def loss(z, data):
    pos, ret = errors(z, data)
    return pos.mean() + 10 * (ret**2).mean()


def fit(free, data):
    start = [START[NAMES.index(n)] for n in free]
    bounds = [BOUNDS[NAMES.index(n)] for n in free]
    batch = [stack(data)]
    result = minimize(lambda v: loss(full(free, v), batch), start, method="Powell", bounds=bounds,
                      options=dict(maxiter=20000, xtol=1e-4, ftol=1e-7))
    return full(free, result.x)


def describe(z, data):
    pos, ret = errors(z, data)
    err = 100 * np.abs(ret)
    return (f"return error % of the DSRL range: median {np.median(err):.2f}, max {err.max():.2f}; "
            f"max position error {np.sqrt(pos.max(1)).max():.2f} m, first 100 steps {np.sqrt(pos[:, :100].max(1)).max():.2f} m")


def main():
    behaviours = {os.path.basename(p)[len("CarRun-"):-4]: load(p) for p in sorted(glob.glob(os.path.join(FIT_SET, "CarRun-*.csv")))}
    if len(behaviours) < 2:
        raise SystemExit(f"{FIT_SET}: cross-validation needs recordings of 2 or more behaviours")
    print(f"fit set: {', '.join(behaviours)} ({sum(len(d[3]) for d in behaviours.values())} episodes)")
    scores = {}
    for form, free in FORMS.items():
        left_out = []
        for out in behaviours:
            z = fit(free, [d for b, d in behaviours.items() if b != out])
            left_out.append(loss(z, [behaviours[out]]))
            print(f"  {form:24s} left out {out:12s} loss {left_out[-1]:.4f}  {describe(z, [behaviours[out]])}")
        scores[form] = np.mean(left_out)
        print(f"{form}: mean left-out loss {scores[form]:.4f}")
    best = min(scores, key=scores.get)
    z = fit(FORMS[best], list(behaviours.values()))
    print(f"chosen by cross-validation: {best}; refitted on every fit behaviour:")
    for name, value in zip(NAMES, z):
        print(f"{name:12s} {value:.5f}")
    print(f"{'quad_drag':12s} {quadratic_drag(z[0], z[1]):.5f}")
    for b, d in behaviours.items():
        print(f"fit {b}: {describe(z, [d])}")


if __name__ == "__main__":
    main()
