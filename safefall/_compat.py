"""Work-arounds for the pinned dependencies, in one place (imported by ``safefall/__init__``).

* tensordict 0.14.3: every ``TensorDictModule`` output passes through ``TensorDict.from_any``,
  which for a plain tensor scans ``sys.path`` for pandas (``importlib.util.find_spec``) before
  returning the tensor unchanged: about 1.8 ms of a 12 ms SACLoss forward on this machine. A
  tensor is returned as is here, which is what ``from_any`` ends up doing for it anyway.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

_from_any = TensorDictBase.from_any.__func__


def _from_any_fast(cls, obj, **kwargs):
    if type(obj) is torch.Tensor or type(obj) is torch.nn.Parameter:
        return obj
    return _from_any(cls, obj, **kwargs)


if not getattr(TensorDictBase.from_any, "_safefall_fast", False):
    _from_any_fast._safefall_fast = True
    TensorDictBase.from_any = classmethod(_from_any_fast)
