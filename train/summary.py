"""What a fit prints about its model before the first step, in place of Lightning's summary table
(whose FLOPs column reads 0 without an `example_input_array`, and which counts the frozen language
model's 120 modules as "in eval mode" without saying they are meant to be).

One line per top-level part of the network: type, parameters, how many train, and its mode. The
frozen language model (pipeline/language.py) stays in eval mode by design: the paper initialises
the language embeddings from a frozen DistilBERT (paper l.742). Any other part left in eval mode at
the first step is named in a warning: that one would be a bug (its dropout and norms would not train). The FLOPs of one step are counted on
the first batch (train/throughput.py) and printed there.
"""
from __future__ import annotations

import warnings

from lightning.pytorch.callbacks import Callback
from lightning.pytorch.utilities import rank_zero_only

from pipeline.language import FrozenLanguageModel


def count(n: int) -> str:
    for unit, size in (("G", 1e9), ("M", 1e6), ("K", 1e3)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return str(n)


def frozen_by_design(module) -> bool:
    return isinstance(module, FrozenLanguageModel)


def unexpected_eval(net) -> list[str]:
    """Modules of `net` in eval mode that are not inside a frozen-by-design part."""
    frozen = [name for name, m in net.named_modules() if frozen_by_design(m)]
    return [name for name, m in net.named_modules()
            if not m.training and not any(name == f or name.startswith(f + ".") for f in frozen)]


def lines(net) -> list[str]:
    params = list(net.parameters())
    total, trained = sum(p.numel() for p in params), sum(p.numel() for p in params if p.requires_grad)
    out = [f"{type(net).__name__}: {count(trained)} trained of {count(total)} parameters"]
    for name, child in net.named_children():
        n = sum(p.numel() for p in child.parameters())
        t = sum(p.numel() for p in child.parameters() if p.requires_grad)
        if n == 0:
            continue
        mode = "eval (frozen by design)" if frozen_by_design(child) else ("train" if child.training else "eval")
        out.append(f"  {name:<24} {type(child).__name__:<22} {count(n):>8} params, {count(t):>8} trained, {mode}")
    return out


class Summary(Callback):
    @rank_zero_only
    def on_fit_start(self, trainer, pl_module) -> None:
        print("\n".join(lines(pl_module.net)), flush=True)

    def on_train_start(self, trainer, pl_module) -> None:
        stray = unexpected_eval(pl_module.net)
        if stray:
            warnings.warn(f"{len(stray)} module(s) of the network in eval mode at the first step, outside the "
                          f"frozen language model: {', '.join(stray[:5])}{' ...' if len(stray) > 5 else ''}",
                          stacklevel=2)
