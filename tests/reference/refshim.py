"""Workarounds that let the reference package ``voltron-robotics==1.1.0`` import and run offline here.

Import this module inside the reference venv *before* ``voltron`` or ``torchvision``::

    import refshim  # noqa: F401
    import voltron

What it does (each item answers a failure the 1.1.0 wheel shows offline on Python 3.11):

1. PyPI's ``torchvision==0.28.0`` is CUDA-linked; beside the CPU torch its ``_C.so`` cannot load, and
   ``import torchvision`` then dies with ``RuntimeError: operator torchvision::nms does not exist`` (its
   fake-kernel registrations need the op schemas). We declare the two schemas ``torchvision::nms`` and
   ``torchvision::qnms`` through ``torch.library`` first — only when the compiled extension really is
   unloadable. Transforms and ``resnet50`` then work; compiled ops (``nms``, ``io.read_image``) do not.
2. Keeps the Hugging Face libraries offline (``HF_HUB_OFFLINE`` / ``TRANSFORMERS_OFFLINE``), so a
   mis-typed model name fails in seconds instead of retrying the hub for ~47 s.
3. Hydra size configs: with omegaconf 2.3.0 the un-annotated overrides of the size subclasses are lost
   (every depth becomes MISSING). We do *not* use Hydra configs at all; our scripts construct the model
   classes directly with explicit keyword arguments (see ``make_reference.py``). ``size_overrides`` below
   is a helper that reads those class attributes, should anyone need the Hydra path.
"""

from __future__ import annotations

import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
os.environ.setdefault("HF_HUB_DISABLE_TELEMETRY", "1")

import torch  # noqa: E402

_SCHEMA = "(Tensor dets, Tensor scores, float iou_threshold) -> Tensor"


def _torchvision_ext_loads() -> bool:
    """True if torchvision's compiled extension can be loaded next to this torch."""
    import importlib.util

    spec = importlib.util.find_spec("torchvision")
    if spec is None or not spec.submodule_search_locations:
        return True  # no torchvision at all: nothing to patch
    pkg_dir = list(spec.submodule_search_locations)[0]
    libs = [f for f in os.listdir(pkg_dir) if f.startswith("_C") and f.endswith(".so")]
    if not libs:
        return False
    try:
        torch.ops.load_library(os.path.join(pkg_dir, libs[0]))
        return True
    except (OSError, RuntimeError):
        return False


def _declare_torchvision_ops() -> None:
    for op in ("nms", "qnms"):
        try:
            getattr(torch.ops.torchvision, op)  # already registered (extension loaded, or done before)
            continue
        except (AttributeError, RuntimeError):
            pass
        lib = torch.library.Library("torchvision", "FRAGMENT")
        lib.define(op + _SCHEMA)
        _LIBS.append(lib)  # keep alive: dropping the Library object would unregister the schema


_LIBS: list = []
if not _torchvision_ext_loads():
    _declare_torchvision_ops()


def size_overrides(cfg_cls: type) -> dict:
    """Un-annotated class attributes of a voltron Hydra size config (e.g. ``encoder_depth = 12``).

    omegaconf >= 2.2 ignores them; apply them by hand to a structured config if one is ever used.
    """
    out: dict = {}
    annotated = set()
    for base in reversed(cfg_cls.__mro__):
        annotated |= set(getattr(base, "__annotations__", {}))
    for base in reversed(cfg_cls.__mro__):
        for k, v in vars(base).items():
            if k.startswith("_") or callable(v) or isinstance(v, (classmethod, staticmethod, property)):
                continue
            if k not in getattr(base, "__annotations__", {}):
                out[k] = v
    return out
