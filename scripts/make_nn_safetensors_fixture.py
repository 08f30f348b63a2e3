"""Writes nn/tests/fixtures/mlp_golden.safetensors with PyTorch's own safetensors writer: the
golden MLP's float32 state_dict, so the Rust loader is tested against a file PyTorch wrote."""
import json
import pathlib

import torch
from safetensors.torch import save_file

root = pathlib.Path(__file__).resolve().parent.parent
golden = json.loads((root / "nn/tests/fixtures/mlp_golden.json").read_text())
net = torch.nn.Sequential(
    torch.nn.Linear(5, 8), torch.nn.LayerNorm(8), torch.nn.Tanh(),
    torch.nn.Linear(8, 8), torch.nn.ReLU(), torch.nn.Linear(8, 3),
)
net.load_state_dict({k: torch.tensor(v, dtype=torch.float32) for k, v in golden["params"].items()})
save_file(net.state_dict(), str(root / "nn/tests/fixtures/mlp_golden.safetensors"), metadata={"writer": "torch"})
print("wrote", root / "nn/tests/fixtures/mlp_golden.safetensors")
