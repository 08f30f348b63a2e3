"""Golden values of FSRL's TRPO-Lagrangian and PPO-Lagrangian steps (fast-safe-rl 0.1.0,
`fsrl/policy/trpo_lag.py`, `ppo_lag.py`, `lagrangian_base.py`, `utils/optim_util.py`) for the
`onpolicy` crate's tests, computed independently in PyTorch float64.

The policy is tianshou's bounded ActorProb as FSRL builds it: a ReLU MLP, a linear head
squashed by tanh (max_action 1), a state-independent log-std, Independent(Normal). The
Fisher-vector product is PyTorch's double backward of KL(old || new) (FSRL's `_MVP`), not the
forward-mode product the crate uses, so the two are independent computations of one quantity.

    python scripts/peers/onpolicy_golden.py onpolicy/tests/fixtures/onpolicy_golden.json

needs torch and numpy only.
"""

import json
import sys

import numpy as np
import torch
from torch.distributions import Independent, Normal, kl_divergence

torch.set_default_dtype(torch.float64)
OBS, ACT, HIDDEN, N = 3, 2, [8, 8], 12
rng = np.random.default_rng(7)


def f32(shape, scale=1.0):
    """Values representable in f32, so both sides start from the same numbers."""
    return torch.tensor((rng.standard_normal(shape) * scale).astype(np.float32).astype(np.float64))


def mlp(sizes, out_tanh):
    layers = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [torch.nn.Linear(a, b), torch.nn.ReLU()]
    layers = layers[:-1]
    if out_tanh:
        layers.append(torch.nn.Tanh())
    net = torch.nn.Sequential(*layers)
    with torch.no_grad():
        for m in net:
            if isinstance(m, torch.nn.Linear):
                m.weight.copy_(f32(m.weight.shape, 0.5))
                m.bias.copy_(f32(m.bias.shape, 0.1))
    return net


net = mlp([OBS] + HIDDEN + [ACT], True)
log_std = torch.nn.Parameter(f32((ACT,), 0.2) - 0.5)
params = [log_std] + list(net.parameters())
obs = f32((N, OBS))
act = f32((N, ACT))
adv_r = f32((N,))
adv_c = f32((N,))
logp_old = None


def dist():
    return Independent(Normal(net(obs), log_std.exp().expand(N, ACT)), 1)


def flat(ts):
    return torch.cat([t.reshape(-1) for t in ts])


def set_flat(v):
    k = 0
    with torch.no_grad():
        for p in params:
            p.copy_(v[k:k + p.numel()].view_as(p))
            k += p.numel()


with torch.no_grad():
    logp_old = dist().log_prob(act) + f32((N,), 0.05)  # a behaviour policy slightly off
LAMBDA = 0.7
RESCALE = 1.0 / (1.0 + LAMBDA)


def trpo_loss(d):
    ratio = (d.log_prob(act) - logp_old).exp()
    return RESCALE * (-(ratio * adv_r).mean() + (ratio * adv_c).mean() * LAMBDA)


out = {"obs": obs.flatten().tolist(), "act": act.flatten().tolist(), "adv_r": adv_r.tolist(),
       "adv_c": adv_c.tolist(), "logp_old": logp_old.tolist(), "lambda": LAMBDA,
       "params": flat([p.detach() for p in params]).tolist(), "hidden": HIDDEN}

d = dist()
out["mean"] = d.mean.detach().flatten().tolist()
out["log_prob"] = d.log_prob(act).detach().tolist()
loss = trpo_loss(d)
g = flat(torch.autograd.grad(loss, params, retain_graph=True))
out["trpo_loss"] = loss.item()
out["trpo_grad"] = g.tolist()

with torch.no_grad():
    old = dist()
kl = kl_divergence(old, d).mean()
kl_grad = flat(torch.autograd.grad(kl, params, create_graph=True))


def mvp(v):
    return flat(torch.autograd.grad((kl_grad * v).sum(), params, retain_graph=True)) + 0.1 * v


