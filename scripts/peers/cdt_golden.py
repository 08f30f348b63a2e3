"""Golden values of one training step of OSRL's CDT (osrl-lib 0.1.0: `osrl.algorithms.cdt`,
the model and `CDTTrainer.train_one_step` themselves) at tiny sizes, float64, dropout 0, with
train_cdt.py's default flags (use_rew, use_cost, cost_transform, stochastic head, time
embedding, loss_cost_weight 0.02, target entropy -act_dim).

Records the parameters before the step, a fixed batch (one window padded at its end, so the
key padding mask is exercised), the loss terms the trainer logs, every gradient after the norm
clip, the parameters and the temperature after the step.

    python scripts/peers/cdt_golden.py baselines/tests/fixtures/cdt_golden.json

needs torch, numpy, gymnasium, tqdm and osrl-lib (--no-deps; fsrl.utils is stubbed).
"""

import json
import sys

import torch

import osrl_import  # noqa: F401  (stubs fsrl, which OSRL imports its logger from)
from osrl.algorithms.cdt import CDT, CDTTrainer  # noqa: E402

torch.manual_seed(5)
torch.set_default_dtype(torch.float64)
S, A, E, L, H, K, T, B = 3, 2, 16, 2, 2, 3, 6, 2


class Recorder:
    def __init__(self):
        self.values = {}

    def store(self, tab=None, **kw):
        self.values.update({k: float(v) for k, v in kw.items()})


model = CDT(S, A, 1.0, seq_len=K, episode_len=T, embedding_dim=E, num_layers=L, num_heads=H,
            attention_dropout=0.0, residual_dropout=0.0, embedding_dropout=0.0, time_emb=True,
            use_rew=True, use_cost=True, cost_transform=True, action_head_layers=1,
            stochastic=True, init_temperature=0.1, target_entropy=-A)
with torch.no_grad():  # LayerNorm affine off its (1, 0) start, so its gradients are exercised
    for name, p in model.named_parameters():
        if "norm" in name:
            p.add_(0.2 * torch.randn_like(p))
before = {k: v.tolist() for k, v in model.state_dict().items() if "causal_mask" not in k}
logger = Recorder()
trainer = CDTTrainer(model, None, logger=logger, learning_rate=1e-3, weight_decay=1e-4,
                     clip_grad=0.25, lr_warmup_steps=10, reward_scale=0.1, cost_scale=1.0,
                     loss_cost_weight=0.02, loss_state_weight=0.0)

states = torch.randn(B, K, S)
actions = torch.rand(B, K, A) * 1.8 - 0.9
returns = torch.tensor([[50.0, 45.0, 41.0], [30.0, 28.0, 0.0]])
costs_return = torch.tensor([[12.0, 11.0, 11.0], [3.0, 2.0, 0.0]])
time_steps = torch.tensor([[0, 1, 2], [4, 5, 6]])
mask = torch.tensor([[1.0, 1.0, 1.0], [1.0, 1.0, 0.0]])
costs = torch.tensor([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
states[1, 2] = 0.0
actions[1, 2] = 0.0
episode_cost = torch.tensor([12.0, 3.0])

grads = {}
step = trainer.optim.step


def recording_step(*a, **k):
    grads.update({n: p.grad.tolist() for n, p in model.named_parameters() if p.grad is not None})
    return step(*a, **k)


trainer.optim.step = recording_step
temperature = model.temperature().item()
trainer.train_one_step(states, actions, returns, costs_return, time_steps, mask, episode_cost, costs)
out = {
    "dims": [S, A, E, L, H, K, T, B],
    "params": before,
    "batch": {
        "states": states.tolist(), "actions": actions.tolist(), "returns": returns.tolist(),
        "cost_returns": costs_return.tolist(), "time_steps": time_steps.tolist(),
        "mask": mask.tolist(), "costs": costs.tolist(),
    },
    "temperature": temperature,
    "logged": logger.values,
    "grads": grads,
    "after": {k: p.detach().tolist() for k, p in model.named_parameters()},
    "log_temperature_after": model.log_temperature.item(),
}
with open(sys.argv[1], "w") as f:
    json.dump(out, f)
print("wrote", sys.argv[1], "loss", logger.values["all_loss"])
