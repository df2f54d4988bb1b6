"""Independent random streams per stage, so adding cameras never changes the geometry."""

from __future__ import annotations

import numpy as np

# Fixed keys: renumbering one would silently change every existing dataset.
STAGES = {"layout": 0, "appearance": 1, "lighting": 2, "ground": 3, "cameras": 4,
          "render": 5, "reconstruction": 6, "defects": 7}


def stream(seed: int, stage: str, *sub: int) -> np.random.Generator:
    """The generator for one stage of one sample (and optionally one item, e.g. a bar id)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(STAGES[stage], *sub)))
