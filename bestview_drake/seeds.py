"""Seeds: the random generator of one image's noise, the same whether the image was rendered now
or read back from a file (the depth sensor's effects, the calibration's corner noise)."""

import zlib

import numpy as np

from bestview_drake.errors import BestviewError


def rng_for_image(seed: int, image: np.ndarray, draw: int = 0) -> np.random.Generator:
    """A generator seeded by `seed` (a non-negative integer) and the image's bytes (dtype
    included): one seed gives different, reproducible noise for different images. `draw` > 0
    gives the same image another, reproducible noise (draw 0 is the seed's own)."""
    # The buffer of a C-contiguous array holds the bytes of tobytes(), without the copy.
    entropy = [check_seed(seed), zlib.crc32(np.ascontiguousarray(image))]
    return np.random.default_rng(entropy + [check_seed(draw)] if draw else entropy)


def check_seed(seed: int) -> int:
    """Returns seed as an int; raises BestviewError unless it is a non-negative integer."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise BestviewError(f"seed: expected a non-negative integer, got {seed!r}")
    return int(seed)
