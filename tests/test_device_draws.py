"""Random draws inside models take their device from the generator (models/draws.py): CUDA rejects a
CPU generator for a CUDA tensor, which no CPU run shows. Here torch's draw functions are made as strict
as CUDA, and the batch lives on `meta`, another device than the CPU generator's."""
import ast
from pathlib import Path

import pytest
import torch

from models import draws, r3m
from models.patches import random_masking
from tests.test_m3ae import make_batch, make_model

ROOT = Path(__file__).resolve().parents[1]
DRAWS = {"rand", "randn", "randint", "randperm", "rand_like", "randn_like", "randint_like", "bernoulli",
         "multinomial", "normal", "poisson"}


@pytest.fixture
def strict_draws(monkeypatch):
    """torch.rand / torch.randperm raise, as on CUDA, when asked for another device than the generator's."""
    for name in ("rand", "randperm"):
        real = getattr(torch, name)

        def strict(*args, _real=real, _name=name, **kw):
            g, dev = kw.get("generator"), torch.device(kw.get("device") or "cpu")
            if g is not None and dev != g.device:
                raise RuntimeError(f"torch.{_name}: expected a generator on {dev}, got one on {g.device}")
            return _real(*args, **kw)
        monkeypatch.setattr(torch, name, strict)


def test_the_strict_draws_reject_what_cuda_rejects(strict_draws):
    with pytest.raises(RuntimeError, match="generator"):
        torch.rand(2, 3, device="meta", generator=torch.Generator())
    assert draws.rand(2, 3, device="meta", generator=torch.Generator()).device.type == "meta"


def test_m3ae_masks_are_drawn_for_a_batch_on_another_device_than_the_generator(strict_draws):
    model, batch = make_model(), make_batch()
    g = torch.Generator().manual_seed(3)
    on_cpu = model.sample_masks(batch, torch.Generator().manual_seed(3))
    meta = {k: v.to("meta") for k, v in batch.items()}
    masks = model.sample_masks(meta, g)                   # raised on models/m3ae.py before models/draws.py
    assert masks.image_mask.device.type == "meta" and masks.image_mask.shape == on_cpu.image_mask.shape


def test_image_masks_and_r3m_negatives_are_drawn_on_the_generator_device(strict_draws):
    keep, restore, mask = random_masking(16, 4, 0.75, device="meta", generator=torch.Generator().manual_seed(0))
    assert keep.device.type == restore.device.type == mask.device.type == "meta" and keep.shape == (4, 4)
    perms = r3m.permutations(5, 3, torch.device("meta"), torch.Generator().manual_seed(0))
    assert [p.device.type for p in perms] == ["meta"] * 3


def test_same_draws_as_before_on_one_device():
    """Moving the draw changes no bytes on CPU (every recorded run stays as it was)."""
    g1, g2 = torch.Generator().manual_seed(7), torch.Generator().manual_seed(7)
    assert torch.equal(draws.rand(3, 5, generator=g1), torch.rand(3, 5, generator=g2))
    assert torch.equal(draws.randperm(9, generator=g1), torch.randperm(9, generator=g2))


def test_every_seeded_draw_in_models_and_train_goes_through_models_draws():
    offenders = []
    for path in sorted([*(ROOT / "models").glob("*.py"), *(ROOT / "train").glob("*.py")]):
        if path.name == "draws.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in DRAWS
                    and isinstance(node.func.value, ast.Name) and node.func.value.id == "torch" and any(k.arg == "generator" for k in node.keywords)):
                offenders.append(f"{path.relative_to(ROOT)}:{node.lineno} torch.{node.func.attr}")
    assert not offenders, f"draw through models.draws (device from the generator): {offenders}"
