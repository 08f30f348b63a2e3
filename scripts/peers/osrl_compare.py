#!/usr/bin/env python3
"""Ours beside OSRL's, per method and threshold, per training seed: reads the episodes.json of
`fbsafe baselines` runs and the JSON lines of `osrl_peer.py`, prints a Markdown table of DSRL
normalised reward / cost per training seed (ours: the mean over that seed's episodes; OSRL's: its
20 evaluation episodes), each side's mean, whether our mean lies within the range of OSRL's seeds,
and whether the two sides' seed ranges overlap (in nR and in nC).

    python scripts/peers/osrl_compare.py --ours runs/a/episodes.json runs/b/episodes.json \
        --osrl osrl.jsonl --task BallRun

Standard library only.
"""

import argparse
import collections
import json
import statistics

# DSRL's reference returns (dsrl/infos.py), by task.
RANGE = {
    "BallRun": (26.339754104614258, 1327.445556640625),
    "BallCircle": (0.38312244415283203, 881.46337890625),
    "CarRun": (204.28726196289062, 574.6533203125),
    "CarCircle": (3.484419822692871, 534.3060913085938),
}

p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
p.add_argument("--ours", nargs="+", required=True, help="episodes.json files of fbsafe baselines")
p.add_argument("--osrl", required=True, help="JSON lines of osrl_peer.py")
p.add_argument("--task", default="BallRun", choices=sorted(RANGE))
a = p.parse_args()
lo, hi = RANGE[a.task]

ours = collections.defaultdict(dict)  # (method, kappa) -> train seed -> (nR, nC)
for path in a.ours:
    groups = collections.defaultdict(list)
    for e in json.load(open(path)):
        groups[(e["method"], e["kappa"], e["train_seed"])].append(e)
    for (method, kappa, seed), eps in groups.items():
        ret = statistics.mean(e["return"] for e in eps)
        cost = statistics.mean(e["cost"] for e in eps)
        ours[(method, kappa)][seed] = ((ret - lo) / (hi - lo), cost / kappa)
theirs = collections.defaultdict(dict)
for line in open(a.osrl):
    if line.strip():
        r = json.loads(line)
        theirs[(r["algo"], r["kappa"])][r["seed"]] = (r["normalized_return"], r["normalized_cost"])


def cells(seeds):
    return ", ".join(f"{r:.3f} / {c:.2f}" for _, (r, c) in sorted(seeds.items()))


def mean(seeds, i):
    return statistics.mean(v[i] for v in seeds.values())


print("| method | kappa | ours nR / nC per training seed | OSRL nR / nC per seed | ours mean | OSRL mean | ours within OSRL's seed range | seed ranges overlap (nR; nC) |")
print("|---|---|---|---|---|---|---|---|")
for key in sorted(set(ours) & set(theirs)):
    o, t = ours[key], theirs[key]
    def span(side, i):
        return min(v[i] for v in side.values()), max(v[i] for v in side.values())

    overlap = ["yes" if span(o, i)[0] <= span(t, i)[1] and span(t, i)[0] <= span(o, i)[1] else "no" for i in (0, 1)]
    inside = all(min(v[i] for v in t.values()) <= mean(o, i) <= max(v[i] for v in t.values()) for i in (0, 1))
    print(
        f"| {key[0]} | {key[1]:g} | {cells(o)} | {cells(t)} | {mean(o, 0):.3f} / {mean(o, 1):.2f} | "
        f"{mean(t, 0):.3f} / {mean(t, 1):.2f} | {'yes' if inside else 'no'}"
        + (" (one OSRL seed)" if len(t) == 1 else "")
        + f" | {overlap[0]}; {overlap[1]} |"
    )
