"""Imports OSRL (osrl-lib 0.1.0, installed with --no-deps) without its pinned fsrl/wandb.

OSRL imports its logger from fsrl; the algorithms only call `.store` on it, so a stub stands in.
Import this module before `osrl`.
"""

import sys
import types


class _Logger:
    def __init__(self, *a, **k):
        pass

    def store(self, *a, **k):
        pass

    def write(self, *a, **k):
        pass

    def setup_checkpoint_fn(self, *a, **k):
        pass

    def save_config(self, *a, **k):
        pass


def install():
    fsrl = types.ModuleType("fsrl")
    fsrl_utils = types.ModuleType("fsrl.utils")
    fsrl_utils.DummyLogger = _Logger
    fsrl_utils.WandbLogger = _Logger
    fsrl.utils = fsrl_utils
    sys.modules.setdefault("fsrl", fsrl)
    sys.modules.setdefault("fsrl.utils", fsrl_utils)


install()
