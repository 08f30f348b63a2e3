"""Golden values for nn's transformer block: a pre-LayerNorm GPT block built as OSRL's
`osrl.common.net.TransformerBlock` (LayerNorm, nn.MultiheadAttention(batch_first=True) with a
causal mask, GELU MLP four times wider), in float64, dropout off.

Writes nn/tests/fixtures/transformer_golden.json: the parameters (state_dict names), a fixed
input, the output, the loss sum(y * w) for a fixed w (so dL/dy = w), the input gradient, every
parameter gradient, and the parameters after one step of AdamW (lr 1e-3, weight decay 1e-4)
after clipping the gradient norm to 0.25 (OSRL's CDT trainer).

Run: python scripts/peers/transformer_golden.py  (PyTorch; no other dependency)
"""
import json
import os
import sys

import torch
import torch.nn as nn

torch.manual_seed(3)
torch.set_default_dtype(torch.float64)
B, T, E, H = 2, 5, 8, 2


class Block(nn.Module):
    def __init__(self):
        super().__init__()
        self.norm1 = nn.LayerNorm(E)
        self.norm2 = nn.LayerNorm(E)
        self.drop = nn.Dropout(0.0)
        self.attention = nn.MultiheadAttention(E, H, 0.0, batch_first=True)
        self.mlp = nn.Sequential(nn.Linear(E, 4 * E), nn.GELU(), nn.Linear(4 * E, E), nn.Dropout(0.0))
        self.register_buffer("causal_mask", ~torch.tril(torch.ones(T, T)).to(bool))

    def forward(self, x):
        n = self.norm1(x)
        a = self.attention(query=n, key=n, value=n, attn_mask=self.causal_mask, need_weights=False)[0]
        x = x + self.drop(a)
        return x + self.mlp(self.norm2(x))


block = Block()
with torch.no_grad():
    # Non-trivial LayerNorm affine and biases, so every gradient path is exercised.
    for name, p in block.named_parameters():
        if "norm" in name or "bias" in name:
            p.add_(0.3 * torch.randn_like(p))
x = torch.randn(B, T, E, requires_grad=True)
w = torch.randn(B, T, E)
y = block(x)
loss = (y * w).sum()
loss.backward()

out = {
    "shape": [B, T, E, H],
    "params": {k: v.tolist() for k, v in block.state_dict().items() if k != "causal_mask"},
    "input": x.detach().tolist(),
    "output": y.detach().tolist(),
    "output_grad": w.tolist(),
    "loss": loss.item(),
    "input_grad": x.grad.tolist(),
    "grads": {k: p.grad.tolist() for k, p in block.named_parameters()},
}
opt = torch.optim.AdamW(block.parameters(), lr=1e-3, weight_decay=1e-4)
out["grad_norm"] = torch.nn.utils.clip_grad_norm_(block.parameters(), 0.25).item()
opt.step()
out["after_adamw"] = {k: p.detach().tolist() for k, p in block.named_parameters()}
path = sys.argv[1] if len(sys.argv) > 1 else os.path.join(
    os.path.dirname(__file__), "..", "..", "nn", "tests", "fixtures", "transformer_golden.json")
with open(path, "w") as f:
    json.dump(out, f)
print("wrote", path)
