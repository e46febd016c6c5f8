"""``campaign/model/``: state dicts (``torch.save``) plus ``metadata.json``, written atomically.

Files: ``reward.pt`` (the :class:`OrdinalGP` state), ``gplvm.pt`` (the :class:`GPLVM` state, absent
for ``latent_dim = 0``), ``latent.pt`` (episode ids, ``Z`` ``(N, q)``, ``y`` ``(N,)``) and
``metadata.json`` (``schemas/model.schema.json``). The model hash covers every saved tensor and
setting, so a loaded model is checked against the metadata it came with.
"""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ordirl_batch import atomic
from ordirl_batch.constants import MODEL_METADATA_FILE
from ordirl_batch.errors import ModelError
from ordirl_batch.schemas import read_json, validate

METADATA_FILE = MODEL_METADATA_FILE
REWARD_FILE = "reward.pt"
GPLVM_FILE = "gplvm.pt"
LATENT_FILE = "latent.pt"


def _feed(h: Any, obj: Any) -> None:
    """Hash ``obj`` (nested dicts/lists of tensors, arrays and plain values) canonically."""
    if isinstance(obj, dict):
        for key in sorted(obj):
            h.update(f"<{key}>".encode())
            _feed(h, obj[key])
    elif isinstance(obj, list | tuple):
        h.update(b"[")
        for item in obj:
            _feed(h, item)
        h.update(b"]")
    elif torch.is_tensor(obj) or isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj.detach().numpy() if torch.is_tensor(obj) else obj)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    else:
        h.update(json.dumps(obj).encode())


def state_hash(*states: Any) -> str:
    """sha256 over the given states (the ``model_hash``)."""
    h = hashlib.sha256()
    for s in states:
        _feed(h, s)
    return h.hexdigest()


def _torch_bytes(obj: Any) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def save(model_dir: Path, reward: dict[str, Any], gplvm: dict[str, Any] | None,
         latent: dict[str, Any], metadata: dict[str, Any]) -> None:
    """Write the four files into the new, empty folder ``model_dir`` (a generation folder of
    :meth:`Campaign.commit`, which makes it the campaign's model only once it is complete)."""
    model_dir = Path(model_dir)
    validate(metadata, "model", model_dir / METADATA_FILE)
    files = {REWARD_FILE: _torch_bytes(reward), LATENT_FILE: _torch_bytes(latent),
             METADATA_FILE: (json.dumps(metadata, indent=2) + "\n").encode()}
    if gplvm is not None:
        files[GPLVM_FILE] = _torch_bytes(gplvm)
    model_dir.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        with atomic.writing(model_dir / name):
            atomic.write_new(model_dir / name, data)


def _load_pt(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ModelError("model file is missing (run `ordirl fit` again)", path)
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises several unrelated types for a damaged file
        raise ModelError(f"model file is not readable ({type(e).__name__})", path) from None


def load(model_dir: Path) -> tuple[dict[str, Any], dict[str, Any] | None, dict[str, Any],
                                   dict[str, Any]]:
    """``(reward state, gplvm state or None, latent, metadata)``; checks schema and hash."""
    model_dir = Path(model_dir)
    meta_path = model_dir / METADATA_FILE
    if not meta_path.is_file():
        raise ModelError("no fitted model here (run `ordirl fit` first)", meta_path)
    metadata = read_json(meta_path, "model metadata", "model", ModelError)
    reward = _load_pt(model_dir / REWARD_FILE)
    gplvm = _load_pt(model_dir / GPLVM_FILE) if metadata["latent_dim"] > 0 else None
    latent = _load_pt(model_dir / LATENT_FILE)
    got = state_hash(reward, gplvm, latent)
    if got != metadata["model_hash"]:
        raise ModelError(f"model files do not match field model_hash "
                         f"({got[:12]} != {metadata['model_hash'][:12]}): the folder was "
                         f"altered or mixed", meta_path)
    return reward, gplvm, latent, metadata