v = f32((g.numel(),))
out["fvp_v"] = v.tolist()
out["fvp"] = mvp(v).detach().tolist()

# FSRL's _conjugate_gradients (tolerance 1e-10) and its step size. FSRL runs 10 steps; here 5:
# with 12 rows for 124 parameters the Fisher matrix is rank-deficient and from the 6th step on
# CG is sensitive to rounding (a 1e-7 relative perturbation of F v moves the 10-step direction
# by 5 %), so an f32 and an f64 run legitimately part ways there. The crate's test uses 5 too.
CG_ITERS = 5
x = torch.zeros_like(g)
r, p = g.clone(), g.clone()
rdotr = r.dot(r)
for _ in range(CG_ITERS):
    z = mvp(p)
    alpha = rdotr / p.dot(z)
    x += alpha * p
    r -= alpha * z
    new = r.dot(r)
    if new < 1e-10:
        break
    p = r + new / rdotr * p
    rdotr = new
direction = -x
step = torch.sqrt(2 * 0.001 / (direction * mvp(direction)).sum())
out["direction"] = direction.detach().tolist()
out["step_size"] = step.item()

# The line search (x0.8, 10 tries) from the same point.
theta = flat([q.detach() for q in params]).clone()
for i in range(10):
    set_flat(theta + step * direction)
    with torch.no_grad():
        nd = dist()
        new_loss = trpo_loss(nd)
        new_kl = kl_divergence(old, nd).mean()
    if new_kl < 0.001 and new_loss < loss:
        break
    if i < 9:
        step = step * 0.8
out["line_search_backtracks"] = i
out["params_after_trpo"] = flat([q.detach() for q in params]).tolist()
set_flat(theta)

# PPO-Lagrangian's minibatch loss with two critics (vf_coef 0.25), advantages normalised over
# the minibatch, ratio clip 0.2; the gradient of every parameter, before the norm clip.
critics = [mlp([OBS] + HIDDEN + [1], False) for _ in range(2)]
ret_r, ret_c = f32((N,)), f32((N,))
ar = (adv_r - adv_r.mean()) / adv_r.std()
ac = (adv_c - adv_c.mean()) / adv_c.std()
for q in params:
    q.grad = None
d = dist()
ratio = (d.log_prob(act) - logp_old).exp()
surr = torch.min(ratio * ar, ratio.clamp(0.8, 1.2) * ar)
actor = RESCALE * (-surr.mean() + LAMBDA * (ratio * ac).mean())
vf = sum(((c(obs).flatten() - t) ** 2).mean() for c, t in zip(critics, [ret_r, ret_c]))
total = actor + 0.25 * vf
total.backward()
out["ret_r"], out["ret_c"] = ret_r.tolist(), ret_c.tolist()
out["critic_params"] = [flat([q.detach() for q in c.parameters()]).tolist() for c in critics]
out["ppo_actor_loss"] = actor.item()
out["ppo_critic_loss"] = vf.item()
out["ppo_policy_grad"] = flat([q.grad for q in params]).tolist()
out["ppo_critic_grads"] = [flat([q.grad for q in c.parameters()]).tolist() for c in critics]
out["ppo_approx_kl"] = (logp_old - d.log_prob(act)).mean().item()

# FSRL's LagrangianOptimizer with DSRL's gains on a cost sequence, limit 10.
pid = (0.05, 0.005, 0.1)
e_old, integral, lam = 0.0, 0.0, 0.0
costs = [30.0, 25.0, 12.0, 8.0, 2.0, 40.0, 0.0]
lams = []
for c in costs:
    e = c - 10.0
    diff = max(0.0, e - e_old)
    integral = max(0.0, integral + e)
    e_old = e
    lam = max(0.0, pid[0] * e + pid[1] * integral + pid[2] * diff)
    lams.append(lam)
out["pid_costs"], out["pid_lambdas"] = costs, lams

with open(sys.argv[1], "w") as fh:
    json.dump(out, fh)
print("wrote", sys.argv[1])
