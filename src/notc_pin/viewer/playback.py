"""3D playback of a result in the browser, on meshcat and ``pinocchio.visualize.MeshcatVisualizer``.

What is drawn:

- the *actual* arm, solid: the true robot (the nominal URDF changed by the run's perturbation, with
  its visual geometry stretched by :func:`notc_pin.models.robots.perturb_visual_model`, so the paper arm's
  links are 0.35 m / 0.30 m long, not the nominal 0.25 m / 0.15 m) at the logged joint angles q;
- the *desired* arm, a translucent green ghost: the same true geometry at the desired angles
  q_des, so the two differ only by the tracking error (same arm, desired pose);
- the end-effector paths as lines (actual dark red, desired green) and a readout of the simulated
  time ``t = 3.40 s`` that stays right whatever the playback speed. Meshcat's own panel
  (Animations > default) has play / pause / reset, a ``time`` slider in playback seconds
  (simulated seconds / speed) and ``timeScale``.

Two ways to look at it: :func:`export_html` writes one self-contained HTML file (meshcat's viewer
and three.js inlined, no network needed), :func:`serve` starts meshcat's server on localhost and
returns the URL to open. Nothing here opens a browser. ``notc-pin view`` calls :func:`view_command`.

Any fixed-base URDF with visual geometry works (meshes through ``package://`` paths are looked up
in the folders above the URDF and in ``ROS_PACKAGE_PATH``), so n-DOF robots play unchanged.
"""

from __future__ import annotations

import base64
import contextlib
import io
import math
import os
import re
import sys
import threading
import time as _time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from notc_pin.errors import ConfigError, check_positive
from notc_pin.models import (
    Perturbation,
    RobotModel,
    apply_perturbation,
    load_urdf,
    perturb_visual_model,
)
from notc_pin.sim.results import Result, _atomic_write_text

DEFAULT_FPS = 25.0
MAX_FPS = 240.0
GHOST_RGBA = (0.1, 0.75, 0.3, 0.35)
ACTUAL_PATH_COLOR = 0xB01010
DESIRED_PATH_COLOR = 0x1A9A40
READOUT_COLOR = (20, 20, 20)
CAMERA_FOV_DEG = 75.0  # meshcat's default perspective camera (vertical field of view)

# Scene paths (under meshcat's root "/meshcat").
ACTUAL_ROOT = "notc_pin/actual"
GHOST_ROOT = "notc_pin/desired"
PATHS_ROOT = "notc_pin/paths"
READOUT_ROOT = "notc_pin/time"

__all__ = [
    "DEFAULT_FPS",
    "Frames",
    "ViewerRobot",
    "build_scene",
    "end_effector_path",
    "export_html",
    "frames",
    "geometry_transforms",
    "html_commands",
    "playback_html",
    "serve",
    "shutdown",
    "view_command",
    "viewer_robot",
]


