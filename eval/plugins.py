"""`--model package.module:factory`: evaluate a representation that is not in `models/`.

`factory` is imported from `package.module` (found on sys.path / PYTHONPATH, the working directory
first) and called with no arguments. It returns either

- an object meeting the featurizer contract (`eval/featurizer.py`: `preprocess`, `__call__`,
  `embed_dim`; `n_heads`, `n_frames`, `accepts_language`, `identity`, `name` are optional), or
- an `nn.Module` with an `embed_dim` attribute mapping ImageNet-normalised images [B, 3, 224, 224]
  to tokens [B, N, D] or vectors [B, D] (N = side^2 tokens are read as a patch grid).

The spec is checked before any data is touched: a probe batch of two images must come back with the
promised shape. Every failure is a `PluginError` whose one-line message says what is wrong; the CLI
prints it and exits with status 2. The feature cache is keyed by the spec, the module's weights and
the source file of the module that defines the factory, so editing the plug-in recomputes features.
"""
from __future__ import annotations

import hashlib
import importlib
import inspect
import sys

import torch
import torch.nn as nn

from .featurizer import ModuleFeaturizer, _tensor_digest, map_heads


class PluginError(ValueError):
    """A --model module:callable spec that cannot be evaluated; the message says why."""


def is_plugin_spec(spec: str) -> bool:
    return ":" in spec and not spec.startswith(("/", "./", "../")) and "/" not in spec.split(":", 1)[0]


def _source_digest(module) -> str:
    try:
        with open(inspect.getsourcefile(module), "rb") as f:
            return hashlib.sha256(f.read()).hexdigest()[:16]
    except (TypeError, OSError):
        return "nosource"


def load_plugin(spec: str) -> object:
    """The featurizer a `module:callable` spec names (validated on a probe batch)."""
    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise PluginError(f"--model {spec!r}: expected package.module:callable")
    if "" not in sys.path:
        sys.path.insert(0, "")                   # `python -m eval` finds modules in the working directory
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as e:
        raise PluginError(f"--model {spec!r}: no module named {e.name!r} on sys.path (set PYTHONPATH)") from None
    except Exception as e:   # noqa: BLE001 - any import-time failure of user code is reported, not raised
        raise PluginError(f"--model {spec!r}: importing {module_name} failed: {type(e).__name__}: {e}") from None
    factory = module
    for part in attr.split("."):
        if not hasattr(factory, part):
            raise PluginError(f"--model {spec!r}: module {module_name} has no attribute {attr!r}")
        factory = getattr(factory, part)
    if not callable(factory):
        raise PluginError(f"--model {spec!r}: {attr} is a {type(factory).__name__}, not a callable")
    try:
        made = factory()
    except Exception as e:   # noqa: BLE001
        raise PluginError(f"--model {spec!r}: calling {attr}() failed: {type(e).__name__}: {e}") from None
    source = _source_digest(module)
    if isinstance(made, nn.Module) and not callable(getattr(made, "preprocess", None)):
        dim = getattr(made, "embed_dim", None)
        if not isinstance(dim, int) or dim < 1:
            raise PluginError(f"--model {spec!r}: {attr}() returned an nn.Module without an integer embed_dim")
        featurizer = ModuleFeaturizer(made, dim, name=spec, identity=f"{spec}:{source}:{_tensor_digest(made)}")
    else:
        featurizer = _contract(made, spec, attr, source)
    _probe(featurizer, spec)
    return featurizer


def _contract(obj, spec: str, attr: str, source: str):
    """Fill the optional attributes of an object meeting the featurizer contract."""
    missing = [a for a in ("preprocess", "embed_dim") if not hasattr(obj, a)] + ([] if callable(obj) else ["__call__"])
    if missing:
        raise PluginError(f"--model {spec!r}: {attr}() returned a {type(obj).__name__}, which is neither an "
                          f"nn.Module with embed_dim nor a featurizer (missing {', '.join(missing)})")
    if not isinstance(obj.embed_dim, int) or obj.embed_dim < 1:
        raise PluginError(f"--model {spec!r}: embed_dim must be a positive integer, got {obj.embed_dim!r}")
    defaults = {"name": spec, "n_frames": 1, "accepts_language": False,
                "n_heads": map_heads(obj.embed_dim, 8), "identity": f"{spec}:{source}"}
    for key, value in defaults.items():
        if not hasattr(obj, key):
            setattr(obj, key, value)
    return obj


def _probe(featurizer, spec: str) -> None:
    """Two grey images (with text, if the featurizer takes language) must give [2, N, embed_dim]."""
    images = torch.full((2, 3, 224, 224), 128, dtype=torch.uint8)
    try:
        x = featurizer.preprocess(images)
        enc = featurizer(x, ["the red box", "the blue ball"] if featurizer.accepts_language else None)
    except Exception as e:   # noqa: BLE001
        raise PluginError(f"--model {spec!r}: a probe batch of 2 images failed: {type(e).__name__}: {e}") from None
    tokens = getattr(enc, "tokens", None)
    if not isinstance(tokens, torch.Tensor) or tokens.dim() != 3 or tokens.shape[0] != 2 \
            or tokens.shape[-1] != featurizer.embed_dim:
        shape = tuple(tokens.shape) if isinstance(tokens, torch.Tensor) else type(enc).__name__
        raise PluginError(f"--model {spec!r}: a probe batch of 2 images gave {shape}, expected "
                          f"[2, N, {featurizer.embed_dim}] (embed_dim)")
