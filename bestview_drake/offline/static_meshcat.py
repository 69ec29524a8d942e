"""A Meshcat scene written as one self-contained HTML page, with no server.

`StaticMeshcat` records the drawing commands that `offline/meshcat_view.py` gives a Drake
`Meshcat` (`SetObject` of a point cloud, `SetLineSegments`, `SetCameraPose`, `SetProperty`; and
`SetPolyline`, a line strip Drake's Meshcat has no call for) and
`draw_illustration` draws a station's illustration geometry as Drake's `MeshcatVisualizer` does.
`StaticHtml` packs the commands as Meshcat's messages (msgpack, the three.js JSON of meshcat-python's
geometry classes) into Drake's own viewer page (`share/drake/geometry/meshcat.html` with its
`meshcat.js` inlined, the server connection replaced by the commands, as `Meshcat::StaticHtml`
does), plus an HTML legend. So `bestview plan` writes scene.html without opening a port.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

import numpy as np
import umsgpack
from meshcat import geometry as g
from meshcat.commands import SetObject, SetProperty, SetTransform
from meshcat.path import Path as MeshcatPath
from pydrake.geometry import Box, Capsule, Convex, Cylinder, Ellipsoid, GeometrySet, Mesh, Role, Sphere

_DRAKE_GEOMETRY = Path(__import__("pydrake").__file__).parent / "share" / "drake" / "geometry"
_BLOCK_BEGIN, _BLOCK_END = "<!-- CONNECTION BLOCK BEGIN -->", "<!-- CONNECTION BLOCK END -->"


def _path(path: str) -> MeshcatPath:
    return MeshcatPath(tuple(p for p in path.split("/") if p))


def _hex(rgba) -> int:
    r, gr, b = (int(round(255 * float(np.clip(c, 0.0, 1.0)))) for c in rgba[:3])
    return (r << 16) | (gr << 8) | b


def _rgba(color) -> tuple[float, float, float, float]:
    """An Rgba or a sequence of 3 or 4 floats as (r, g, b, a)."""
    if hasattr(color, "r"):
        return color.r(), color.g(), color.b(), color.a()
    color = [float(c) for c in color]
    return (*color[:3], color[3] if len(color) > 3 else 1.0)


class _MeshFile(g.Geometry):
    """An OBJ file's text as Meshcat's `_meshfile_geometry`."""

    def __init__(self, text: str):
        super().__init__()
        self.text = text

    def lower(self, object_data):
        return {"uuid": self.uuid, "type": "_meshfile_geometry", "format": "obj", "data": self.text}


class StaticMeshcat:
    """The subset of `pydrake.geometry.Meshcat` the plan's drawing uses, recorded for `StaticHtml`."""

    def __init__(self):
        self._commands: list[dict] = []
        self._mesh_text: dict[str, str] = {}
        # Meshcat's grid and axes say nothing about the plan (seen from the side the grid is a grey
        # fan, the axes an orange and a cyan segment from the robot's base): hidden.
        self.SetProperty("/Grid", "visible", False)
        self.SetProperty("/Axes", "visible", False)

    def SetProperty(self, path: str, key: str, value) -> None:
        self._commands.append(SetProperty(key, value, _path(path)).lower())

    def SetTransform(self, path: str, X) -> None:
        """X: a RigidTransform or a (4, 4) matrix (scale allowed)."""
        matrix = np.asarray(X.GetAsMatrix4() if hasattr(X, "GetAsMatrix4") else X, dtype=float)
        self._commands.append(SetTransform(matrix, _path(path)).lower())

    def SetObject(self, path: str, cloud, point_size: float = 0.001, rgba=(0.9, 0.9, 0.9, 1.0)) -> None:
        """A pydrake PointCloud: its RGB where it has them, else `rgba`; squares `point_size` m."""
        xyz = np.asarray(cloud.xyzs(), dtype=np.float32)
        if cloud.has_rgbs():
            color = np.asarray(cloud.rgbs(), dtype=np.float32) / 255.0
        else:
            color = np.repeat(np.asarray(_rgba(rgba)[:3], dtype=np.float32)[:, None], xyz.shape[1], axis=1)
        points = g.Points(g.PointsGeometry(xyz, color), _PointsMaterial(point_size))
        self._commands.append(SetObject(points, path=_path(path)).lower())

    def SetLineSegments(self, path: str, start, end, line_width: float = 1.0, rgba=(0.1, 0.1, 0.9, 1.0)) -> None:
        """Segments from the columns of `start` to those of `end` (3, N), metres."""
        start, end = np.asarray(start, dtype=np.float32), np.asarray(end, dtype=np.float32)
        vertices = np.empty((3, 2 * start.shape[1]), dtype=np.float32)
        vertices[:, 0::2], vertices[:, 1::2] = start, end
        material = g.LineBasicMaterial(color=_hex(_rgba(rgba)), linewidth=line_width)
        self._commands.append(SetObject(g.LineSegments(g.PointsGeometry(vertices), material), path=_path(path)).lower())

    def SetPolyline(self, path: str, points, line_width: float = 1.0, rgba=(0.1, 0.1, 0.9, 1.0)) -> None:
        """One line through the columns of `points` (3, K), metres, in order (a three.js `Line`:
        K vertices, K - 1 segments)."""
        vertices = np.asarray(points, dtype=np.float32)
        material = g.LineBasicMaterial(color=_hex(_rgba(rgba)), linewidth=line_width)
        self._commands.append(SetObject(g.Line(g.PointsGeometry(vertices), material), path=_path(path)).lower())

    def SetCameraPose(self, camera_in_world, target_in_world) -> None:
        """The viewer's camera at `camera_in_world` looking at `target_in_world` (3,), as Drake's."""
        def rotated(p):  # the camera's parent frame is turned +90 deg about x (three.js is y-up)
            p = np.asarray(p, dtype=float)
            return [float(p[0]), float(p[2]), float(-p[1])]

        self.SetTransform("/Cameras/default", np.eye(4))
        self.SetProperty("/Cameras/default/rotated/<object>", "position", rotated(camera_in_world))
        self._commands.append({"type": "set_target", "value": rotated(target_in_world)})

    def draw_illustration(self, scene_graph, scene_graph_context, prefix: str = "/drake/visualizer") -> int:
        """Every illustration geometry of `scene_graph` at its pose in the context; returns how many.

        Meshes and convex shapes are sent as their OBJ text (Drake's converted OBJs), boxes,
        spheres and cylinders as three.js primitives, capsules as cylinders; colours are the
        geometries' illustration `phong/diffuse`.
        """
        query = scene_graph.get_query_output_port().Eval(scene_graph_context)
        inspector = query.inspector()
        ids = inspector.GetGeometryIds(GeometrySet(inspector.GetAllFrameIds()), Role.kIllustration)
        for gid in ids:
            props = inspector.GetIllustrationProperties(gid)
            rgba = _rgba(props.GetPropertyOrDefault("phong", "diffuse", _Rgba(0.9, 0.9, 0.9, 1.0)))
            shape = inspector.GetShape(gid)
            X = query.GetPoseInWorld(gid).GetAsMatrix4()
            geometry, X_shape = self._geometry(shape)
            if geometry is None:
                continue
            material = g.MeshPhongMaterial(color=_hex(rgba), opacity=rgba[3])
            path = f"{prefix}/{inspector.GetName(gid).replace('/', '_').replace('::', '/')}_{gid.get_value()}"
            self._commands.append(SetObject(geometry, material, _path(path)).lower())
            self.SetTransform(path, X @ X_shape)
        return len(ids)

    def _geometry(self, shape):
        """(meshcat geometry, (4, 4) transform of it in the geometry frame) of a Drake shape."""
        I = np.eye(4)
        if isinstance(shape, (Mesh, Convex)):
            file = str(shape.source().path())
            if Path(file).suffix.lower() != ".obj":
                return None, I
            if file not in self._mesh_text:
                self._mesh_text[file] = Path(file).read_text(errors="replace")
            return _MeshFile(self._mesh_text[file]), np.diag([*shape.scale3(), 1.0])
        if isinstance(shape, Box):
            return g.Box([shape.width(), shape.depth(), shape.height()]), I
        if isinstance(shape, Sphere):
            return g.Sphere(shape.radius()), I
        if isinstance(shape, Ellipsoid):
            return g.Sphere(1.0), np.diag([shape.a(), shape.b(), shape.c(), 1.0])
        if isinstance(shape, (Cylinder, Capsule)):
            length = shape.length() + (2 * shape.radius() if isinstance(shape, Capsule) else 0.0)
            X = np.eye(4)
            X[1:3, 1:3] = [[0.0, -1.0], [1.0, 0.0]]  # three.js cylinders run along y; Drake's along z
            return g.Cylinder(length, shape.radius()), X
        return None, I

    def StaticHtml(self, legend_html: str = "") -> str:
        """The page: Drake's viewer with meshcat.js inlined, the commands, and `legend_html` (an
        HTML fragment placed top left over the scene)."""
        commands = "\n".join(
            f'viewer.handle_command_bytearray(Uint8Array.from(atob("{base64.b64encode(umsgpack.packb(c)).decode()}"), '
            "ch => ch.charCodeAt(0)));" for c in self._commands)
        page = viewer_page(commands, legend_html)
        return page.replace('<div id="status-message">\n    No connection to server.\n  </div>', "")


