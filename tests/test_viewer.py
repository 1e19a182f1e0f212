"""jaxkin.viewer and `jaxkin view` in a real headless Chromium: the robot is drawn, IK moves it.

The browser is Debian's ``chromium`` (``apt-get install chromium``; `.ci/run` installs it),
driven over the DevTools protocol with the ``websockets`` package viser itself depends on:
one browser for the whole module, screenshots taken with ``Page.captureScreenshot``. The
robot's region of the page is found by hiding the robot (server side) and comparing the two
screenshots; every other check compares pixels inside that region. JAX compiles once: one
robot (a 6-DoF arm whose URDF carries a mesh, primitives, a missing mesh and bare links), one
FK update and one IK update shape.

Oracles: yourdfpy's own forward kinematics of the URDF (independent of jaxkin) for "the IK
result reaches the target"; the rendered pixels for "the robot is drawn" and "it moved".
"""

from __future__ import annotations

import base64
import io
import json
import os
import shutil
import signal
import socket
import subprocess
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("viser", reason="the viewer extra is missing: pip install 'jaxkin[viewer]'")
trimesh = pytest.importorskip("trimesh")
Image = pytest.importorskip("PIL.Image")
ws_client = pytest.importorskip("websockets.sync.client")

from jaxkin.model.urdf import link_visuals  # noqa: E402
from jaxkin.viewer import WORKSPACE_SAMPLES, Viewer  # noqa: E402

FIXTURES = Path(__file__).parent / "fixtures"
WIDTH, HEIGHT = 800, 600


def _chromium() -> str | None:
    for name in (os.environ.get("JAXKIN_CHROMIUM", ""), "chromium", "chromium-browser",
                 "google-chrome", "google-chrome-stable"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


# ---- a tiny DevTools client ------------------------------------------------------------------


class _Browser:
    """Headless Chromium with one page, driven over the DevTools protocol."""

    def __init__(self, exe: str, profile: Path) -> None:
        args = [exe, "--headless=new", "--no-sandbox", "--disable-gpu-sandbox",
                "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                "--no-first-run", "--no-default-browser-check", "--disable-extensions",
                "--disable-background-timer-throttling", "--disable-renderer-backgrounding",
                f"--window-size={WIDTH},{HEIGHT}", f"--user-data-dir={profile}",
                "--remote-debugging-port=0", "about:blank"]
        self.proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     text=True)
        port = None
        deadline = time.monotonic() + 30
        while port is None and time.monotonic() < deadline:
            line = self.proc.stderr.readline()
            if not line and self.proc.poll() is not None:
                break
            if "DevTools listening on ws://" in line:
                port = int(line.split("ws://", 1)[1].split("/", 1)[0].rsplit(":", 1)[1])
        if port is None:
            self.close()
            raise RuntimeError(f"{exe} did not start its DevTools server")
        # Keep draining stderr so that chromium never blocks on a full pipe.
        threading.Thread(target=self.proc.stderr.read, daemon=True).start()
        self.port, self.ws, self._id = port, None, 0

    def open(self, url: str) -> None:
        """A new page showing url; later calls talk to it."""
        if self.ws is not None:
            self.ws.close()
        req = urllib.request.Request(f"http://127.0.0.1:{self.port}/json/new?{url}",
                                     method="PUT")
        page = json.load(urllib.request.urlopen(req, timeout=10))
        self.ws = ws_client.connect(page["webSocketDebuggerUrl"], max_size=None,
                                    open_timeout=10)
        self.call("Emulation.setDeviceMetricsOverride", width=WIDTH, height=HEIGHT,
                  deviceScaleFactor=1, mobile=False)

    def call(self, method: str, **params):
        self._id += 1
        self.ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:  # skip events until our reply
            msg = json.loads(self.ws.recv(timeout=30))
            if msg.get("id") == self._id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})

    def screenshot(self) -> np.ndarray:
        data = self.call("Page.captureScreenshot", format="png")["data"]
        if os.environ.get("JAXKIN_VIEWER_SHOTS"):  # keep the screenshots, for debugging
            self.shots = getattr(self, "shots", 0) + 1
            folder = Path(os.environ["JAXKIN_VIEWER_SHOTS"])
            folder.mkdir(parents=True, exist_ok=True)
            (folder / f"shot{self.shots:03d}.png").write_bytes(base64.b64decode(data))
        return np.asarray(Image.open(io.BytesIO(base64.b64decode(data))).convert("RGB"),
                          np.int16)

    def close(self) -> None:
        if self.ws is not None:
            self.ws.close()
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(10)
        self.proc.stderr.close()


