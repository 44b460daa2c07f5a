"""Pretraining data: example k of epoch e as a model batch item, read by random access from the shards.

`EpochDataset` serves one epoch of one example kind in the exact order of the epoch index file
(`pipeline.index`): `single` frames (V-Cond, R-MVP, no-language), `pair`s (V-Dual, V-Gen), `quintet`s
(R-R3M). Frames come from `pipeline.reader.FrameStore` (one seek per JPEG, CRC-checked, errors naming
shard, clip and frame); captions from `captions.parquet`; cached language features, when present,
from `pipeline.embed`. V-Gen's generate-or-condition decision is `u < alpha` on the index's per-example
draw, computed here, never by editing cached tensors (the reference's in-place bug).

`EpochSampler` gives each of `world` ranks an equal-sized, disjoint, interleaved slice of the epoch
(rank r takes positions r, r + world, ...; the last `len % world` examples are left out so no rank
waits) and can start after the examples a checkpoint has already consumed. Given an epoch, it yields
(epoch, position) keys and `move_to` switches it to the next epoch: the dataset then reads that
epoch's index where the key arrives, so one loader, and its persistent workers, serves every epoch.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np
import pyarrow as pa
import torch
import torch.nn.functional as F
from torch.utils.data import Dataset, Sampler

from models import hub
from pipeline.embed import language_dir
from pipeline.io import read_parquet
from pipeline.manifest import captions_path
from pipeline.reader import ClipKeys, EpochIndex, FrameError, FrameStore, list_column

IMAGENET_MEAN = torch.tensor(hub.IMAGENET_MEAN).view(3, 1, 1)
IMAGENET_STD = torch.tensor(hub.IMAGENET_STD).view(3, 1, 1)
KIND_FRAMES = {"single": 1, "pair": 2, "quintet": 5}


@dataclass(frozen=True)
class Transform:
    """Stored square JPEG -> model input: resize to `resolution` on the uint8 image (bilinear,
    antialiased: what the reference's torchvision Resize((224, 224)) does to the uint8 tensors it
    reads, and PyTorch's fast uint8 kernel), then ImageNet normalisation, or 0-255 floats for R3M."""
    resolution: int = 224
    normalize: str = "imagenet"       # imagenet | none

    def __post_init__(self):
        if self.normalize not in ("imagenet", "none"):
            raise ValueError(f"normalize must be 'imagenet' or 'none', got {self.normalize!r}")

    def __call__(self, rgb: np.ndarray) -> torch.Tensor:
        x = torch.from_numpy(rgb).permute(2, 0, 1)
        if x.shape[-1] != self.resolution or x.shape[-2] != self.resolution:
            x = F.interpolate(x[None], size=(self.resolution, self.resolution), mode="bilinear", antialias=True,
                              align_corners=False)[0]
        x = x.float()
        if self.normalize == "imagenet":
            return x.mul_(_SCALE).sub_(_SHIFT)            # (x / 255 - mean) / std in two in-place passes
        return x


_SCALE = 1.0 / (255.0 * IMAGENET_STD)
_SHIFT = IMAGENET_MEAN / IMAGENET_STD


def decode_jpeg(data: bytes, where: str) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR_RGB)     # OpenCV >= 4.10
    if img is None:
        raise FrameError(f"{where}: not a decodable JPEG")
    return img