def viewer_page(connection_js: str | None = None, body_html: str = "", ws_url: str | None = None) -> str:
    """Drake's Meshcat viewer page with its meshcat.js inlined (one file that opens anywhere).

    Args:
        connection_js: JavaScript in place of the page's server connection (the recorded
            commands of a static scene); None keeps the connection.
        body_html: an HTML fragment added at the end of the body.
        ws_url: with the connection kept, the server's websocket URL (the page is then a file,
            not served by Meshcat: `ws://localhost:7000`).
    """
    page = (_DRAKE_GEOMETRY / "meshcat.html").read_text()
    script = (_DRAKE_GEOMETRY / "meshcat.js").read_text().replace("</script", "<\\/script")
    page = page.replace('<script type="text/javascript" src="meshcat.js"></script>',
                        f'<script type="text/javascript">{script}</script>', 1)
    if connection_js is not None:
        begin, end = page.index(_BLOCK_BEGIN), page.index(_BLOCK_END) + len(_BLOCK_END)
        page = page[:begin] + connection_js + "\n" + page[end:]
    elif ws_url is not None:
        page = page.replace("url = location.toString();", f"url = {ws_url!r};", 1)
    if body_html:
        page = page.replace("</body>", f"{body_html}\n</body>", 1)
    return page


class _PointsMaterial(g.Material):
    """Points coloured per vertex, `size` metres (meshcat-python's PointsMaterial has no vertex colours)."""

    def __init__(self, size: float):
        super().__init__()
        self.size = size

    def lower(self, object_data):
        return {"uuid": self.uuid, "type": "PointsMaterial", "color": 0xFFFFFF, "size": self.size,
                "vertexColors": 2}


