"""A seedless, closed-form probe for grasp affordance beside the paper's PUP head: ridge regression from
each frozen patch token to its patch's positive fraction on a sub-grid, the map upsampled (bilinear) to
80 x 80 and scored by the same metric (eval/grasp/metrics.py).

Why: the PUP head has seeds, epochs and enough capacity to re-learn what the tokens lack, so at the
proxy's label count any learned representation loses against one that keeps the pixels. A linear
readout shared by every patch, beside a per-cell intercept (the image-blind prior map, which is
what constant tokens reach), measures what the tokens themselves hold, has no seed, and costs one
solve. Targets per token: for each of its `sub` x `sub` sub-cells of the label map (area-resampled to
the token grid x `sub`; 56 x 56 for a 14 x 14 ViT grid, ResNet-50's 7 x 7 map gets 8 x 8 per cell, one
vector per image one 56 x 56 map), the positive fraction of its labelled pixels; each token weighs
by its labelled fraction. The ridge strength is chosen on the validation images (the first fold's,
as the PUP head's) by Top-1 % precision from `LAMBDAS` (relative to the mean eigenvalue of the
weighted Gram matrix), then the probe is refitted on every training image. The few-label points refit
it, with the strength chosen again, on the first 1/k of a fixed permutation of the fitting images.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from .metrics import IGNORE, POSITIVE, PooledPrecision, positive_map

LAMBDAS = (1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0)
MAP_SIDE = 56                   # sub-cells per side the probe predicts, whatever the token grid
FEW = (16, 4)                   # few-label points: 1/16 and 1/4 of the fitting images
CHUNK = 64                      # images per accumulation step


def patch_tokens(table) -> tuple[torch.Tensor, tuple[int, int]]:
    """[M, G, D] patch tokens and their grid (one token per image, a 1 x 1 grid, without one)."""
    tokens = table.tokens[:, table.n_cls:]
    if table.grid is not None and table.grid[0] * table.grid[1] <= tokens.shape[1]:
        return tokens[:, :table.grid[0] * table.grid[1]], table.grid
    m = table.mask.float()[..., None]
    return ((table.tokens.float() * m).sum(1) / m.sum(1).clamp(min=1))[:, None], (1, 1)


def cell_targets(labels: torch.Tensor, inside: torch.Tensor, grid: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
    """Per token, the positive fraction of its sub-cells [N, G, s*s] and its labelled fraction [N, G]."""
    gh, gw = grid
    s = max(1, MAP_SIDE // gh)
    labelled = ((labels != IGNORE) & inside).float()[:, None]
    positive = ((labels == POSITIVE) & inside).float()[:, None]
    L = F.adaptive_avg_pool2d(labelled, (gh * s, gw * s))[:, 0]
    P = F.adaptive_avg_pool2d(positive, (gh * s, gw * s))[:, 0]
    y = torch.where(L > 0, P / L.clamp(min=1e-12), torch.zeros_like(P))

    def per_token(x):               # [N, gh*s, gw*s] -> [N, G, s*s]
        return x.view(len(x), gh, s, gw, s).permute(0, 1, 3, 2, 4).reshape(len(x), gh * gw, s * s)

    return per_token(y), per_token(L).mean(-1)


class Ridge:
    """Weighted ridge over the tokens of chosen images: Gram sums kept, solved for any strength."""

    def __init__(self, tokens, labels, inside, grid, mean, std):
        self.tokens, self.labels, self.inside, self.grid, self.mean, self.std = tokens, labels, inside, grid, mean, std

    def _design(self, ids: torch.Tensor) -> torch.Tensor:
        """[n, G, D + G]: the standardised token, then its position as a one-hot (a per-cell intercept)."""
        x = (self.tokens[ids].double() - self.mean) / self.std
        G = x.shape[1]
        return torch.cat([x, torch.eye(G, dtype=x.dtype).expand(len(x), G, G)], -1)

    def gram(self, ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        D = self.tokens.shape[-1] + self.tokens.shape[1]
        A, B = torch.zeros(D, D, dtype=torch.float64), None
        for i in range(0, len(ids), CHUNK):
            part = ids[i:i + CHUNK]
            x = self._design(part).flatten(0, 1)
            y, w = cell_targets(self.labels[part], self.inside[part], self.grid)
            y, w = y.flatten(0, 1).double(), w.flatten().double()[:, None]
            A += x.T @ (x * w)
            B = (x * w).T @ y if B is None else B + (x * w).T @ y
        return A, B

    def solve(self, A: torch.Tensor, B: torch.Tensor, lam: float) -> torch.Tensor:
        D = self.tokens.shape[-1]
        scale = float(torch.trace(A[:D, :D])) / D
        shrink = torch.full((len(A),), 1e-8 * float(torch.trace(A)) / len(A) + 1e-12, dtype=A.dtype)   # a cell never labelled stays solvable
        shrink[:D] = lam * (scale if scale > 0 else 1.0)            # the per-cell intercepts are (nearly) not shrunk
        return torch.linalg.solve(A + torch.diag(shrink), B)

    def logits(self, W: torch.Tensor, ids: torch.Tensor) -> torch.Tensor:
        """3-class logits [N, 3, 80, 80] whose softmax's positive channel is the probe's map."""
        gh, gw = self.grid
        s = max(1, MAP_SIDE // gh)
        out = []
        for i in range(0, len(ids), CHUNK):
            pred = (self._design(ids[i:i + CHUNK]) @ W).float().clamp(0, 1)             # [n, G, s*s]
            grid = pred.view(len(pred), gh, gw, s, s).permute(0, 1, 3, 2, 4).reshape(len(pred), 1, gh * s, gw * s)
            p = F.interpolate(grid, size=self.labels.shape[-2:], mode="bilinear", align_corners=False)[:, 0]
            out.append(torch.log(torch.stack([1 - p, p, torch.zeros_like(p)], 1) + 1e-6))
        return torch.cat(out)


def score(logits, labels, inside) -> PooledPrecision:
    pooled = PooledPrecision()
    pooled.update(positive_map(logits), labels, inside)
    return pooled


def probe_runs(table, labels, inside, fit_ids, val_ids, tests: dict[str, torch.Tensor]) -> dict:
    """The probe fitted on `fit_ids` + `val_ids` (strength chosen on `val_ids`) and at each few-label
    point; {"lambda", "validation", "scored": {name: PooledPrecision}} with the names `tests` keys and
    `<name>_1of<k>` for the few-label points."""
    tokens, grid = patch_tokens(table)
    train = torch.cat([fit_ids, val_ids])
    std, mean = torch.std_mean(tokens[train].double().flatten(0, 1), dim=0)
    ridge = Ridge(tokens, labels, inside, grid, mean, torch.where(std > 1e-6, std, torch.ones_like(std)))
    order = fit_ids[torch.randperm(len(fit_ids), generator=torch.Generator().manual_seed(0))]
    out = {"grid": list(grid), "lambda": {}, "validation": {}, "scored": {}, "images": {}}
    for k in (1, *FEW):
        ids = order[:max(1, len(order) // k)]
        A, B = ridge.gram(ids)
        val = {lam: score(ridge.logits(ridge.solve(A, B, lam), val_ids), labels[val_ids], inside[val_ids]).compute()["p99"]
               for lam in LAMBDAS}
        lam = max(LAMBDAS, key=lambda v: (val[v], -LAMBDAS.index(v)))        # the smallest strength on ties
        suffix = "" if k == 1 else f"_1of{k}"
        if k == 1:                      # the full probe is refitted on every training image
            A2, B2 = ridge.gram(val_ids)
            A, B = A + A2, B + B2
        W = ridge.solve(A, B, lam)
        out["lambda"][f"probe{suffix}"], out["validation"][f"probe{suffix}"] = lam, round(val[lam], 4)
        out["images"][f"probe{suffix}"] = len(ids) + (len(val_ids) if k == 1 else 0)
        for name, ids_ in tests.items():
            if k == 1 or name == "test":
                out["scored"][f"{name}{suffix}"] = score(ridge.logits(W, ids_), labels[ids_], inside[ids_])
    return out
