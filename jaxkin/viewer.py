"""A 3D viewer in the browser: the robot, joint sliders and a live IK gizmo, served by viser.

    viewer = jaxkin.viewer.Viewer(jaxkin.robots.panda(), port=8080)   # prints the URL
    viewer.set_target(T_world_target)     # IK from the current q; sliders and scene follow
    viewer.q                              # (num_joints,) the configuration shown
    viewer.close()

or from a shell: ``jaxkin view panda`` / ``jaxkin view arm.urdf`` / ``jaxkin view scene.xml``.
It needs the optional extra ``pip install 'jaxkin[viewer]'`` (viser and trimesh), imported
when a `Viewer` is made; this module itself imports without them.

What the page shows:

* the robot at the configuration `Viewer.q`, posed by one jitted all-link FK call per
  update. Links are drawn from their URDF ``<visual>`` elements when the robot came from a
  URDF file (`Viewer.from_file`): meshes that trimesh can load, and boxes, cylinders and
  spheres as such. Any link left without geometry (a bundled robot, an MJCF file, a mesh file
  that is missing) is drawn as capsules from its origin to its children's origins, with a ball
  at each joint;
* one slider per coordinate of q (within the joint limits; continuous joints and unbounded
  coordinates over [-pi, pi]);
* a transform gizmo at the tip link (`Robot.tip_link`, or `link=`): dragging it runs
  `jaxkin.solve_ik` warm-started from the current q (one compiled solve of fixed shape, a few
  Levenberg-Marquardt iterations, no restarts); the result moves the robot and the sliders.
  Moving a slider moves the gizmo back onto the tip. Drags that arrive while a solve runs are
  coalesced: only the newest pose is solved next;
* overlays, each behind a checkbox: link frames; the linear velocity manipulability ellipsoid
  of the tip (world axes; semi-axes `ELLIPSOID_SCALE` times the singular values of the
  linear rows of the world-aligned Jacobian, in m per rad/s; MR 5.4); a cloud of tip
  positions at configurations sampled by `jaxkin.workspace.sample_configurations`; and
  collision spheres given per link (`set_collision_spheres`).

Everything the page does is reachable from Python (`set_q`, `set_target`, `show`), so scripts
and tests drive the same code path as the browser.
"""

from __future__ import annotations

import contextlib
import functools
import io
import sys
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.ik.solve import solve_ik
from jaxkin.kinematics import manipulability as manip
from jaxkin.kinematics.fk import forward_kinematics, link_pose
from jaxkin.kinematics.jacobian import jacobian
from jaxkin.lie.host import quat_wxyz as _wxyz
from jaxkin.lie.host import quat_wxyz_to_rotation as _matrix
from jaxkin.model.robot import Robot

__all__ = ["ELLIPSOID_SCALE", "IK_ITERATIONS", "INSTALL_HINT", "WORKSPACE_SAMPLES", "Viewer",
           "view"]

INSTALL_HINT = "the viewer needs viser and trimesh: pip install 'jaxkin[viewer]'"
# Levenberg-Marquardt iterations of one gizmo update. Warm-started from the previous solution
# a drag step converges in 2-4; an element stops iterating once within tolerance.
IK_ITERATIONS = 12
# Metres drawn per m/s of end-effector speed per rad/s of joint speed (ellipsoid semi-axes).
ELLIPSOID_SCALE = 0.2
WORKSPACE_SAMPLES = 4096
_POS_TOL, _ROT_TOL = 1e-5, 1e-4   # gizmo IK tolerances: metres, radians
_LINK_RGB = (120, 150, 200)
_CAPSULE_RGB = (230, 130, 50)
_SPHERE_RGB = (220, 40, 40)


def _viser():
    """(viser, trimesh), or an ImportError with the install hint."""
    try:
        import trimesh
        import viser
    except ImportError as e:
        raise ImportError(f"{INSTALL_HINT} ({e})") from None
    return viser, trimesh


# ---- the jitted kernels: one call per update -------------------------------------------------


def _scene_of(robot: Robot, q, link):
    """All-link poses and the tip's linear velocity ellipsoid at q."""
    Ts = forward_kinematics(robot, q)
    J = jacobian(robot, q, link, frame="world_aligned")
    e = manip.ellipsoid(J, "linear")
    return Ts, e.axes, e.lengths


