"""ordirl: Ordinal Inverse Reinforcement Learning from tier-graded robot demonstrations.

The stages hand plain records to one another, one way:
ingest -> promp -> gplvm -> ordinal -> acquisition -> propose -> export.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

__version__ = "0.1.0"

# Public names, imported on first use so that importing the package stays cheap (no torch import
# for `ordirl ingest`).
_LAZY = {
    "OrdinalGP": "ordirl_batch.model.ordinal_gp",
    "OrdinalLikelihood": "ordirl_batch.model.likelihood",
    "GPLVM": "ordirl_batch.model.gplvm",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'ordirl_batch' has no attribute {name!r}")
