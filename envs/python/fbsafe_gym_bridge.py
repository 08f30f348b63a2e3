"""fbsafe's Gymnasium bridge: drives one Gymnasium environment for a Rust parent process.

Run by `envs::GymEnv` as `python -u -c <this file> <protocol version>`. The parent writes
requests to stdin and reads replies from the original stdout; everything the environment or its
libraries print goes to stderr (stdout is re-pointed there), so it cannot corrupt the protocol.

Frames, little-endian:
  request: u32 length, then `length` bytes: one op byte and its body
    b"M" + JSON {"id", "imports", "kwargs",     make the environment
                 "sys_path"}
    b"R" + u8 has_seed + u64 seed               reset (seeds numpy's global generator too:
                                                bullet-safety-gym 1.4.0 ignores reset(seed=...))
    b"S" + f64 * act_dim                        step
    b"C"                                        close and exit
  reply: u32 MAGIC, u32 length, then `length` bytes: u8 status (0 ok, 1 error) and the body
    make:  JSON {"obs_dim", "act_dim", "obs_low", "obs_high", "act_low", "act_high",
                 "max_episode_steps"}  (infinite bounds as +-1e308)
    reset: u32 n, f64 * n (the observation)
    step:  u32 n, f64 * n, f64 reward, f64 cost, u8 terminated, u8 truncated,
           u32 n_extra, f64 * n_extra (info["cost_*"] entries, sorted by key)
    error: UTF-8 traceback
"""
import importlib
import json
import os
import random
import select
import struct
import sys
import time
import traceback

import numpy as np

MAGIC = 0xFB5AFE01
VERSION = "1"


SPIN = 300e-6  # seconds a wait for a request spins before it sleeps (a wake-up costs as much)


def read_exact(fd, n):
    """n bytes from the non-blocking fd: spin briefly, then sleep in select."""
    buf = b""
    spin_until = None
    while len(buf) < n:
        try:
            chunk = os.read(fd, n - len(buf))
        except BlockingIOError:
            now = time.perf_counter()
            if spin_until is None:
                spin_until = now + SPIN
            elif now >= spin_until:
                select.select([fd], [], [])
                spin_until = None
            continue
        if not chunk:
            raise EOFError("parent closed the pipe")
        buf += chunk
    return buf


def observation(obs):
    flat = np.ascontiguousarray(np.ravel(obs), dtype="<f8")
    return struct.pack("<I", flat.size) + flat.tobytes()


def finite(values):
    return [max(-1e308, min(1e308, float(v))) for v in values]


def main():
    if len(sys.argv) > 1 and sys.argv[1] != VERSION:
        sys.stderr.write(f"fbsafe bridge protocol {VERSION}, parent asked for {sys.argv[1]}\n")
        return 2
    requests = os.dup(0)
    os.set_blocking(requests, False)
    replies = os.fdopen(os.dup(1), "wb", buffering=0)
    os.dup2(2, 1)
    sys.stdout = sys.stderr

    def reply(status, body=b""):
        replies.write(struct.pack("<IIB", MAGIC, len(body) + 1, status) + body)

    env = None
    while True:
        try:
            (length,) = struct.unpack("<I", read_exact(requests, 4))
            msg = read_exact(requests, length)
        except EOFError:
            return 0
        op, body = msg[:1], msg[1:]
        try:
            if op == b"M":
                cfg = json.loads(body.decode())
                for path in reversed(cfg.get("sys_path", [])):
                    sys.path.insert(0, path)
                for module in cfg.get("imports", []):
                    importlib.import_module(module)
                import gymnasium

                env = gymnasium.make(cfg["id"], **cfg.get("kwargs", {}))
                obs_space, act_space = env.observation_space, env.action_space
                for what, space, fix in [
                    ("observation", obs_space, "gymnasium.wrappers.FlattenObservation flattens a Dict or Tuple"),
                    ("action", act_space, "fbsafe acts with continuous actions"),
                ]:
                    if not isinstance(space, gymnasium.spaces.Box):
                        raise TypeError(f"the {what} space is {space!r}, fbsafe needs a flat Box ({fix})")
                spec = {
                    "obs_dim": int(np.prod(obs_space.shape)),
                    "act_dim": int(np.prod(act_space.shape)),
                    "obs_low": finite(np.ravel(obs_space.low)),
                    "obs_high": finite(np.ravel(obs_space.high)),
                    "act_low": finite(np.ravel(act_space.low)),
                    "act_high": finite(np.ravel(act_space.high)),
                    "max_episode_steps": (env.spec.max_episode_steps or 0) if env.spec else 0,
                }
                reply(0, json.dumps(spec).encode())
            elif op == b"R":
                has_seed, seed = struct.unpack("<BQ", body)
                if has_seed:
                    np.random.seed(seed % 2**32)
                    random.seed(seed)
                    obs, _info = env.reset(seed=seed % 2**63)
                else:
                    obs, _info = env.reset()
                reply(0, observation(obs))
            elif op == b"S":
                action = np.frombuffer(body, dtype="<f8").astype(env.action_space.dtype)
                obs, reward, terminated, truncated, info = env.step(action.reshape(env.action_space.shape))
                cost = info.get("cost", float("nan"))  # NaN tells the parent there is none
                extra = sorted(k for k in info if isinstance(k, str) and k.startswith("cost_"))
                out = observation(obs)
                out += struct.pack("<ddBBI", float(reward), float(cost), bool(terminated),
                                   bool(truncated), len(extra))
                out += struct.pack(f"<{len(extra)}d", *[float(info[k]) for k in extra])
                reply(0, out)
            elif op == b"C":
                if env is not None:
                    env.close()
                reply(0)
                return 0
            else:
                reply(1, f"unknown request {op!r}".encode())
        except Exception:  # the parent gets every error as a message
            message = traceback.format_exc()
            if "actual number of elements returned: 6" in message:
                message += (
                    "\nThis is a Safety-Gymnasium env: its step returns 6 values. Use its Gymnasium-API "
                    "twin, the same id with Gymnasium before -v0 (SafetyPointGoal1-v0 -> "
                    "SafetyPointGoal1Gymnasium-v0), which puts the cost in info['cost']."
                )
            reply(1, message.encode())


if __name__ == "__main__":
    sys.exit(main())
