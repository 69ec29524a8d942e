"""The calibration target: one AprilTag (tag36h11) printed on a white board.

The tag image comes from OpenCV's ArUco module (`cv2.aruco.generateImageMarker` with
`DICT_APRILTAG_36h11`): a black square of 8 x 8 cells (the 6 x 6 data bits inside a one-cell
black border), here surrounded by a white margin. The tag size s is the side of the black square,
the AprilTag convention and what `cv2.aruco` detects as the four corners.

The tag frame T: origin at the centre of the black square on the printed surface, x to the right
of the printed image, y up, z out of the board (towards a viewer who reads the tag). In T the
corners are, in cv2.aruco's order (top-left, top-right, bottom-right, bottom-left) and as
`cv2.SOLVEPNP_IPPE_SQUARE` wants them:

    p_TQ = [(-s/2, s/2, 0), (s/2, s/2, 0), (s/2, -s/2, 0), (-s/2, -s/2, 0)].

The board model (`write_board_model`) is an SDFormat file with one body whose frame is T: a
textured OBJ box (the PNG on its top face, at z = 0; white sides) for rendering and a box for
collision. Drake's RenderEngineVtk shows the OBJ's `map_Kd` texture in the colour image. The
default tag's files are committed in models/ (`models/apriltag_board.*`); other tags are
generated into a cache at first use (`board_sdf`).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from bestview_drake.io.atomic import atomic_path, write_text_atomic
from bestview_drake.paths import MODELS_DIR

#: The cells across the black square of a tag36h11 marker (6 data cells + 2 border cells).
TAG_CELLS = 8
BOARD_STEM = "apriltag_board"


@dataclass(frozen=True)
class TagSpec:
    """One printed AprilTag.

    Fields:
        tag_id: the tag36h11 id (0 to 586).
        size_m: side of the black square, metres.
        margin_cells: white margin around the black square, in cells (a cell is size_m / 8).
        cell_px: texture pixels per cell.
        thickness_m: board thickness, metres.
    """

    tag_id: int = 0
    size_m: float = 0.08
    margin_cells: int = 2
    cell_px: int = 16
    thickness_m: float = 0.005

    @property
    def board_side_m(self) -> float:
        """The side of the square board (tag plus margin), metres."""
        return self.size_m * (TAG_CELLS + 2 * self.margin_cells) / TAG_CELLS


def aruco_dictionary():
    """cv2.aruco's tag36h11 dictionary."""
    import cv2

    return cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)


def tag_corners(size_m: float) -> np.ndarray:
    """p_TQ: the (4, 3) corners of the black square in the tag frame T, metres, in cv2.aruco's order."""
    h = 0.5 * size_m
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def tag_image(spec: TagSpec) -> np.ndarray:
    """The printed board as a (N, N) uint8 grey image: the tag (black square) inside its white margin.

    N = (8 + 2 margin_cells) * cell_px; the black square's edges fall on pixel boundaries.
    """
    import cv2

    if not 0 <= spec.tag_id < aruco_dictionary().bytesList.shape[0]:
        raise ValueError(f"tag_id must be a tag36h11 id in [0, 586], got {spec.tag_id}")
    marker = cv2.aruco.generateImageMarker(aruco_dictionary(), spec.tag_id, TAG_CELLS * spec.cell_px, borderBits=1)
    margin = spec.margin_cells * spec.cell_px
    return np.pad(marker, margin, constant_values=255)


def board_obj_text(spec: TagSpec, mtl_name: str) -> str:
    """The OBJ text of the board: a box of side board_side_m whose top face (z = 0) carries the texture.

    The texture coordinate (0, 0) is the image's bottom-left corner (OBJ convention), so the image's
    top row is at y = +side/2. The sides and bottom map to a white texel of the margin.
    """
    a, t = 0.5 * spec.board_side_m, spec.thickness_m
    corners = [(-a, -a), (a, -a), (a, a), (-a, a)]
    lines = [f"# AprilTag tag36h11 id {spec.tag_id}, black square {spec.size_m} m, board {spec.board_side_m} m",
             f"mtllib {mtl_name}", "usemtl board"]
    lines += [f"v {x:.9g} {y:.9g} 0" for x, y in corners]
    lines += [f"v {x:.9g} {y:.9g} {-t:.9g}" for x, y in corners]
    lines += ["vt 0 0", "vt 1 0", "vt 1 1", "vt 0 1", f"vt {0.5 / (TAG_CELLS + 2 * spec.margin_cells):.9g} 0.02"]
    lines += ["vn 0 0 1", "vn 0 0 -1", "vn 0 -1 0", "vn 1 0 0", "vn 0 1 0", "vn -1 0 0"]
    lines += ["f 1/1/1 2/2/1 3/3/1", "f 1/1/1 3/3/1 4/4/1", "f 5/5/2 7/5/2 6/5/2", "f 5/5/2 8/5/2 7/5/2"]
    for side in range(4):  # -y, +x, +y, -x faces; outward normals 3..6
        i, j = side + 1, (side + 1) % 4 + 1
        n = side + 3
        lines += [f"f {i}/5/{n} {i + 4}/5/{n} {j + 4}/5/{n}", f"f {i}/5/{n} {j + 4}/5/{n} {j}/5/{n}"]
    return "\n".join(lines) + "\n"