def _Rgba(r, gr, b, a):
    from pydrake.geometry import Rgba

    return Rgba(r, gr, b, a)


def legend(items: list[tuple[str, str]], title: str, note: str = "") -> str:
    """The legend as an HTML fragment (`<div id="legend">`): (CSS background, text) per item."""
    rows = "".join(f'<div class="legend-item"><span class="swatch" style="background:{swatch}"></span>'
                   f"{html.escape(text)}</div>" for swatch, text in items)
    note_html = f'<div class="legend-note">{html.escape(note)}</div>' if note else ""
    return (
        '<div id="legend"><div class="legend-title">' + html.escape(title) + "</div>" + rows + note_html + "</div>"
        "<style>#legend{position:fixed;left:12px;top:12px;max-width:360px;background:rgba(255,255,255,0.92);"
        "border:1px solid #888;border-radius:4px;padding:8px 10px;font:13px sans-serif;color:#111;z-index:10}"
        ".legend-title{font-weight:bold;margin-bottom:4px}.legend-item{display:flex;align-items:center;"
        "margin:3px 0}.swatch{display:inline-block;width:34px;height:12px;margin-right:8px;border:1px solid #555;"
        "flex:none}.legend-note{margin-top:6px;color:#444;font-size:12px}</style>"
    )
