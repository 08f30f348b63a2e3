"""Golden values of one training step of OSRL's BC, CPQ and COptiDICE (osrl-lib 0.1.0), for the
`baselines` crate's tests.

The step is OSRL's own code (its modules, losses and update order), at tiny sizes, on a fixed
batch. Every random draw it makes (torch.randn_like, Normal.rsample, Normal.sample) is taken, in
order, from a seeded standard-normal stream that is written out, so the Rust side can replay
the same noise. For each optimiser step the script records the loss and the gradient of every
parameter it updates; after the step it records every parameter.

    python scripts/peers/baselines_golden.py baselines/tests/fixtures

needs torch, safetensors, numpy, scipy, pyyaml, tqdm, gymnasium and osrl-lib (installed with
--no-deps: its pins of torch 1.13, wandb and fsrl are not needed here; fsrl.utils is stubbed).
"""

import json
import sys
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_file

import osrl_import  # noqa: E402,F401  (stubs fsrl, which OSRL imports its logger from)
from osrl.algorithms import BC, COptiDICE, CPQ  # noqa: E402
from osrl.algorithms.bc import BCTrainer  # noqa: E402
from osrl.algorithms.coptidice import COptiDICETrainer  # noqa: E402
from osrl.algorithms.cpq import CPQTrainer  # noqa: E402

torch.set_default_dtype(torch.float64)
OBS, ACT, HIDDEN, BATCH = 3, 2, [8, 8], 6


class Noise:
    """The standard-normal draws of one step, in order."""

    def __init__(self, seed):
        self.rng = np.random.default_rng(seed)
        self.draws = []

    def normal(self, shape):
        x = self.rng.standard_normal(size=tuple(shape)).astype(np.float32).astype(np.float64)
        self.draws.append(x.reshape(-1).tolist())
        return torch.tensor(x, dtype=torch.get_default_dtype())


NOISE = None
_Normal = torch.distributions.normal.Normal


def _rsample(self, sample_shape=torch.Size()):
    shape = self._extended_shape(sample_shape)
    return self.loc.expand(shape) + NOISE.normal(shape) * self.scale.expand(shape)


def _sample(self, sample_shape=torch.Size()):
    with torch.no_grad():
        return _rsample(self, sample_shape)


_Normal.rsample = _rsample
_Normal.sample = _sample
torch.randn_like = lambda x, **k: NOISE.normal(x.shape)


def f32(x):
    """Rounded to float32, so that the Rust side (f32) starts from exactly the same numbers."""
    return np.asarray(x, dtype=np.float32).astype(np.float64)


def round_params(model):
    with torch.no_grad():
        for p in model.parameters():
            p.copy_(p.to(torch.float32).to(torch.float64))


def batch(seed):
    rng = np.random.default_rng(seed)
    t = lambda x: torch.tensor(f32(x), dtype=torch.get_default_dtype())  # noqa: E731
    done = np.array([0, 0, 1, 0, 0, 1], dtype=float)
    is_init = np.array([1, 0, 0, 1, 0, 0], dtype=float)
    return {
        "observations": t(rng.uniform(-1, 1, (BATCH, OBS))),
        "next_observations": t(rng.uniform(-1, 1, (BATCH, OBS))),
        "actions": t(rng.uniform(-0.9, 0.9, (BATCH, ACT))),
        "rewards": t(rng.uniform(-1, 2, BATCH)),
        "costs": t(np.array([0, 1, 0, 1, 1, 0], dtype=float)),
        "done": t(done),
        "is_init": t(is_init),
    }


def record_steps(model, optims):
    """Wraps each optimiser so that its step first records the gradients it applies."""
    steps = []
    for attr, params in optims.items():
        opt = getattr(model, attr)
        original = opt.step

        def step(original=original, attr=attr, params=params):
            grads = {n: p.grad.detach().reshape(-1).tolist() for n, p in params()}
            steps.append({"optimiser": attr, "grads": grads})
            return original()

        opt.step = step
    return steps


def state(model, prefixes):
    out = {}
    for prefix in prefixes:
        for n, p in getattr(model, prefix).named_parameters():
            out[f"{prefix}.{n}"] = p.detach().clone().contiguous().to(torch.float32)
    return out


def jsonable(d):
    return {k: v.detach().reshape(-1).tolist() for k, v in d.items()}


def bc_case(out):
    global NOISE
    torch.manual_seed(1)
    NOISE = Noise(11)
    model = BC(OBS, ACT, 1.0, a_hidden_sizes=HIDDEN, episode_len=20)
    round_params(model)
    trainer = BCTrainer(model, env=None, actor_lr=1e-3)
    before = state(model, ["actor"])
    steps = record_steps(model, {"actor_optim": lambda: [(f"actor.{n}", p) for n, p in model.actor.named_parameters()]})
    b = batch(5)
    loss, _ = model.actor_loss(b["observations"], b["actions"])
    after = state(model, ["actor"])
    save_file(before, str(out / "bc_before.safetensors"))
    return {
        "batch": jsonable(b),
        "loss": loss.item(),
        "steps": steps,
        "after": jsonable(after),
        "noise": NOISE.draws,
    }