class TensorRows:
    """Row i of one tensor of a safetensors file, read with one pread: the file (GBs of cached features
    at Something-Something size) is never loaded or memory-mapped, so no process's RSS grows with it;
    the OS page cache serves repeated reads. Layout: an 8-byte little-endian header length, the JSON
    header (dtype, shape, data offsets per tensor), then the data (the safetensors format)."""

    DTYPES = {"F16": np.float16, "BF16": None, "F32": np.float32, "I32": np.int32, "I8": np.int8}

    def __init__(self, path: Path, name: str):
        self.path = Path(path)
        with open(self.path, "rb") as f:
            n = int.from_bytes(f.read(8), "little")
            header = json.loads(f.read(n))
        if name not in header:
            raise KeyError(f"{self.path} has no tensor {name!r}")
        info = header[name]
        self.dtype = np.dtype(self.DTYPES.get(info["dtype"]) or np.float32)
        if self.DTYPES.get(info["dtype"]) is None:
            raise ValueError(f"{self.path}: tensor {name!r} is {info['dtype']}, rows are read for "
                             f"{sorted(k for k, v in self.DTYPES.items() if v is not None)}")
        self.shape = tuple(info["shape"])
        self.row_bytes = int(np.prod(self.shape[1:], dtype=np.int64)) * self.dtype.itemsize
        self.start = 8 + n + info["data_offsets"][0]
        self.fd = os.open(self.path, os.O_RDONLY)

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, i: int) -> torch.Tensor:
        if not 0 <= i < self.shape[0]:
            raise IndexError(f"{self.path}: row {i} of {self.shape[0]}")
        data = os.pread(self.fd, self.row_bytes, self.start + i * self.row_bytes)
        if len(data) != self.row_bytes:
            raise EOFError(f"{self.path}: row {i} is cut short (truncated file?)")
        return torch.from_numpy(np.frombuffer(data, self.dtype).reshape(self.shape[1:]).copy())

    def __del__(self):
        if getattr(self, "fd", None) is not None:
            os.close(self.fd)


def derangement(n: int, seed: int) -> np.ndarray:
    """source[r] != r for every r (n >= 2): the rows of a random order, each sent to the next one's."""
    if n < 2:
        raise ValueError(f"shuffling captions needs at least 2 clips, got {n}")
    order = np.random.default_rng([seed, 0x5EED]).permutation(n)
    source = np.empty(n, dtype=np.int64)
    source[order] = np.roll(order, -1)
    return source


class Captions:
    """Token ids, masks and (optionally) cached LM features by clip id, held as NumPy columns; the
    features stay on disk and each row is read when asked for (`TensorRows`, opened lazily by the
    process that reads), so no process holds them whole. `shuffle`: a seed; each clip then gets the
    caption of another (`derangement`), the caption-shuffle control of the claims experiment."""

    def __init__(self, manifests: Path, features: bool, shuffle: int | None = None):
        caps = read_parquet(captions_path(manifests), columns=["id", "input_ids", "attention_mask"])
        self.keys = ClipKeys(caps.column("id"), str(captions_path(manifests)))
        n = caps.num_rows
        self.ids = list_column(caps.column("input_ids"))[0].astype(np.int32).reshape(n, -1)
        self.mask = list_column(caps.column("attention_mask"))[0].astype(np.int8).reshape(n, -1)
        self.features_path = self.feature_row = None
        self._features, self._pid = None, None
        if features:
            d = language_dir(manifests)
            if not (d / "features.safetensors").is_file():
                raise FileNotFoundError(f"{d}/features.safetensors is missing: run `python -m pipeline embed "
                                        f"--manifests {manifests}` (the DVC stage `embed`) first")
            self.features_path = d / "features.safetensors"
            index = read_parquet(d / "index.parquet")
            rows = index.column("row").to_numpy()
            if index.column("id").equals(caps.column("id")):          # written in captions order (pipeline/embed.py)
                self.feature_row = rows.astype(np.int64)
            else:
                keys = ClipKeys(index.column("id"))
                at = [keys.find(i) for i in caps.column("id").to_pylist()]
                missing = [i for i, a in zip(caps.column("id").to_pylist(), at) if a is None]
                if missing:
                    raise KeyError(f"{d}/index.parquet has no features for clip {missing[0]} "
                                   f"({len(missing)} clips): run `python -m pipeline embed` again")
                self.feature_row = rows[np.array(at, dtype=np.int64)].astype(np.int64)
        self.source = None if shuffle is None else derangement(n, int(shuffle))
        pa.default_memory_pool().release_unused()     # the tables read are gone: give their pages back

    def _feature(self, row: int) -> torch.Tensor:
        if self._features is None or self._pid != os.getpid():
            self._features, self._pid = TensorRows(self.features_path, "features"), os.getpid()
        return self._features[row]

    def item(self, clip_id: str) -> dict[str, torch.Tensor]:
        r = self.keys.find(clip_id)
        if r is None:
            raise KeyError(f"clip {clip_id} has no caption in captions.parquet")
        if self.source is not None:
            r = int(self.source[r])
        out = {"input_ids": torch.from_numpy(self.ids[r].astype(np.int64)),
               "attention_mask": torch.from_numpy(self.mask[r].astype(np.int64))}
        if self.features_path is not None:
            out["lang_features"] = self._feature(int(self.feature_row[r])).float()
        return out

    def __getstate__(self):                 # the memory map is opened again where the object lands
        return {**self.__dict__, "_features": None}


