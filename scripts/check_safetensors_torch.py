"""Loads a checkpoint fbsafe wrote (bare state_dict names) into a PyTorch Sequential of the golden
MLP's shape and prints its output on the golden input next to the golden output.
Usage: check_safetensors_torch.py PATH"""
import json
import pathlib
import sys

import torch
from safetensors.torch import load_file

root = pathlib.Path(__file__).resolve().parent.parent
golden = json.loads((root / "nn/tests/fixtures/mlp_golden.json").read_text())
net = torch.nn.Sequential(
    torch.nn.Linear(5, 8), torch.nn.LayerNorm(8), torch.nn.Tanh(),
    torch.nn.Linear(8, 8), torch.nn.ReLU(), torch.nn.Linear(8, 3),
)
net.load_state_dict(load_file(sys.argv[1]))  # strict: every name and shape must match
y = net(torch.tensor(golden["input"], dtype=torch.float32))
err = (y - torch.tensor(golden["output"], dtype=torch.float32)).abs().max().item()
print(f"max |torch(fbsafe checkpoint) - golden output| = {err:.2e}")
sys.exit(0 if err < 1e-5 else 1)
