"""The Rerun recording of a campaign (``ordirl view``): one module per entity subtree.

``trajectories`` (``/trajectories``), ``latent`` (``/latent``), ``reward`` (``/reward``),
``proposals`` (``/proposals``), ``diagnostics`` (``/fit``), laid out by ``blueprint`` and written by
``recording.write_recording``. ``source`` reads the campaign; ``grid`` and ``kinematics`` are the
geometry they share.
"""

from __future__ import annotations

__all__ = ["write_recording"]


def write_recording(*args, **kwargs):  # noqa: ANN002, ANN003 - re-export without importing rerun
    """See :func:`ordirl_batch.view.recording.write_recording`."""
    from ordirl_batch.view.recording import write_recording as _write

    return _write(*args, **kwargs)