@functools.partial(jax.jit, static_argnames="link")
def _pose_update(robot: Robot, q, *, link):
    return _scene_of(robot, q, link)


@functools.partial(jax.jit, static_argnames=("link", "iterations"))
def _ik_update(robot: Robot, target, q0, *, link, iterations):
    """Warm-started IK from q0 towards target (4, 4), then the scene at the solution."""
    r = solve_ik(robot, target, link, q0=q0, restarts=1, seed_pool=0, max_iters=iterations,
                 attempt_iters=iterations, pos_tol=_POS_TOL, rot_tol=_ROT_TOL)
    return (r.q, r.position_error, r.rotation_error, r.success), _scene_of(robot, r.q, link)


@functools.partial(jax.jit, static_argnames=("link", "num"))
def _workspace_points(robot: Robot, key, *, link, num):
    from jaxkin.workspace import sample_configurations

    qs = sample_configurations(robot, key, num)
    return link_pose(robot, qs, link)[..., :3, 3]


# ---- host-side geometry ----------------------------------------------------------------------


def _z_to(d) -> np.ndarray:
    """A rotation taking +z onto the unit vector d."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, d))
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    v = np.cross(z, d)
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def _slider_range(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """Slider bounds per coordinate: the limits, [-pi, pi] where continuous or unbounded."""
    lo = np.asarray(robot.lower, np.float64).copy()
    hi = np.asarray(robot.upper, np.float64).copy()
    free = ~(np.isfinite(lo) & np.isfinite(hi)) | np.asarray(robot.continuous, bool)
    lo[free], hi[free] = -np.pi, np.pi
    return lo, hi


def _home(robot: Robot) -> np.ndarray:
    """0 clipped into the limits (the mid-range where 0 is outside them)."""
    lo, hi = _slider_range(robot)
    q = np.clip(np.zeros(robot.num_joints), lo, hi)
    return np.where((lo > 0) | (hi < 0), 0.5 * (lo + hi), q)


def _check_spheres(robot: Robot, spheres) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    out = {}
    for link, (centres, radii) in dict(spheres or {}).items():
        c = np.asarray(centres, np.float64)
        r = np.asarray(radii, np.float64)
        if c.ndim != 2 or c.shape[-1] != 3 or r.shape != c.shape[:1]:
            raise ValueError(f"collision spheres of {link!r}: expected centres (k, 3) and radii "
                             f"(k,) in the link frame, got {c.shape} and {r.shape}")
        out[robot.link_index(link)] = (c, r)
    return out


class Viewer:
    """A robot in a viser scene with sliders, an IK gizmo and overlays (see the module doc).

    The server starts when the Viewer is made and serves until `close` (a Viewer is also a
    context manager). All methods may be called from any thread; page callbacks run on
    viser's threads and share one lock with them.

    Args:
        robot: the robot.
        port: TCP port of the page (0: any free port; `url` tells which).
        host: interface to listen on (default loopback only: the page is for this machine).
        link: the link the gizmo moves (default `robot.tip_link`).
        q: initial configuration (num_joints,) (default 0 within the limits).
        visuals: {link name: [jaxkin.model.urdf.LinkVisual, ...]} geometry drawn instead of
            capsules (`from_file` reads it from a URDF); links not in it get capsules.
        collision_spheres: {link name: (centres (k, 3), radii (k,))} in each link's frame,
            drawn behind the "collision spheres" checkbox (see `set_collision_spheres`).
        ik_iterations: Levenberg-Marquardt iterations of one gizmo update (static).
        verbose: print the URL (and notes on meshes that could not be drawn) on stderr.
    Raises:
        ImportError: viser or trimesh missing (with the install hint).
        KeyError: unknown link (with the closest names).
        ValueError: bad q or collision sphere shapes.
    """

    def __init__(self, robot: Robot, *, port: int = 8080, host: str = "127.0.0.1",
                 link: str | None = None, q=None, visuals: Mapping | None = None,
                 collision_spheres: Mapping | None = None, ik_iterations: int = IK_ITERATIONS,
                 verbose: bool = True) -> None:
        viser, self._trimesh = _viser()
        self.robot = robot
        self.link = robot.link_names[robot.link_index(robot.tip_link if link is None else link)]
        self._iterations = int(ik_iterations)
        self._verbose = verbose
        n = robot.num_joints
        self._q = _home(robot) if q is None else np.asarray(q, np.float64).reshape(-1)
        if self._q.shape != (n,):
            raise ValueError(f"q: expected ({n},) for {n} joint coordinates, got "
                             f"{np.shape(q)}")
        self._spheres = _check_spheres(robot, collision_spheres)
        self._lock = threading.RLock()
        self._busy = threading.Lock()
        self._pending: np.ndarray | None = None
        self._syncing = False
        self._workspace: np.ndarray | None = None
        self.update_seconds: list[float] = []  # wall time of each IK update, first included
        self.last_ik: dict = {}

        Ts, axes, lengths = (np.asarray(x, np.float64) for x in self._poses(self._q))
        with _quiet(not verbose):  # viser prints a banner with the URL on stdout
            self._server = viser.ViserServer(host=host, port=port, verbose=False)
        self._server.gui.configure_theme(show_share_button=False)  # no public share links
        self.host, self.port = host, self._server.get_port()
        self._scene = self._server.scene
        self._scene.set_up_direction("+z")
        # Shadows and image-based lighting cost most of a frame in software WebGL.
        self._scene.configure_default_lights(True, cast_shadow=False)
        self._scene.configure_environment_map(None)
        self._place_camera(Ts)
        self._scene.add_grid("/grid", width=4.0, height=4.0, cell_size=0.1, section_size=0.5,
                             cell_color=(220, 220, 220), section_color=(190, 190, 190),
                             plane="xy", position=(0.0, 0.0, 0.0))
        self._build_robot(Ts, dict(visuals or {}))
        self._build_overlays(Ts, axes, lengths)
        self._build_gui()
        self._draw(Ts, axes, lengths)
        if verbose:
            print(f"jaxkin viewer: {robot.name} at {self.url}", file=sys.stderr, flush=True)

    # ---- construction --------------------------------------------------------------------

    @classmethod
    def from_file(cls, path, **kwargs) -> Viewer:
        """A Viewer of a URDF or MJCF file (`jaxkin.model.mjcf.load_robot_file`).

        A URDF's visual geometry is drawn where its mesh files exist and trimesh can load
        them; every other link (all of an MJCF's) as capsules.
        """
        from jaxkin.model.mjcf import load_robot_file
        from jaxkin.model.urdf import link_visuals

        robot = load_robot_file(path)
        visuals = {}
        if _is_urdf(path):
            try:
                visuals = link_visuals(path)
            except ValueError as e:
                print(f"jaxkin viewer: capsules only: {e}", file=sys.stderr)
        return cls(robot, visuals=visuals, **kwargs)

    def _poses(self, q):
        return _pose_update(self.robot, jnp.asarray(q, self.robot.dtype), link=self.link)

    def _place_camera(self, Ts: np.ndarray) -> None:
        p = Ts[:, :3, 3]
        centre = 0.5 * (p.min(axis=0) + p.max(axis=0))
        extent = max(float(np.max(np.linalg.norm(p - p[0], axis=-1))), 0.3)
        self._extent = extent
        cam = self._server.initial_camera
        cam.look_at = tuple(centre)
        cam.position = tuple(centre + 1.7 * extent * np.array([1.0, 0.8, 0.6]))

    def _build_robot(self, Ts: np.ndarray, visuals: dict) -> None:
        robot, scene = self.robot, self._scene
        self._root = scene.add_frame("/robot", show_axes=False)
        self._frames = [scene.add_frame(f"/robot/L{i}", show_axes=False)
                        for i in range(robot.num_links)]
        drawn = set()
        for name, items in visuals.items():
            if name not in robot.link_names:
                continue
            i = robot.link_names.index(name)
            for k, v in enumerate(items):
                if self._add_visual(f"/robot/L{i}/v{k}", v):
                    drawn.add(i)
        self._drawn_links = drawn
        self._radius = float(np.clip(0.03 * self._extent, 0.008, 0.06))
        # Capsules: each link without geometry, from its origin to each child's origin.
        self._segments = [(p, i) for i, p in enumerate(robot.link_parent)
                          if p >= 0 and p not in drawn]
        self._segment_vec: dict[int, np.ndarray] = {}
        balls = {p for p, _ in self._segments} | {i for _, i in self._segments}
        for i in sorted(balls - drawn):
            scene.add_icosphere(f"/robot/L{i}/joint", radius=1.25 * self._radius,
                                color=_CAPSULE_RGB, subdivisions=2)
        self._update_capsules(Ts)

    def _add_visual(self, name: str, v) -> bool:
        scene, trimesh = self._scene, self._trimesh
        rgb = _LINK_RGB if v.rgba is None else tuple(int(255 * c) for c in v.rgba[:3])
        pose = {"position": tuple(v.T_link_visual[:3, 3]),
                "wxyz": tuple(_wxyz(v.T_link_visual[:3, :3]))}
        if v.kind == "box":
            scene.add_box(name, color=rgb, dimensions=tuple(v.size), **pose)
        elif v.kind == "cylinder":
            scene.add_cylinder(name, radius=float(v.size[0]), height=float(v.size[1]),
                               color=rgb, **pose)
        elif v.kind == "sphere":
            scene.add_icosphere(name, radius=float(v.size[0]), color=rgb, **pose)
        else:
            if v.filename is None or not Path(v.filename).is_file():
                self._note(f"mesh {v.filename} not found; capsules instead")
                return False
            try:
                mesh = trimesh.load(v.filename, force="mesh")
            except Exception as e:  # trimesh raises many kinds for unreadable files
                self._note(f"mesh {v.filename} not loaded ({e!r}); capsules instead")
                return False
            if len(getattr(mesh, "faces", ())) == 0:
                self._note(f"mesh {v.filename} is empty; capsules instead")
                return False
            mesh.apply_scale(v.size)
            if v.rgba is not None or not mesh.visual.defined:
                scene.add_mesh_simple(name, np.asarray(mesh.vertices), np.asarray(mesh.faces),
                                      color=rgb, **pose)
            else:
                scene.add_mesh_trimesh(name, mesh, **pose)
        return True

    def _note(self, text: str) -> None:
        if self._verbose:
            print(f"jaxkin viewer: {text}", file=sys.stderr)

    def _update_capsules(self, Ts: np.ndarray) -> None:
        """(Re)build the capsule of each segment whose length or direction changed
        (prismatic and other translating joints); revolute chains are built once."""
        trimesh = self._trimesh
        for p, i in self._segments:
            d = np.linalg.solve(Ts[p], Ts[i][:, 3])[:3]  # child origin in the parent frame
            old = self._segment_vec.get(i)
            if old is not None and np.linalg.norm(d - old) < 1e-4:
                continue
            self._segment_vec[i] = d
            name = f"/robot/L{p}/capsule{i}"
            length = float(np.linalg.norm(d))
            if length < 1e-6:
                if old is not None:
                    self._scene.remove_by_name(name)
                continue
            mesh = trimesh.creation.capsule(height=length, radius=self._radius, count=[12, 12])
            R = _z_to(d / length)
            vertices = np.asarray(mesh.vertices) @ R.T + 0.5 * d
            self._scene.add_mesh_simple(name, vertices, np.asarray(mesh.faces),
                                        color=_CAPSULE_RGB)

    def _build_overlays(self, Ts, axes, lengths) -> None:
        scene, robot = self._scene, self.robot
        size = 0.15 * self._extent
        self._axes = [scene.add_frame(f"/robot/L{i}/axes", axes_length=size,
                                      axes_radius=0.04 * size, visible=False)
                      for i in range(robot.num_links)]
        self._ellipsoid = scene.add_icosphere("/ellipsoid", radius=1.0, color=(60, 180, 90),
                                              opacity=0.5, subdivisions=3, visible=False)
        self._cloud = None
        self._sphere_nodes: list = []
        self._draw_spheres(False)
        tip = robot.link_index(self.link)
        self._gizmo = scene.add_transform_controls(
            "/ik_target", scale=max(0.25 * self._extent, 0.1), position=tuple(Ts[tip, :3, 3]),
            wxyz=tuple(_wxyz(Ts[tip, :3, :3])))
        self._gizmo.on_update(self._on_gizmo)

    def _draw_spheres(self, visible: bool) -> None:
        for node in self._sphere_nodes:
            node.remove()
        self._sphere_nodes = []
        for i, (c, r) in self._spheres.items():
            for k in range(len(r)):
                self._sphere_nodes.append(self._scene.add_icosphere(
                    f"/robot/L{i}/sphere{k}", radius=float(r[k]), color=_SPHERE_RGB,
                    opacity=0.4, subdivisions=2, position=tuple(c[k]), visible=visible))

    def _build_gui(self) -> None:
        gui, robot = self._server.gui, self.robot
        lo, hi = _slider_range(robot)
        self._sliders = []
        with gui.add_folder("Joints"):
            for k, name in enumerate(robot.joint_names):
                step = float(max((hi[k] - lo[k]) / 1000.0, 1e-6))
                s = gui.add_slider(name, min=float(lo[k]), max=float(hi[k]), step=step,
                                   initial_value=float(np.clip(self._q[k], lo[k], hi[k])))
                s.on_update(functools.partial(self._on_slider, k))
                self._sliders.append(s)
        with gui.add_folder("Show"):
            self._checks = {
                "robot": gui.add_checkbox("robot", True),
                "frames": gui.add_checkbox("link frames", False),
                "ellipsoid": gui.add_checkbox("manipulability ellipsoid", False),
                "workspace": gui.add_checkbox("workspace points", False),
                "spheres": gui.add_checkbox("collision spheres", False,
                                            disabled=not self._spheres),
            }
        for key, box in self._checks.items():
            box.on_update(functools.partial(self._on_check, key))
        self._status = gui.add_markdown(f"tip **{self.link}**; drag the gizmo to solve IK")

    # ---- updates ---------------------------------------------------------------------------

    def _draw(self, Ts, axes, lengths) -> None:
        """Move the links (and the ellipsoid) to poses Ts (n_links, 4, 4)."""
        with self._server.atomic():
            for frame, T in zip(self._frames, Ts, strict=True):
                frame.position = tuple(T[:3, 3])
                frame.wxyz = tuple(_wxyz(T[:3, :3]))
            self._update_capsules(Ts)
            tip = self.robot.link_index(self.link)
            V = axes if np.linalg.det(axes) > 0 else axes * np.array([1.0, 1.0, -1.0])
            self._ellipsoid.position = tuple(Ts[tip, :3, 3])
            self._ellipsoid.wxyz = tuple(_wxyz(V))
            self._ellipsoid.scale = tuple(np.maximum(ELLIPSOID_SCALE * lengths, 1e-4))
        self._Ts = Ts

    def _sync_sliders(self) -> None:
        lo, hi = _slider_range(self.robot)
        shown = _wrapped(self.robot, self._q)
        self._syncing = True
        try:
            for k, s in enumerate(self._sliders):
                s.value = float(np.clip(shown[k], lo[k], hi[k]))
        finally:
            self._syncing = False

    def _move_gizmo_to_tip(self) -> None:
        T = self._Ts[self.robot.link_index(self.link)]
        self._gizmo.position = tuple(T[:3, 3])
        self._gizmo.wxyz = tuple(_wxyz(T[:3, :3]))

    def _on_slider(self, k: int, _event) -> None:
        if self._syncing:
            return
        with self._lock:
            q = self._q.copy()
            q[k] = float(self._sliders[k].value)
            self._set(q)

    def _set(self, q) -> None:
        self._q = q
        self._draw(*(np.asarray(x, np.float64) for x in self._poses(q)))
        self._move_gizmo_to_tip()

    def _on_check(self, key: str, _event) -> None:
        self.show(**{key: bool(self._checks[key].value)})

    def _on_gizmo(self, event) -> None:
        g = event.target
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = _matrix(g.wxyz), np.asarray(g.position, np.float64)
        with self._lock:
            self._pending = T
        # Coalesce: whoever holds _busy solves the newest pending target until none is left.
        while self._busy.acquire(blocking=False):
            try:
                while True:
                    with self._lock:
                        T, self._pending = self._pending, None
                    if T is None:
                        break
                    self._solve(T)
            finally:
                self._busy.release()
            with self._lock:
                if self._pending is None:
                    return

    def _solve(self, T: np.ndarray) -> dict:
        """One compiled IK update from the current q towards T; draws and syncs the result."""
        t0 = time.perf_counter()
        with self._lock:
            dtype = self.robot.dtype
            (q, pos_err, rot_err, ok), scene = _ik_update(
                self.robot, jnp.asarray(T, dtype), jnp.asarray(self._q, dtype), link=self.link,
                iterations=self._iterations)
            self._q = np.asarray(q, np.float64)
            self._draw(*(np.asarray(x, np.float64) for x in scene))
            self._sync_sliders()
            seconds = time.perf_counter() - t0
            self.update_seconds.append(seconds)
            self.last_ik = {"success": bool(ok), "position_error": float(pos_err),
                            "rotation_error": float(rot_err), "seconds": seconds}
            self._status.content = (f"tip **{self.link}**: IK error {1e3 * float(pos_err):.2f} "
                                    f"mm, {np.degrees(float(rot_err)):.2f} deg "
                                    f"({1e3 * seconds:.0f} ms)")
        return self.last_ik

    # ---- the Python API --------------------------------------------------------------------

    @property
    def url(self) -> str:
        """The page's address, e.g. ``http://127.0.0.1:8080``."""
        host = "127.0.0.1" if self.host in ("0.0.0.0", "") else self.host
        return f"http://{host}:{self.port}"

    @property
    def q(self) -> np.ndarray:
        """(num_joints,) float64 copy of the configuration shown (continuous joints as solved)."""
        with self._lock:
            return self._q.copy()

    @property
    def slider_values(self) -> np.ndarray:
        """(num_joints,) the values the page's joint sliders show (continuous joints wrapped)."""
        with self._lock:
            return np.array([float(s.value) for s in self._sliders])

    @property
    def workspace_points(self) -> np.ndarray | None:
        """(WORKSPACE_SAMPLES, 3) tip positions of the workspace cloud, None until first shown."""
        return None if self._workspace is None else self._workspace.copy()

    @property
    def T_world_tip(self) -> np.ndarray:
        """(4, 4) pose of the gizmo's link at `q`, from the last FK update."""
        with self._lock:
            return self._Ts[self.robot.link_index(self.link)].copy()

    @property
    def target(self) -> np.ndarray:
        """(4, 4) pose of the gizmo (the IK target; the tip's pose after a slider move)."""
        T = np.eye(4)
        T[:3, :3] = _matrix(self._gizmo.wxyz)
        T[:3, 3] = np.asarray(self._gizmo.position, np.float64)
        return T

    def set_q(self, q) -> None:
        """Show configuration q (num_joints,): robot, sliders and gizmo (onto the tip) follow."""
        q = np.asarray(q, np.float64).reshape(-1)
        if q.shape != (self.robot.num_joints,):
            raise ValueError(f"q: expected ({self.robot.num_joints},) for "
                             f"{self.robot.num_joints} joint coordinates, got {q.shape}")
        with self._lock:
            self._set(q)
            self._sync_sliders()

    def set_target(self, T_world_target, *, max_updates: int = 5) -> dict:
        """Move the gizmo to a pose and solve IK for it, as a drag in the page does.

        Runs the same compiled update as the gizmo, warm-started from the current q, up to
        `max_updates` times until the tip is within tolerance (a far target may need more
        than one update's iterations).

        Args:
            T_world_target: (4, 4) target pose of the gizmo's link in the world.
            max_updates: >= 1 updates at most.
        Returns:
            {"success", "position_error" (m), "rotation_error" (rad), "seconds" (of the last
            update), "updates"}.
        """
        T = np.asarray(T_world_target, np.float64)
        if T.shape != (4, 4):
            raise ValueError(f"T_world_target: expected a (4, 4) pose, got {T.shape}")
        with self._busy:
            self._gizmo.position = tuple(T[:3, 3])
            self._gizmo.wxyz = tuple(_wxyz(T[:3, :3]))
            updates = 0
            while True:
                info = self._solve(T)
                updates += 1
                if info["success"] or updates >= max_updates:
                    break
        return {**info, "updates": updates}

    def show(self, *, robot: bool | None = None, frames: bool | None = None,
             ellipsoid: bool | None = None, workspace: bool | None = None,
             spheres: bool | None = None) -> None:
        """Turn parts of the scene on or off (the page's checkboxes follow); None: unchanged.

        The workspace cloud (`WORKSPACE_SAMPLES` tip positions at configurations uniform
        within the limits) is computed the first time it is shown.
        """
        with self._lock:
            wanted = {"robot": robot, "frames": frames, "ellipsoid": ellipsoid,
                      "workspace": workspace, "spheres": spheres}
            for key, on in wanted.items():
                if on is None:
                    continue
                self._syncing = True
                try:
                    self._checks[key].value = bool(on)
                finally:
                    self._syncing = False
                if key == "robot":
                    self._root.visible = bool(on)
                elif key == "frames":
                    for node in self._axes:
                        node.visible = bool(on)
                elif key == "ellipsoid":
                    self._ellipsoid.visible = bool(on)
                elif key == "workspace":
                    self._show_workspace(bool(on))
                else:
                    for node in self._sphere_nodes:
                        node.visible = bool(on)

    def _show_workspace(self, on: bool) -> None:
        if on and self._cloud is None:
            key = jax.random.PRNGKey(0)
            pts = np.asarray(_workspace_points(self.robot, key, link=self.link,
                                               num=WORKSPACE_SAMPLES), np.float32)
            self._workspace = pts
            z = pts[:, 2]
            t = (z - z.min()) / max(float(np.ptp(z)), 1e-9)
            colours = np.stack([40 + 200 * t, 120 + 0 * t, 230 - 200 * t], -1).astype(np.uint8)
            self._cloud = self._scene.add_point_cloud(
                "/workspace", pts, colours, point_size=0.01 * max(self._extent, 0.3))
        if self._cloud is not None:
            self._cloud.visible = on

    def set_collision_spheres(self, spheres: Mapping | None) -> None:
        """Draw collision spheres: {link name: (centres (k, 3), radii (k,))}, link frames.

        A hook for collision models: any source of per-link spheres fits (None clears them).
        They are shown when the "collision spheres" checkbox is on (`show(spheres=True)`).
        """
        with self._lock:
            self._spheres = _check_spheres(self.robot, spheres)
            visible = bool(self._checks["spheres"].value)
            self._checks["spheres"].disabled = not self._spheres
            self._draw_spheres(visible)

    def close(self) -> None:
        """Stop the server (the page disconnects)."""
        with _quiet(not self._verbose):
            self._server.stop()

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@contextlib.contextmanager
def _quiet(on: bool):
    """Silence stdout (viser's own messages) while on."""
    if not on:
        yield
        return
    with contextlib.redirect_stdout(io.StringIO()):
        yield


def _wrapped(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Continuous-joint angles wrapped to (-pi, pi] (what the sliders show)."""
    q = np.asarray(q, np.float64).copy()
    mask = np.asarray(robot.continuous, bool)
    q[mask] = q[mask] - 2 * np.pi * np.ceil((q[mask] - np.pi) / (2 * np.pi))
    return q


def _is_urdf(path) -> bool:
    """Whether load_robot_file reads this file as a URDF (its rule: not .mjcf/.mjb, and an
    .xml file only with a <robot> root)."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix in (".mjcf", ".mjb"):
        return False
    if suffix == ".xml":
        with open(p, "rb") as f:
            return b"<robot" in f.read(4096)
    return True


def view(source: Robot | str = "panda", *, port: int = 8080, host: str = "127.0.0.1",
         link: str | None = None, on_ready: Callable[[Viewer], None] | None = None) -> None:
    """Serve the viewer of a robot until interrupted (what ``jaxkin view`` runs).

    Args:
        source: a `Robot`, a bundled robot name or a URDF/MJCF path (`Viewer.from_file`).
        port, host, link: as for `Viewer`.
        on_ready: called with the Viewer once it serves (default: print its URL).
    """
    kwargs = {"port": port, "host": host, "link": link, "verbose": False}
    if isinstance(source, Robot):
        viewer = Viewer(source, **kwargs)
    elif source.endswith((".urdf", ".xml", ".mjcf", ".mjb")) or Path(source).is_file():
        viewer = Viewer.from_file(source, **kwargs)
    else:
        from jaxkin import robots

        viewer = Viewer(robots.get(source), **kwargs)
    try:
        if on_ready is None:
            print(f"{viewer.robot.name}: {viewer.url}", flush=True)
        else:
            on_ready(viewer)
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()