def _settled(browser: _Browser, differs=lambda img: True, timeout: float = 30.0) -> np.ndarray:
    """The first screenshot for which `differs` holds and that the next one repeats."""
    prev = None
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        img = browser.screenshot()
        if prev is not None and np.array_equal(img, prev) and differs(img):
            return img
        prev = img
        time.sleep(0.25)
    raise AssertionError("the page did not settle on the expected picture in time")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# ---- fixtures --------------------------------------------------------------------------------


def _write_urdf(folder: Path) -> Path:
    """The arm6 fixture with drawable visuals: an STL base (written here by trimesh), a
    cylinder, a box, a sphere, a mesh that does not exist, and bare links."""
    (folder / "meshes").mkdir()
    trimesh.creation.box(extents=(0.2, 0.2, 0.1)).export(folder / "meshes" / "base.stl")
    text = (FIXTURES / "arm6.urdf").read_text()
    text = text.replace("package://arm6_description/meshes/base.dae", "meshes/base.stl")
    text = text.replace(
        '<link name="forearm_link"/>',
        '<link name="forearm_link"><visual><origin xyz="-0.2 0 0"/><geometry>'
        '<box size="0.4 0.06 0.06"/></geometry><material name="blue"><color '
        'rgba="0.1 0.2 0.9 1"/></material></visual></link>')
    text = text.replace(
        '<link name="wrist_1_link"/>',
        '<link name="wrist_1_link"><visual><geometry><sphere radius="0.05"/></geometry>'
        '</visual></link>')
    path = folder / "arm6_visual.urdf"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def urdf_path(tmp_path_factory) -> Path:
    return _write_urdf(tmp_path_factory.mktemp("viewer_urdf"))


@pytest.fixture(scope="module")
def viewer(urdf_path):
    v = Viewer.from_file(urdf_path, port=_free_port(), verbose=False)
    yield v
    v.close()


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    exe = _chromium()
    if exe is None:
        pytest.skip("no Chromium found (Debian: apt-get install chromium; or set "
                    "JAXKIN_CHROMIUM to a Chromium/Chrome binary)")
    b = _Browser(exe, tmp_path_factory.mktemp("chromium_profile"))
    yield b
    b.close()


def _yourdfpy_pose(urdf_path: Path, robot, q, link: str) -> np.ndarray:
    import yourdfpy

    model = yourdfpy.URDF.load(str(urdf_path), build_scene_graph=True, load_meshes=False)
    model.update_cfg(dict(zip(robot.joint_names, np.asarray(q, np.float64), strict=True)))
    return model.get_transform(link, model.base_link)


# ---- tests -----------------------------------------------------------------------------------


def test_link_visuals_reads_geometry_and_resolves_meshes(urdf_path):
    v = link_visuals(urdf_path)
    assert set(v) == {"base_link", "shoulder_link", "upper_arm_link", "forearm_link",
                      "wrist_1_link"}
    base, = v["base_link"]
    assert base.kind == "mesh" and Path(base.filename) == urdf_path.parent / "meshes/base.stl"
    np.testing.assert_array_equal(base.size, [1.0, 1.0, 1.0])
    cyl, = v["shoulder_link"]
    assert cyl.kind == "cylinder" and cyl.filename is None
    np.testing.assert_allclose(cyl.size, [0.06, 0.15])
    np.testing.assert_allclose(cyl.rgba, [0.5, 0.5, 0.5, 1.0])  # the named top-level material
    box, = v["forearm_link"]
    np.testing.assert_allclose(box.size, [0.4, 0.06, 0.06])
    np.testing.assert_allclose(box.T_link_visual[:3, 3], [-0.2, 0.0, 0.0])
    assert v["wrist_1_link"][0].kind == "sphere" and v["upper_arm_link"][0].kind == "mesh"
    assert not Path(v["upper_arm_link"][0].filename).exists()


