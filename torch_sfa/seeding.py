"""Seeds and generators: the one place that turns a seed into a ``torch.Generator``.

Every random draw in torch_sfa goes through an explicit generator, so a seeded call repeats
exactly on the CPU. ``seed=None`` means fresh OS entropy (not reproducible, on purpose).
``derive_seed`` turns one experiment seed into independent seeds per purpose.
"""

from __future__ import annotations

import zlib

import numpy as np
import torch


def seeded_generator(seed: int | None, device: torch.device | str = "cpu") -> torch.Generator:
    """A generator on ``device``: seeded with ``seed``, or from fresh entropy when None."""
    generator = torch.Generator(device=device)
    if seed is None:
        generator.seed()
    else:
        generator.manual_seed(int(seed))
    return generator


def derive_seed(seed: int, *tags: int | str) -> int:
    """A deterministic 31-bit seed for one purpose (e.g. ``derive_seed(0, "rollout", 7)``)."""
    words = [int(seed)] + [t if isinstance(t, int) else zlib.crc32(t.encode()) for t in tags]
    return int(np.random.SeedSequence(words).generate_state(1, np.uint32)[0] >> np.uint32(1))
