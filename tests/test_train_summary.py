"""What a fit prints about its model (train/summary.py) and the warnings it no longer passes on."""
from __future__ import annotations

import logging
import warnings

import models
from train.cli import quiet
from train.summary import lines, unexpected_eval


def tiny(name: str):
    return models.build(models.preset(name, size="tiny", language="random"))


def test_the_summary_names_each_part_and_the_frozen_language_model():
    net = tiny("v-cond").train()
    text = "\n".join(lines(net))
    assert text.startswith("Voltron: ") and " trained of " in text
    assert any(line.split()[0] == "lm" and line.endswith("eval (frozen by design)") for line in lines(net)[1:])
    assert "FLOPs" not in text


def test_only_modules_outside_the_frozen_language_model_in_eval_mode_are_reported():
    net = tiny("v-cond").train()
    assert not net.lm.lm.training and unexpected_eval(net) == []   # the LM stays in eval mode by design
    net.decoder_blocks[0].eval()
    stray = unexpected_eval(net)
    assert stray and all(name.startswith("decoder_blocks.0") for name in stray)
    assert unexpected_eval(tiny("r-mvp").train()) == []              # no language model at all


def test_quiet_drops_lightning_s_advert_and_the_warnings_a_user_cannot_act_on():
    quiet()
    records = []
    handler = logging.Handler()
    handler.emit = records.append
    log = logging.getLogger("lightning.fabric.utilities.rank_zero")
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    try:
        log.info("💡 Tip: For seamless cloud logging and experiment tracking, try installing [litlogger]")
        log.info("GPU available: False, used: False")
    finally:
        log.removeHandler(handler)
    assert [r.getMessage() for r in records] == ["GPU available: False, used: False"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        quiet()
        warnings.warn("`isinstance(treespec, LeafSpec)` is deprecated, use `isinstance(treespec, TreeSpec)`")
        warnings.warn("Found 120 module(s) in eval mode at the start of training. This may lead to ...")
        warnings.warn("something a user should see")
    assert [str(w.message) for w in caught] == ["something a user should see"]