def test_viewer_rejects_bad_input(viewer):
    with pytest.raises(ValueError, match=r"q: expected \(6,\)"):
        viewer.set_q(np.zeros(5))
    with pytest.raises(ValueError, match=r"T_world_target: expected a \(4, 4\)"):
        viewer.set_target(np.eye(3))
    with pytest.raises(ValueError, match="collision spheres of 'tool0'"):
        viewer.set_collision_spheres({"tool0": (np.zeros((2, 3)), np.ones(3))})
    with pytest.raises(KeyError, match="closest"):
        viewer.set_collision_spheres({"tool9": (np.zeros((1, 3)), np.ones(1))})


def test_page_draws_robot_and_ik_moves_it(viewer, browser, urdf_path):
    robot = viewer.robot
    browser.open(viewer.url)

    def centre(img):
        return img[HEIGHT // 6: 5 * HEIGHT // 6, WIDTH // 6: 5 * WIDTH // 6]

    # The page is up once the centre of the canvas shows something other than background.
    shown = _settled(browser, lambda img: np.mean(np.abs(centre(img) - 255).sum(-1) > 60) > 0.01)
    viewer.show(robot=False)
    hidden = _settled(browser, lambda img: not np.array_equal(img, shown))
    robot_px = np.abs(shown - hidden).sum(-1) > 30             # the robot's region
    assert robot_px.sum() > 2000, robot_px.sum()
    ys, xs = np.nonzero(robot_px)
    assert 0 < xs.min() and xs.max() < WIDTH - 1 and 0 < ys.min() and ys.max() < HEIGHT - 1
    # Hidden, the region is the page's light background (white, grey grid lines).
    assert np.mean(hidden[robot_px].min(-1) > 150) > 0.95
    assert np.mean(shown[robot_px].min(-1) < 200) > 0.5
    # Meshes and primitives in their colours, capsules where a link has none (orange).
    r, g, b = (shown[robot_px][:, k] for k in range(3))
    assert np.sum((r > g + 40) & (g > b + 20)) > 100      # capsules (the missing mesh)
    assert np.sum((b > r + 80) & (b > g + 60)) > 100      # the forearm's blue box

    viewer.show(robot=True)
    again = _settled(browser, lambda img: np.abs(img - hidden)[robot_px].sum(-1).mean() > 30)
    assert np.mean(np.abs(again - shown).sum(-1)[robot_px] > 30) < 0.05  # the same picture

    # A target reached from a nearby configuration: IK from the current q moves the arm.
    q_start = viewer.q
    q_goal = q_start + np.array([0.6, -0.4, 0.5, 0.3, -0.5, 0.4])
    T_goal = _yourdfpy_pose(urdf_path, robot, q_goal, viewer.link)
    info = viewer.set_target(T_goal)
    assert info["success"], info
    q = viewer.q
    assert np.abs(q - q_start).max() > 0.2
    np.testing.assert_allclose(viewer.slider_values, q, atol=1e-6)  # sliders follow the IK
    np.testing.assert_allclose(viewer.target, T_goal, atol=1e-6)    # the gizmo sits there
    T_oracle = _yourdfpy_pose(urdf_path, robot, q, viewer.link)
    np.testing.assert_allclose(T_oracle[:3, 3], T_goal[:3, 3], atol=1e-4)
    np.testing.assert_allclose(T_oracle[:3, :3], T_goal[:3, :3], atol=1e-3)
    moved = _settled(browser, lambda img: np.mean(np.abs(img - again).sum(-1)[robot_px] > 30)
                     > 0.05)
    changed = np.abs(moved - again).sum(-1) > 30
    assert changed[robot_px].mean() > 0.05

    # Steady-state IK updates (a drag: small steps from the current pose), after the first.
    T = T_goal.copy()
    for _ in range(6):
        T[:3, 3] += [0.01, -0.01, 0.005]
        viewer.set_target(T, max_updates=1)
    steady = np.median(viewer.update_seconds[-6:])
    print(f"IK update: first {1e3 * viewer.update_seconds[0]:.0f} ms, steady median "
          f"{1e3 * steady:.1f} ms")
    assert steady < 0.25  # the goal is 50 ms; generous here on a loaded CI machine

    # Moving a slider (set_q) puts the gizmo back onto the tip.
    viewer.set_q(q_start)
    np.testing.assert_allclose(viewer.target, viewer.T_world_tip, atol=1e-6)
    np.testing.assert_allclose(viewer.slider_values, q_start, atol=1e-6)


def test_overlays(viewer, browser):
    centres = {"tool0": (np.zeros((1, 3)), np.array([0.08]))}
    viewer.set_collision_spheres(centres)
    before = browser.screenshot()
    viewer.show(frames=True, ellipsoid=True, workspace=True, spheres=True)
    with_overlays = _settled(browser, lambda img: not np.array_equal(img, before))
    assert np.mean(np.abs(with_overlays - before).sum(-1) > 30) > 0.002
    pts = viewer.workspace_points
    assert pts.shape == (WORKSPACE_SAMPLES, 3) and np.isfinite(pts).all()
    # Within the arm's reach: the sum of its joint offsets (arm6.urdf) bounds |p - base|.
    assert np.linalg.norm(pts, axis=-1).max() <= 0.1625 + 0.425 + 0.3922 + 0.1333 + 0.0997 \
        + 0.0996 + 0.05 + 1e-6
    assert np.ptp(pts, axis=0).min() > 0.5  # a 3-D cloud, not a point or a plane
    viewer.show(frames=False, ellipsoid=False, workspace=False, spheres=False)
    viewer.set_collision_spheres(None)


def test_cli_view_serves_the_page_until_interrupted(urdf_path, capsys, monkeypatch):
    """`jaxkin view FILE --json` prints its URL, serves the page and returns 0 on Ctrl-C.

    In this process (the robot and its programs are the ones compiled above): a helper thread
    checks the page, waits until `view` is in its serving loop (the page is served while the
    Viewer is still being built, and a Ctrl-C then is not this test's case), and then sends
    SIGINT to the main thread, as Ctrl-C does.
    """
    import types

    from jaxkin import cli
    from jaxkin import viewer as viewer_module

    if threading.current_thread() is not threading.main_thread():
        pytest.skip("Ctrl-C (SIGINT) reaches only the main thread, and this test runs in another")
    port = _free_port()
    main = threading.main_thread().ident
    seen = {}
    serving = threading.Event()

    def sleep(seconds):  # the serving loop's sleep, which says it was reached
        serving.set()
        time.sleep(seconds)

    clock = {k: getattr(time, k) for k in dir(time) if not k.startswith("_")}
    monkeypatch.setattr(viewer_module, "time", types.SimpleNamespace(**{**clock, "sleep": sleep}))

    def client():
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and "page" not in seen:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}", timeout=5) as r:
                    seen["page"] = r.read().decode()
            except OSError:
                time.sleep(0.2)
        serving.wait(max(1.0, deadline - time.monotonic()))
        signal.pthread_kill(main, signal.SIGINT)

    helper = threading.Thread(target=client, daemon=True)
    helper.start()
    rc = cli.main(["view", str(urdf_path), "--port", str(port), "--json", "--no-cache"])
    helper.join(10)
    out = json.loads(capsys.readouterr().out.strip().splitlines()[0])
    assert rc == 0
    assert out == {"robot": "arm6", "url": f"http://127.0.0.1:{port}", "link": "tool0"}
    assert "<html" in seen["page"].lower()