class EpochDataset(Dataset):
    def __init__(self, manifests: str | Path, shards: str | Path, epoch: int, kind: str,
                 transform: Transform = Transform(), language: bool = True, features: bool = False,
                 alpha: float = 0.0, n_patches: int = 0, seed: int = 0, store: FrameStore | None = None,
                 captions: Captions | None = None):
        """`n_patches` > 0 adds `noise`, the example's patch-masking draws, from (seed, epoch, position):
        every model masks example k of epoch e the same way, and a resumed run draws what it would have.
        `store` / `captions`: built once by the data module and shared by every epoch and worker."""
        if kind not in KIND_FRAMES:
            raise ValueError(f"kind must be one of {sorted(KIND_FRAMES)}, got {kind!r}")
        self.manifests, self.shards = Path(manifests), Path(shards)
        self.epoch, self.kind, self.transform, self.alpha = epoch, kind, transform, alpha
        self.n_patches, self.seed = n_patches, seed
        self.index = EpochIndex(self.manifests, epoch)
        self.captions = (captions or Captions(self.manifests, features)) if language else None
        self.store = store or FrameStore(self.manifests, self.shards)

    def __len__(self) -> int:
        return self.index.count(self.kind)

    def _switch(self, epoch: int) -> None:
        """Read `epoch`'s index (in the process that asks: a persistent worker, at an epoch's first key)."""
        if epoch != self.epoch:
            index = EpochIndex(self.manifests, epoch)
            if index.count(self.kind) != len(self):
                raise ValueError(f"epoch {epoch} has {index.count(self.kind)} {self.kind} examples, epoch "
                                 f"{self.epoch} {len(self)}: one loader serves epochs of one length")
            self.index, self.epoch = index, epoch

    def __getitem__(self, key: int | tuple[int, int]) -> dict[str, torch.Tensor]:
        """`key`: a position in this dataset's epoch, or (epoch, position) from an `EpochSampler`."""
        if isinstance(key, tuple):
            self._switch(int(key[0]))
            key = key[1]
        k = int(key)
        ex = self.index.example(self.kind, k)
        frames = []
        for f in ex.frames:
            where = f"shard {self.shards}, clip {ex.id}, frame {f}"
            frames.append(self.transform(decode_jpeg(self.store.frame(ex.id, f), where)))
        stacked = frames[0][None] if len(frames) == 1 else torch.stack(frames)     # one frame: a view, no copy
        item = {"frames": stacked, "epoch": torch.tensor(self.epoch), "position": torch.tensor(k)}
        if self.captions is not None:
            item.update(self.captions.item(ex.id))
        if self.alpha > 0:
            item["generate"] = torch.tensor(ex.u < self.alpha)
        if self.n_patches:
            rng = np.random.default_rng([self.seed, self.epoch + 1, k])     # epoch -1 is validation
            item["noise"] = torch.from_numpy(rng.random(self.n_patches, dtype=np.float32))
        return item



class EpochSampler(Sampler):
    """Positions of rank `rank` of `world` in one epoch, from example `start` (already consumed) on;
    with an `epoch`, (epoch, position) keys."""

    def __init__(self, n: int, rank: int = 0, world: int = 1, start: int = 0, epoch: int | None = None):
        if world < 1 or not 0 <= rank < world:
            raise ValueError(f"need 0 <= rank < world, got rank {rank}, world {world}")
        self.per_rank = n // world
        self.rank, self.world = rank, world
        self.move_to(epoch, start)

    def move_to(self, epoch: int | None, start: int = 0) -> None:
        """Serve `epoch` from example `start` on (the loader's next iteration reads it)."""
        if not 0 <= start <= self.per_rank:
            raise ValueError(f"start {start} outside this rank's {self.per_rank} examples")
        self.epoch, self.start = epoch, start

    def __len__(self) -> int:
        return self.per_rank - self.start

    def __iter__(self) -> Iterator[int] | Iterator[tuple[int, int]]:
        positions = range(self.rank + self.start * self.world, self.per_rank * self.world, self.world)
        return iter(positions) if self.epoch is None else ((self.epoch, k) for k in positions)
