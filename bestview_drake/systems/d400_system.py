"""A LeafSystem that applies the D400 depth effects to a rendered depth image."""

import logging

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.sensors import CameraInfo, ImageDepth32F

from bestview_drake.errors import BestviewError
from bestview_drake.sensing.d400 import (
    D400Effects, apply_d400_effects, check_seed, rng_for_image)

logger = logging.getLogger(__name__)


class D400DepthEffects(LeafSystem):
    """Turns the ideal `depth_image` of an RgbdSensor into a D400-like `depth_image`.

    The noise is a function of the seed and of the input image (see `rng_for_image`), so the
    system is stateless and an output is reproducible from its input alone. Its one numeric
    parameter, the noise draw k (default 0; `set_noise_draw`), gives the same image a fresh,
    reproducible noise for k > 0 (the planner re-scores a view so: `offline.rescore`).

    Args:
        camera_info: intrinsics and size of the depth image.
        effects: the D400 effects and sensor parameters; effects.fx_px should be
            camera_info.focal_x().
        seed: non-negative base seed of the noise.
    """

    def __init__(self, camera_info: CameraInfo, effects: D400Effects, seed: int):
        super().__init__()
        if not np.isclose(effects.fx_px, camera_info.focal_x(), rtol=0.01):
            logger.warning("D400 effects use fx_px=%.1f but the depth camera has focal_x=%.1f",
                           effects.fx_px, camera_info.focal_x())
        self._K = camera_info.intrinsic_matrix()
        self._size = (camera_info.width(), camera_info.height())
        self._effects = effects
        self._seed = check_seed(seed)
        self.DeclareNumericParameter(BasicVector([0.0]))  # the noise draw
        model = AbstractValue.Make(ImageDepth32F(*self._size))
        self._depth_in = self.DeclareAbstractInputPort("depth_image", model)
        self._depth_out = self.DeclareAbstractOutputPort(
            "depth_image", lambda: AbstractValue.Make(ImageDepth32F(*self._size)), self._calc)

    def _calc(self, context, output):
        image = self._depth_in.Eval(context)
        if (image.width(), image.height()) != self._size:
            raise BestviewError(f"D400DepthEffects: expected a {self._size[0]}x{self._size[1]} "
                                f"depth image, got {image.width()}x{image.height()}")
        depth_m = image.data[:, :, 0]
        # Written straight into the output image's (H, W, 1) buffer, which the cache keeps from one
        # evaluation to the next: no new image and no copy.
        out = output.get_mutable_value().mutable_data[:, :, 0]  # A view, C-contiguous.
        draw = int(context.get_numeric_parameter(0).GetAtIndex(0))
        rng = rng_for_image(self._seed, depth_m, draw)
        apply_d400_effects(depth_m, self._K, self._effects, rng, out=out)

    def set_noise_draw(self, context, draw: int) -> None:
        """Sets the noise draw (an integer >= 0; 0: the seed's own noise) in this system's context."""
        context.get_mutable_numeric_parameter(0).SetAtIndex(0, float(check_seed(draw)))