def _meshcat():
    """Import meshcat (its server module warns about a pyzmq deprecation on import: hidden)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat
        import meshcat.animation
        import meshcat.geometry
    return meshcat


# --------------------------------------------------------------------------------------------
# robot and frames
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ViewerRobot:
    """The robot as the viewer draws it.

    Attributes:
        name: robot name.
        model: true kinematics (the nominal model with the run's perturbation applied).
        visual_model: true visual geometry (placements and extents follow the true links).
        ghost_model: the moving part of ``visual_model`` for the translucent desired arm. Meshes
            are drawn from the triangles Pinocchio loaded (one colour, compact binary, any
            format), not from their files; their ``meshScale`` is the stretch left to apply on
            top of the URDF scale already in those triangles.
        end_effector_frame: frame whose origin is drawn as the end-effector path.
    """

    name: str
    model: pin.Model
    visual_model: pin.GeometryModel
    ghost_model: pin.GeometryModel
    end_effector_frame: str


def _package_dirs(urdf: Path) -> list[str]:
    """Folders searched for ``package://`` meshes: the URDF's ancestors and ROS_PACKAGE_PATH."""
    dirs = [str(p) for p in urdf.resolve().parents]
    dirs += [d for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
    return dirs


def _resolve_urdf(raw: object) -> Path:
    if not isinstance(raw, str) or not raw:
        raise ConfigError(f"the result's robot config has no URDF path (urdf = {raw!r})")
    path = Path(raw)
    candidates = [path] if path.is_absolute() else [Path.cwd() / path]
    for c in candidates:
        if c.is_file():
            return c
    raise ConfigError(
        f"URDF {raw} named by the result's config was not found "
        f"(looked at {', '.join(str(c) for c in candidates)})"
    )


def _load_nominal(urdf: Path) -> RobotModel:
    dirs = _package_dirs(urdf)
    robot = load_urdf(urdf, package_dirs=dirs)
    if robot.visual_model is None:  # load_urdf hides why: ask Pinocchio again for the reason
        try:
            pin.buildGeomFromUrdf(
                robot.model, str(urdf), pin.GeometryType.VISUAL, package_dirs=dirs
            )
            reason = "unknown reason"
        except Exception as exc:
            reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ConfigError(
            f"URDF {urdf}: its visual geometry could not be loaded ({reason}); meshes given as "
            "package:// paths are looked up in the folders above the URDF and in ROS_PACKAGE_PATH"
        )
    return robot


def viewer_robot(
    result: Result | None = None,
    robot: RobotModel | None = None,
    perturbation: Perturbation | None = None,
) -> ViewerRobot:
    """The true robot and its visual geometry, for drawing ``result``.

    Args:
        result: a run; its ``config["scenario"]["robot"]`` names the URDF and the perturbation.
        robot: the nominal robot (as loaded by :func:`notc_pin.models.robots.load_urdf`, with visuals);
            rebuilt from the result's config when None.
        perturbation: nominal -> true; taken from the result's config when None (none if the
            config has none).

    Raises:
        ConfigError: no robot in the config, URDF missing, no visual geometry, bad perturbation.
    """
    cfg = None
    if result is not None:
        scenario = result.config.get("scenario")
        cfg = scenario.get("robot") if isinstance(scenario, dict) else None
    if robot is None:
        if not isinstance(cfg, dict):
            raise ConfigError(
                "the result has no robot configuration (config['scenario']['robot'] with the "
                "URDF path); pass robot= explicitly"
            )
        robot = _load_nominal(_resolve_urdf(cfg.get("urdf")))
    if robot.visual_model is None:
        raise ConfigError(
            f"robot {robot.name} has no visual geometry (load it with with_visuals=True and its "
            "meshes' package_dirs)"
        )
    if robot.visual_model.ngeoms == 0:
        raise ConfigError(f"robot {robot.name} has no <visual> geometry to draw")
    if perturbation is None:
        raw = cfg.get("perturbation", {}) if isinstance(cfg, dict) else {}
        perturbation = Perturbation.from_dict(raw or {})
    model = apply_perturbation(robot.model, perturbation)
    visual = perturb_visual_model(robot.visual_model, robot.model, perturbation)
    ee = robot.end_effector_frame or model.frames[len(model.frames) - 1].name
    return ViewerRobot(robot.name, model, visual, _ghost_model(visual, robot.visual_model), ee)


def _ghost_model(visual: pin.GeometryModel, nominal: pin.GeometryModel) -> pin.GeometryModel:
    """Moving geometries of ``visual``, meshes switched to the triangles Pinocchio loaded.

    A mesh file keeps its own materials (a .dae may have several), which a translucent colour
    cannot override; the loaded triangles take the ghost's material. Coal already applied the
    URDF's mesh scale to them, so only the stretch true / nominal remains as ``meshScale``.
    """
    try:
        import coal

        bvh_types = (coal.BVHModelBase,)
    except ImportError:  # Pinocchio without Coal: keep the files
        bvh_types = ()
    scale0 = {g.name: np.asarray(g.meshScale, dtype=float) for g in nominal.geometryObjects}
    ghost = pin.GeometryModel()
    for g in visual.geometryObjects:
        if g.parentJoint == 0:
            continue
        c = g.copy()
        if bvh_types and isinstance(c.geometry, bvh_types):
            c.meshPath = ""
            base = scale0.get(c.name, np.ones(3))
            c.meshScale = np.asarray(c.meshScale, dtype=float) / np.where(base == 0, 1.0, base)
        ghost.addGeometryObject(c)
    return ghost


@dataclass(frozen=True)
class Frames:
    """The logged samples the animation shows.

    Attributes:
        time: sample times [s], shape (K,), about 1/fps apart; rows of the log, not interpolated.
        index: their row numbers in the result.
        q: measured joint angles [rad] at those rows, shape (K, nv), exactly as logged.
        q_des: desired joint angles [rad], shape (K, nv), or None if the result has none.
    """

    time: np.ndarray
    index: np.ndarray
    q: np.ndarray
    q_des: np.ndarray | None


def _check_fps(fps: float) -> float:
    fps = check_positive("fps [frames/s]", fps)
    if fps > MAX_FPS:
        raise ConfigError(f"fps [frames/s] must be <= {MAX_FPS:g}, got {fps:g}")
    return fps


def frames(result: Result, fps: float = DEFAULT_FPS) -> Frames:
    """Pick the logged samples nearest to t0 + k / fps [s], k = 0, 1, ..., plus the last sample.

    A run that diverged is shown up to its last finite sample. Raises ConfigError if the result
    has no ``q`` signal, or no finite sample.
    """
    fps = _check_fps(fps)
    if "q" not in result:
        raise ConfigError(
            f"the result has no 'q' signal to play; signals: {sorted(result.signals)}"
        )
    t = result.time
    q = np.asarray(result["q"], dtype=float)
    if q.ndim == 1:
        q = q[:, None]
    q_des = None
    if "q_des" in result:
        q_des = np.asarray(result["q_des"], dtype=float).reshape(q.shape)
    ok = np.isfinite(t) & np.all(np.isfinite(q), axis=1)
    if q_des is not None:
        ok &= np.all(np.isfinite(q_des), axis=1)
    n = int(np.argmin(ok)) if not ok.all() else t.size  # up to the first bad sample
    if n == 0:
        raise ConfigError("the result has no finite sample of q to play")
    t = t[:n]
    count = int(math.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    targets = t[0] + np.arange(count) / fps
    idx = np.clip(np.searchsorted(t, targets), 1, max(n - 1, 1))
    if n > 1:
        left = idx - 1
        idx = np.where(np.abs(t[left] - targets) <= np.abs(t[idx] - targets), left, idx)
    else:
        idx = np.zeros(1, dtype=int)
    idx = np.unique(np.append(idx, n - 1))
    return Frames(
        time=t[idx].copy(),
        index=idx,
        q=q[idx].copy(),
        q_des=None if q_des is None else q_des[idx].copy(),
    )


def _configuration(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """Joint angles [rad] (length nv) -> Pinocchio configuration (continuous joints use cos/sin)."""
    if model.nq == model.nv:
        return np.asarray(q, dtype=float)
    return pin.integrate(model, pin.neutral(model), np.asarray(q, dtype=float))


def geometry_transforms(robot: ViewerRobot, q: np.ndarray) -> dict[str, np.ndarray]:
    """World pose (4x4, m) of every visual geometry of the true robot at joint angles q [rad].

    The meshcat node of each geometry gets exactly this transform (without its meshScale).
    """
    data = robot.model.createData()
    gdata = robot.visual_model.createData()
    pin.forwardKinematics(robot.model, data, _configuration(robot.model, q))
    pin.updateGeometryPlacements(robot.model, data, robot.visual_model, gdata)
    return {
        g.name: np.asarray(gdata.oMg[k].homogeneous)
        for k, g in enumerate(robot.visual_model.geometryObjects)
    }


def end_effector_path(robot: ViewerRobot, qs: np.ndarray) -> np.ndarray:
    """End-effector frame origins [m], shape (K, 3), of the true robot at each row of qs [rad]."""
    fid = robot.model.getFrameId(robot.end_effector_frame)
    data = robot.model.createData()
    out = np.empty((len(qs), 3))
    for k, q in enumerate(qs):
        pin.framesForwardKinematics(robot.model, data, _configuration(robot.model, q))
        out[k] = data.oMf[fid].translation
    return out


# --------------------------------------------------------------------------------------------
# a meshcat scene without a server (for the HTML file)
# --------------------------------------------------------------------------------------------
class _SceneRecorder:
    """Stands in for meshcat's ViewerWindow: keeps the scene the way meshcat's server does.

    meshcat's ``static_html()`` asks a running server for its scene; this records the same
    msgpack commands locally and writes the same kind of page (meshcat's viewer script inlined),
    so exporting needs no server or port. Unlike meshcat's page, which starts one asynchronous
    ``fetch`` per command, the commands are applied in order (a node's object before its
    properties, the animation last).
    """

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()
        self.animation: bytes | None = None
        self.web_url = None

    def send(self, command) -> None:
        import umsgpack
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        packed = umsgpack.packb(data)
        path = [p for p in data["path"].split("/") if p]
        kind = data["type"]
        if kind == "set_animation":
            self.animation = packed
            return
        node = find_node(self.tree, path)
        if kind == "set_object":
            node.object = packed
            node.properties = []
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()

    def get_image(self):  # pinocchio checks that the window can capture images
        raise NotImplementedError("no browser is attached to an exported scene")

    def html(self, title: str = "notc-pin playback") -> str:
        from meshcat.servers.tree import walk

        blobs: list[bytes] = []
        for node in walk(self.tree):
            if node.object is not None:
                blobs.append(node.object)
            blobs.extend(node.properties)
            if node.transform is not None:
                blobs.append(node.transform)
        if self.animation is not None:
            blobs.append(self.animation)  # last: every animated node exists by then
        commands = ",\n".join('"' + base64.b64encode(b).decode("ascii") + '"' for b in blobs)
        import meshcat

        js_path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
        try:
            main_js = js_path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(f"meshcat's viewer script {js_path} cannot be read: {exc}") from None
        return _HTML_TEMPLATE.format(title=title, mainminjs=main_js, commands=commands)


_HTML_TEMPLATE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title></head>
<body>
<div id="meshcat-pane"></div>
<script>
{mainminjs}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  // meshcat commands (msgpack, base64), applied in order: a node's object before its properties
  var commands = [
{commands}
  ];
  for (var k = 0; k < commands.length; k++) {{
    var s = atob(commands[k]), a = new Uint8Array(s.length);
    for (var i = 0; i < s.length; i++) a[i] = s.charCodeAt(i);
    viewer.handle_command_bytearray(a);
  }}
}})();
</script>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style>
<script id="embedded-json"></script>
</body>
</html>
"""


def html_commands(text: str) -> list[dict]:
    """The meshcat commands (decoded msgpack dicts, in order) of a page written by this module.

    For tests and inspection: e.g. the ``set_animation`` command holds every key frame.
    """
    import umsgpack

    m = re.search(r"var commands = \[(.*?)\];", text, flags=re.S)
    if m is None:
        raise ConfigError("not a notc-pin playback page: no meshcat command list found")
    blobs = re.findall(r'"([A-Za-z0-9+/=]*)"', m.group(1))
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


# --------------------------------------------------------------------------------------------
# scene building (shared by the HTML file and the live server)
# --------------------------------------------------------------------------------------------
def _load_geometry(vis, robot: ViewerRobot, visual_model, root: str) -> None:
    """Load the visual geometry as pinocchio's MeshcatVisualizer does (URDF colours, meshes)."""
    from pinocchio.visualize import MeshcatVisualizer

    viz = MeshcatVisualizer(robot.model, None, visual_model)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no get_image" and similar notes are not for the user
        viz.initViewer(viewer=vis)
        viz.loadViewerModel(rootNodeName=root)


def _load_ghost(vis, robot: ViewerRobot) -> None:
    """Load ``robot.ghost_model`` in one translucent colour, drawn behind coincident surfaces.

    The material's polygon offset pushes the ghost's depth slightly back: where the desired arm
    coincides with the actual one the solid arm keeps its colours, and the ghost shows where
    they differ.
    """
    import meshcat.geometry as mg
    from pinocchio.visualize import MeshcatVisualizer
    from pinocchio.visualize import meshcat_visualizer as mv

    viz = MeshcatVisualizer(robot.model, None, robot.ghost_model)
    r, g, b, alpha = GHOST_RGBA
    for geom in robot.ghost_model.geometryObjects:
        obj = None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                if getattr(mv, "WITH_COAL", False) and isinstance(geom.geometry, mv.coal.ShapeBase):
                    obj = viz.loadPrimitive(geom)
                elif getattr(mv, "WITH_COAL", False) and isinstance(
                    geom.geometry, mv.coal.BVHModelBase
                ):
                    obj = mv.loadMesh(geom.geometry)
                elif mv.hasMeshFileInfo(geom):
                    obj = viz.loadMeshFromFile(geom)
            except Exception:  # unsupported shapes are simply not drawn, as pinocchio does
                obj = None
        if obj is None or isinstance(obj, mv.DaeMeshGeometry):
            continue  # a .dae file keeps its own materials: no ghost for it
        node = vis[_node(GHOST_ROOT, geom.name)]
        if isinstance(obj, mg.Object):
            node.set_object(obj)
            continue
        material = mg.MeshLambertMaterial(
            color=int(r * 255) * 65536 + int(g * 255) * 256 + int(b * 255),
            transparent=True,
            opacity=alpha,
            polygonOffset=True,
            polygonOffsetFactor=2.0,
            polygonOffsetUnits=2.0,
        )
        node.set_object(obj, material)


def _node(root: str, name: str) -> str:
    return f"{root}/visuals/{name}"


def _scale_matrix(scale) -> np.ndarray:
    return np.diag(np.append(np.asarray(scale, dtype=float), 1.0))


def _camera(vis, points: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """Frame the swept points [m] (world z up) with meshcat's default camera.

    meshcat's orbit controls look at the scene origin, so the robot's content (under
    ``/meshcat/notc_pin``), meshcat's axes and floor grid are shifted by -center; the camera is
    placed at ``view * distance`` from the origin. Returns the center [m] (world coordinates),
    the radius [m] framed and the unit vector from the center toward the camera.
    """
    lo, hi = points.min(axis=0), points.max(axis=0)
    center = 0.5 * (lo + hi)
    radius = max(float(np.max(np.linalg.norm(points - center, axis=1))), 0.05)
    centered = points - points.mean(axis=0)
    _, sv, vt = np.linalg.svd(centered, full_matrices=False)
    prefer = np.array([0.3, -1.0, 0.5])
    if sv.size == 3 and sv[2] < 0.05 * max(sv[0], 1e-12):  # the robot moves in a plane
        view = vt[2] if vt[2] @ prefer >= 0 else -vt[2]
        if abs(view[2]) < 0.9:  # look slightly from above for depth
            view = view + np.array([0.0, 0.0, 0.25])
    else:
        view = np.array([0.8, -1.2, 0.7])
    view = view / np.linalg.norm(view)
    dist = 1.2 * radius / math.tan(math.radians(CAMERA_FOV_DEG) / 2)
    shift = np.eye(4)
    shift[:3, 3] = -center
    vis["notc_pin"].set_transform(shift)
    vis["/Axes"].set_transform(shift)
    grid = np.eye(4)
    grid[2, 3] = float(lo[2] - center[2]) - 0.02  # the floor grid under the robot, not through it
    vis["/Grid"].set_transform(grid)
    # the camera sits in a frame rotated to three.js's y-up: local (x, y, z) = world (x, -z, y)
    offset = view * dist
    vis["/Cameras/default/rotated/<object>"].set_property(
        "position", [float(offset[0]), float(offset[2]), float(-offset[1])]
    )
    vis["/Background"].set_property("top_color", [0.98, 0.98, 0.98])
    vis["/Background"].set_property("bottom_color", [0.82, 0.84, 0.86])
    return center, radius, view


def _glyph_png(text: str, height_px: int = 64) -> tuple[bytes, float]:
    """A PNG of ``text`` (dark on transparent) and its width / height ratio."""
    from PIL import Image, ImageDraw, ImageFont

    try:
        font = ImageFont.load_default(size=int(height_px * 0.8))
    except TypeError:  # Pillow < 10.1
        font = ImageFont.load_default()
    box = font.getbbox("0123456789.ts=" if text == "" else text)
    width = max(8, int(box[2] - box[0]) + 4) if text.strip() else height_px // 3
    img = Image.new("RGBA", (width, height_px), (255, 255, 255, 0))
    draw = ImageDraw.Draw(img)
    ref = font.getbbox("0123456789")
    y = (height_px - (ref[3] - ref[1])) / 2 - ref[1]
    draw.text((2 - box[0], y), text, font=font, fill=(*READOUT_COLOR, 255))
    buf = io.BytesIO()
    img.save(buf, format="PNG", optimize=True)
    return buf.getvalue(), width / height_px


def _readout_digits(t: float, slots: int) -> list[int]:
    """Digits of t [s] with two decimals: ``slots`` integer digits (leading zeros -1: blank)."""
    cents = int(round(max(t, 0.0) * 100.0))
    digits = [(cents // 10 ** (slots + 1 - k)) % 10 for k in range(slots + 2)]
    for k in range(slots - 1):  # blank the leading zeros, keep the units digit
        if digits[k] != 0:
            break
        digits[k] = -1
    return digits


def _time_readout(vis, anim, key_times: np.ndarray, sim_times: np.ndarray, place) -> None:
    """Text ``t = 12.34 s`` (simulated time) above the robot, facing the initial camera.

    One textured plane per glyph; for each digit position ten planes, of which the animation
    shows one (boolean ``visible`` tracks, keyed only where the digit changes), so the readout
    is right at any playback speed. ``place`` is what :func:`_camera` returns.
    """
    import meshcat.geometry as mg

    center, radius, view = place
    right = np.cross([0.0, 0.0, 1.0], view)
    if np.linalg.norm(right) < 1e-6:  # looking straight down
        right = np.array([1.0, 0.0, 0.0])
    right = right / np.linalg.norm(right)
    up = np.cross(view, right)
    height = 0.1 * radius
    origin = center - right * radius + up * (radius + 0.6 * height)  # above the robot, left
    normal = np.cross(right, up)
    t_max = float(np.max(sim_times))
    slots = max(1, len(str(int(t_max + 0.005))))
    layout: list[tuple[str, list[str]]] = [("prefix", ["t ="])]
    for k in range(slots):
        layout.append((f"d{k}", [str(d) for d in range(10)]))
    layout.append(("point", ["."]))
    layout += [
        (f"d{slots}", [str(d) for d in range(10)]),
        (f"d{slots + 1}", [str(d) for d in range(10)]),
    ]
    layout.append(("unit", ["s"]))
    pngs = {}
    x = 0.0
    digit_width = _glyph_png("0")[1] * height
    for slot, texts in layout:
        width = None
        for text in texts:
            if text not in pngs:
                pngs[text] = _glyph_png(text)
            data, ratio = pngs[text]
            w = digit_width if slot.startswith("d") else ratio * height
            width = w if width is None else max(width, w)
            pose = np.eye(4)
            pose[:3, 0], pose[:3, 1], pose[:3, 2] = right, up, normal
            pose[:3, 3] = origin + right * (x + w / 2)
            node = vis[f"{READOUT_ROOT}/{slot}/{text}"]
            material = mg.MeshBasicMaterial(  # front faces only: no mirrored back face
                map=mg.ImageTexture(image=mg.PngImage(data)), transparent=True, side=0
            )
            node.set_object(mg.Box([w, height, 1e-4]), material)
            node.set_transform(pose)
        x += (width or 0.0) + (0.25 * height if slot in ("prefix", f"d{slots + 1}") else 0.0)
    # visibility tracks: for each digit position, the plane of the digit shown at each key
    shown = np.array([_readout_digits(t, slots) for t in sim_times])  # (K, slots + 2)
    for pos in range(slots + 2):
        seq = shown[:, pos]
        for d in range(10):
            node = f"{READOUT_ROOT}/d{pos}/{d}"
            vis_now = seq == d
            vis[node].set_property("visible", bool(vis_now[0]))
            changes = np.flatnonzero(np.diff(vis_now.astype(int)) != 0) + 1
            keys = [0, *changes.tolist()]
            for k in keys:
                with anim.at_frame(vis, float(key_times[k])) as frame:
                    frame[node].set_property("visible", "boolean", bool(vis_now[k]))


def build_scene(
    vis,
    robot: ViewerRobot,
    fr: Frames,
    speed: float = 1.0,
    readout: bool = True,
):
    """Load the arm, its ghost, the paths and the time readout into ``vis``; return the animation.

    Key frame times are playback seconds (simulated time since the first frame / speed); the
    meshcat animation is returned, not yet sent (``vis.set_animation(anim)`` plays it).
    """
    import meshcat.geometry as mg
    from meshcat.animation import Animation

    speed = check_positive("speed [-]", speed)
    nv = robot.model.nv
    if fr.q.shape[1] != nv:
        raise ConfigError(
            f"the result has {fr.q.shape[1]} joint angles per sample, robot {robot.name} has "
            f"{nv} joints"
        )
    vm = robot.visual_model
    moving = [g for g in vm.geometryObjects if g.parentJoint != 0]
    _load_geometry(vis, robot, vm, ACTUAL_ROOT)
    has_ghost = fr.q_des is not None and robot.ghost_model.ngeoms > 0
    if has_ghost:
        _load_ghost(vis, robot)
    scales = {
        ACTUAL_ROOT: {g.name: np.asarray(g.meshScale, dtype=float) for g in vm.geometryObjects},
        GHOST_ROOT: {
            g.name: np.asarray(g.meshScale, dtype=float) for g in robot.ghost_model.geometryObjects
        },
    }
    anim = Animation(default_framerate=1.0)
    key_times = (fr.time - fr.time[0]) / speed
    pts = []
    poses0 = {}
    sets = [(ACTUAL_ROOT, fr.q)] + ([(GHOST_ROOT, fr.q_des)] if has_ghost else [])
    for root, qs in sets:
        for k, q in enumerate(qs):
            poses = geometry_transforms(robot, q)
            pts.extend(T[:3, 3] for T in poses.values())
            if k == 0:
                poses0[root] = poses
            with anim.at_frame(vis, float(key_times[k])) as frame:
                for g in moving:
                    frame[_node(root, g.name)].set_transform(poses[g.name])
    # static transforms: the fixed base, and every moving part's first pose with its meshScale
    # (the animation drives position and quaternion only; the scale stays as set here)
    for root, poses in poses0.items():
        for name, scale in scales[root].items():
            vis[_node(root, name)].set_transform(poses[name] @ _scale_matrix(scale))
    ee = end_effector_path(robot, fr.q)
    pts.extend(ee)
    paths = [("actual", ee, ACTUAL_PATH_COLOR)]
    if fr.q_des is not None:
        ee_des = end_effector_path(robot, fr.q_des)
        paths.append(("desired", ee_des, DESIRED_PATH_COLOR))
        pts.extend(ee_des)
    for name, p, color in paths:
        vis[f"{PATHS_ROOT}/{name}"].set_object(
            mg.Line(
                mg.PointsGeometry(np.ascontiguousarray(p.T, dtype=np.float32)),
                mg.LineBasicMaterial(color=color, linewidth=2),
            )
        )
    place = _camera(vis, np.asarray(pts))
    if readout:
        _time_readout(vis, anim, key_times, fr.time, place)
    return anim


def _as_result(result: Result | str | os.PathLike) -> Result:
    if isinstance(result, Result):
        return result
    return Result.load(result)


def playback_html(
    result: Result | str | os.PathLike,
    robot: RobotModel | None = None,
    fps: float = DEFAULT_FPS,
    speed: float = 1.0,
) -> str:
    """The self-contained HTML page of the playback (see :func:`export_html`)."""
    res = _as_result(result)
    speed = check_positive("speed [-]", speed)
    vr = viewer_robot(res, robot)
    fr = frames(res, fps)
    meshcat = _meshcat()

    vis = meshcat.Visualizer(window=_SceneRecorder())
    anim = build_scene(vis, vr, fr, speed)
    vis.set_animation(anim, play=True, repetitions=1)
    name = res.config.get("scenario", {}).get("name", vr.name) if res.config else vr.name
    return vis.window.html(title=f"notc-pin playback: {name}")


def export_html(
    result: Result | str | os.PathLike,
    path: str | os.PathLike,
    robot: RobotModel | None = None,
    fps: float = DEFAULT_FPS,
    speed: float = 1.0,
) -> Path:
    """Write one self-contained HTML file that plays ``result`` (no network needed to open it).

    Args:
        result: a Result, or the path of its CSV (the JSON beside it names the robot).
        path: the HTML file to write (atomically: a temporary file renamed into place).
        robot: the nominal robot; rebuilt from the result's config when None.
        fps: animation frames per simulated second [1/s] (logged samples are picked, not
            interpolated; the browser interpolates between them). 25 keeps the 10 s paper run
            at 1.2 MB, 0.85 MB of it meshcat's viewer script; meshes add
            about 1.3 x their file size (base64) plus their triangles for the ghost.
        speed: playback speed [-], 1 = real time, 0.5 = half speed.

    Returns:
        the path written.
    """
    text = playback_html(result, robot, fps, speed)
    out = Path(path)
    try:
        _atomic_write_text(out, text)
    except OSError as exc:
        raise ConfigError(f"cannot write the HTML playback {out}: {exc}") from None
    return out


# --------------------------------------------------------------------------------------------
# live viewer
# --------------------------------------------------------------------------------------------
_LIVE: dict[str, object] = {}  # web URL -> meshcat.Visualizer started by serve()
_DEFAULT_WEB_PORT = 7000  # where meshcat's server starts looking for a free port
ZMQ_PROBE_TIMEOUT_S = 3.0  # [s] wait for a server given by zmq_url to answer


def _probe_zmq(zmq_url: str) -> None:
    """Raise ConfigError unless a meshcat server answers at zmq_url within ZMQ_PROBE_TIMEOUT_S.

    meshcat's own client would wait forever for a server that is not there.
    """
    import zmq

    timeout_s = ZMQ_PROBE_TIMEOUT_S
    ctx = zmq.Context.instance()
    sock = ctx.socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    try:
        sock.connect(zmq_url)
        sock.send(b"url")
        if not sock.poll(int(timeout_s * 1000)):
            raise ConfigError(
                f"no meshcat server answers at {zmq_url}; start one with `meshcat-server`, or "
                "leave zmq_url unset to start one here"
            )
        sock.recv()
    except zmq.ZMQError as exc:
        raise ConfigError(f"cannot reach a meshcat server at {zmq_url}: {exc}") from None
    finally:
        sock.close()


def _drain(stream) -> None:
    with contextlib.suppress(Exception):
        for _ in iter(stream.readline, b""):
            pass


def _port_of(url: str) -> int | None:
    m = re.match(r"^[a-z]+://[^/:]+:(\d+)", url)
    return int(m.group(1)) if m else None


def serve(
    result: Result | str | os.PathLike,
    speed: float = 1.0,
    fps: float = DEFAULT_FPS,
    zmq_url: str | None = None,
    robot: RobotModel | None = None,
    log=None,
) -> str:
    """Show ``result`` in a live meshcat viewer on localhost, play it, and return the URL to open.

    Without ``zmq_url``, meshcat's server is started as a child process (stopped at exit or by
    :func:`shutdown`); it listens on 127.0.0.1, taking the first free web port from 7000 and
    ZeroMQ port from 6000 (a busy port is skipped, never an error: ``log`` is told, and the
    returned URL has the port in use). With ``zmq_url`` (e.g. ``tcp://127.0.0.1:6000``), an
    already running ``meshcat-server`` is used; ConfigError if none answers there.
    Nothing opens a browser. The animation restarts whenever a browser connects.

    Args:
        log: called with one-line notes (default: print to stderr).
    """
    log = log or (lambda msg: print(msg, file=sys.stderr))
    res = _as_result(result)
    speed = check_positive("speed [-]", speed)
    vr = viewer_robot(res, robot)
    fr = frames(res, fps)
    meshcat = _meshcat()

    if zmq_url is not None:
        _probe_zmq(zmq_url)
    captured = io.StringIO()
    try:
        with contextlib.redirect_stdout(captured):  # meshcat prints its own URL banner
            vis = meshcat.Visualizer(zmq_url=zmq_url)
    except Exception as exc:
        details = " ".join(captured.getvalue().split())[-300:]
        raise ConfigError(
            f"the meshcat server could not start ({exc}); {details or 'no output'}"
        ) from None
    proc = getattr(vis.window, "server_proc", None)
    if proc is not None:  # meshcat never reads its server's pipes again: keep them from filling
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                threading.Thread(target=_drain, args=(stream,), daemon=True).start()
    url = vis.url()
    port = _port_of(url)
    if zmq_url is None and port is not None and port != _DEFAULT_WEB_PORT:
        log(
            f"note: port {_DEFAULT_WEB_PORT} is taken (another viewer running?); "
            f"this viewer uses port {port}"
        )
    try:
        vis["notc_pin"].delete()
        anim = build_scene(vis, vr, fr, speed)
        vis.set_animation(anim, play=True, repetitions=1)
    except BaseException:
        _stop(vis)
        raise
    _LIVE[url] = vis
    return url


def _stop(vis) -> None:
    proc = getattr(vis.window, "server_proc", None)
    if proc is not None and proc.poll() is None:
        proc.kill()
        proc.wait()
    with contextlib.suppress(Exception):
        vis.window.zmq_socket.close(linger=0)


def shutdown(url: str | None = None) -> None:
    """Stop the live viewer serving ``url`` (all those started by :func:`serve` if None)."""
    for key in [url] if url is not None else list(_LIVE):
        vis = _LIVE.pop(key, None)
        if vis is not None:
            _stop(vis)


def view_command(result_path: str, html: str | None, speed: float, fps: float) -> int:
    """``notc-pin view RESULT [--html FILE] [--speed X] [--fps N]``.

    With ``html``: write the self-contained playback there and print its path. Without: start a
    live viewer on localhost, print the URL to open, play, and wait until Ctrl-C (no browser is
    opened). Returns 0; bad input raises ConfigError (one line, for the CLI).
    """
    speed = check_positive("--speed [-]", speed)
    fps = _check_fps(fps)
    if html is not None:
        out = export_html(result_path, html, fps=fps, speed=speed)
        size = out.stat().st_size / 1e6
        print(f"wrote {out} ({size:.1f} MB): open it in a browser, no network needed")
        return 0
    url = serve(result_path, speed=speed, fps=fps)
    print(f"meshcat viewer: open {url} in a browser (Ctrl-C to stop)", flush=True)
    try:
        while True:
            _time.sleep(1.0)
    except KeyboardInterrupt:
        print("viewer stopped", file=sys.stderr)
    finally:
        shutdown(url)
    return 0