def board_sdf_text(spec: TagSpec, obj_name: str) -> str:
    """The SDFormat text of the board: one link whose frame is the tag frame T."""
    side, t = spec.board_side_m, spec.thickness_m
    mass = 0.7 * side * side * t * 1000.0  # cardboard-like, 700 kg/m^3
    ixx = mass * (side * side + t * t) / 12.0
    izz = mass * side * side / 6.0
    return f"""<?xml version="1.0"?>
<!--
  Calibration board: AprilTag tag36h11 id {spec.tag_id}, black square {spec.size_m} m, on a white
  board {side:.9g} m square and {t} m thick. Generated by bestview_drake/calibration/target.py
  (write_board_model); do not edit by hand.
  The link frame is the tag frame T: origin at the tag centre on the printed face, x right and y up
  in the printed image, z out of the face.
-->
<sdf version="1.9">
  <model name="{BOARD_STEM}">
    <link name="{BOARD_STEM}">
      <inertial>
        <pose>0 0 {-t / 2:.9g} 0 0 0</pose>
        <mass>{mass:.6g}</mass>
        <inertia>
          <ixx>{ixx:.6g}</ixx>
          <iyy>{ixx:.6g}</iyy>
          <izz>{izz:.6g}</izz>
          <ixy>0</ixy>
          <ixz>0</ixz>
          <iyz>0</iyz>
        </inertia>
      </inertial>
      <visual name="board">
        <geometry>
          <mesh>
            <uri>{obj_name}</uri>
          </mesh>
        </geometry>
      </visual>
      <collision name="board">
        <pose>0 0 {-t / 2:.9g} 0 0 0</pose>
        <geometry>
          <box>
            <size>{side:.9g} {side:.9g} {t:.9g}</size>
          </box>
        </geometry>
      </collision>
    </link>
  </model>
</sdf>
"""


def write_board_model(spec: TagSpec, directory: Path, stem: str = BOARD_STEM) -> Path:
    """Writes `{stem}.sdf`, `.obj`, `.mtl` and `.png` of the board into directory; returns the SDF.

    Each file is written atomically, the PNG last but one and the SDF last, so an SDF that exists
    names complete files.
    """
    import cv2

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    with atomic_path(directory / f"{stem}.png") as tmp:
        if not cv2.imwrite(str(tmp), tag_image(spec)):
            raise OSError(f"could not write {directory / f'{stem}.png'}")
    write_text_atomic(
        directory / f"{stem}.mtl",
        f"# AprilTag board texture\nnewmtl board\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nillum 1\nmap_Kd {stem}.png\n",
    )
    write_text_atomic(directory / f"{stem}.obj", board_obj_text(spec, f"{stem}.mtl"))
    return write_text_atomic(directory / f"{stem}.sdf", board_sdf_text(spec, f"{stem}.obj"))


def board_sdf(spec: TagSpec, cache_dir: Path) -> Path:
    """The SDF of the board of `spec`: the committed models/apriltag_board.sdf for the default tag,
    else a model generated into cache_dir/apriltag/<key>/ at first use."""
    if spec == TagSpec():
        return MODELS_DIR / f"{BOARD_STEM}.sdf"
    key = hashlib.sha256(json.dumps(asdict(spec), sort_keys=True).encode()).hexdigest()[:16]
    sdf = Path(cache_dir) / "apriltag" / key / f"{BOARD_STEM}.sdf"
    return sdf if sdf.is_file() else write_board_model(spec, sdf.parent)