def cpq_case(out):
    global NOISE
    torch.manual_seed(2)
    NOISE = Noise(22)
    model = CPQ(
        OBS, ACT, 1.0, a_hidden_sizes=HIDDEN, c_hidden_sizes=HIDDEN, vae_hidden_sizes=8,
        sample_action_num=3, gamma=0.99, tau=0.005, beta=0.5, num_q=2, num_qc=2, qc_scalar=1.5,
        cost_limit=10, episode_len=20,
    )
    round_params(model)
    trainer = CPQTrainer(model, env=None, actor_lr=1e-4, critic_lr=1e-3, alpha_lr=1e-4, vae_lr=1e-3)
    # A non-zero multiplier, so the alpha update is visible.
    model.log_alpha = torch.tensor(float(f32(0.3)))
    modules = ["actor", "critic", "cost_critic", "vae", "critic_old", "cost_critic_old", "actor_old"]
    before = state(model, modules)
    named = lambda m: (lambda: [(f"{m}.{n}", p) for n, p in getattr(model, m).named_parameters()])  # noqa: E731
    steps = record_steps(
        model,
        {"vae_optim": named("vae"), "critic_optim": named("critic"),
         "cost_critic_optim": named("cost_critic"), "actor_optim": named("actor")},
    )
    b = batch(6)
    o, o2, a, r, c, d = (b[k] for k in ["observations", "next_observations", "actions", "rewards", "costs", "done"])
    losses = {}
    losses["vae"] = model.vae_loss(o, a)[0].item()
    losses["critic"] = model.critic_loss(o, o2, a, r, d)[0].item()
    losses["cost_critic"] = model.cost_critic_loss(o, o2, a, c, d)[0].item()
    losses["actor"] = model.actor_loss(o)[0].item()
    model.sync_weight()
    save_file(before, str(out / "cpq_before.safetensors"))
    return {
        "batch": jsonable(b),
        "losses": losses,
        "log_alpha_before": float(f32(0.3)),
        "log_alpha_after": model.log_alpha.item(),
        "q_thres": model.q_thres,
        "steps": steps,
        "after": jsonable(state(model, modules)),
        "noise": NOISE.draws,
    }


def coptidice_case(out):
    global NOISE
    torch.manual_seed(3)
    NOISE = Noise(33)
    obs_std = f32([[0.5, 0.7, 0.9]])
    act_std = f32([[0.3, 0.4]])
    model = COptiDICE(
        OBS, ACT, 1.0, "softchi", float(f32(1.0 / 3.0)), obs_std, act_std, a_hidden_sizes=HIDDEN,
        c_hidden_sizes=HIDDEN, gamma=0.99, alpha=0.5, cost_ub_epsilon=0.01, num_nu=2, num_chi=2,
        cost_limit=10, episode_len=20,
    )
    round_params(model)
    trainer = COptiDICETrainer(model, env=None, actor_lr=1e-4, critic_lr=1e-4, scalar_lr=1e-4)
    modules = ["actor", "nu_network", "chi_network"]
    before = state(model, modules)
    named = lambda m: (lambda: [(f"{m}.{n}", p) for n, p in getattr(model, m).named_parameters()])  # noqa: E731
    steps = record_steps(
        model,
        {"chi_optim": named("chi_network"), "tau_optim": lambda: [("tau", model.tau)],
         "nu_optim": named("nu_network"), "lmbda_optim": lambda: [("lmbda", model.lmbda)],
         "actor_optim": named("actor")},
    )
    b = batch(7)
    keys = ["observations", "next_observations", "actions", "rewards", "costs", "done", "is_init"]
    stats = model.update([b[k] for k in keys])
    save_file(before, str(out / "coptidice_before.safetensors"))
    return {
        "batch": jsonable(b),
        "stats": {k: float(v) for k, v in stats.items()},
        "qc_thres": model.qc_thres,
        "tau_after": model.tau.item(),
        "lmbda_after": model.lmbda.item(),
        "steps": steps,
        "after": jsonable(state(model, modules)),
        "noise": NOISE.draws,
    }


def main():
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "baselines/tests/fixtures")
    out.mkdir(parents=True, exist_ok=True)
    golden = {"bc": bc_case(out), "cpq": cpq_case(out), "coptidice": coptidice_case(out)}
    golden["torch"] = torch.__version__
    (out / "baselines_golden.json").write_text(json.dumps(golden))
    print(f"wrote {out}/baselines_golden.json and the *_before.safetensors weights")


if __name__ == "__main__":
    main()
