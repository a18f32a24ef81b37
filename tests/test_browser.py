"""What users see, checked in a real browser: the live Meshcat page and the offline replay.

Headless chromium (Debian's, driven by Playwright) renders the pages with SwiftShader. The
tests look into the Meshcat viewer's three.js scene (``viewer.scene``, y up: the Drake world
is rotated under it) and into screenshots, which they save under ``tmp_path`` (and, when
``DRAKE_IBVS_SCREENSHOTS`` names a folder, there too, to be looked at).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from pydrake.geometry import Meshcat
from pydrake.multibody.plant import MultibodyPlant

from drake_ibvs.diagram.builder import build_diagram
from drake_ibvs.diagram.meshcat_drawing import MESHCAT_FOV_DEG, frame_view
from drake_ibvs.diagram.scenario import load_scenario
from drake_ibvs.diagram.simulate import simulate
from drake_ibvs.station.robot import add_robot

SCENARIO = "paper-case1"
#: Long enough for the exploration and the start of the servo along the plan.
REPLAY_DURATION_S = 3.0
VIEWPORT = {"width": 960, "height": 540}  # a 16:9 window, small enough to render fast
PAGE_TIMEOUT_MS = 60_000

ARM = "/drake/visualizer/puma560"
GRIPPER = "/drake/visualizer/gripper"
GRIPPER_BODY = f"{GRIPPER}/gripper_base"
LEDS = tuple(f"{GRIPPER_BODY}/gripper/led{i}" for i in range(5))
CAMERAS = ("/drake/drake_ibvs/cameras/left", "/drake/drake_ibvs/cameras/right")
KNOT = "/drake/drake_ibvs/knot"

#: In-page helpers: find a scene path without creating it (``scene_tree.find`` would), its
#: meshes, its world position in Drake's frame, and its position in normalised device
#: coordinates of the view.
HELPERS = """() => {
  const node = (path) => {
    let object = viewer.scene;
    for (const name of path.split('/').filter((s) => s.length > 0)) {
      object = object.children.find((child) => child.name === name);
      if (object === undefined) return null;
    }
    return object;
  };
  const drawn = (path) => {
    const object = node(path);
    let count = 0;
    if (object !== null) {
      object.traverse((o) => {
        const position = o.geometry && o.geometry.attributes && o.geometry.attributes.position;
        if (position && position.count > 0 && (o.isMesh || o.isLine)) count += 1;
      });
    }
    return count;
  };
  const drake_position = (path) => {
    viewer.scene.updateMatrixWorld(true);
    const object = node(path);
    const inverse = viewer.scene.matrixWorld.clone().invert();
    const m = inverse.multiply(object.matrixWorld).elements;
    return [m[12], m[13], m[14]];
  };
  const ndc = (path) => {
    viewer.controls.update();  // aims the camera at its target, as every render does
    viewer.scene.updateMatrixWorld(true);
    viewer.camera.updateMatrixWorld(true);
    const v = node(path).getWorldPosition(viewer.camera.position.clone());
    v.project(viewer.camera);
    return [v.x, v.y, v.z];
  };
  const visible = (path, value) => {
    node(path).visible = value;
    viewer.set_dirty();
  };
  window.ibvs = {node, drawn, drake_position, ndc, visible};
}"""

#: Resolves after two animation frames: the viewer has rendered what was just changed.
NEXT_FRAMES = "() => new Promise((ok) => requestAnimationFrame(() => requestAnimationFrame(ok)))"


def _screenshot(page, path: Path) -> np.ndarray:
    """Render, save a PNG at ``path`` (and a copy for viewing), return it as (H, W, 3) BGR."""
    page.evaluate(NEXT_FRAMES)
    png = page.screenshot(path=str(path))
    keep = os.environ.get("DRAKE_IBVS_SCREENSHOTS")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        shutil.copy(path, Path(keep) / path.name)
    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)


def _coverage(page, paths: tuple[str, ...], shown: np.ndarray, shot: Path) -> float:
    """Fraction of the frame's pixels that change when ``paths`` are hidden: what of them
    shows, occlusions included. ``shot``: where ``shown`` was saved."""
    for path in paths:
        page.evaluate("(path) => ibvs.visible(path, false)", path)
    name = paths[0].rstrip("/").rsplit("/", 1)[-1]
    hidden = _screenshot(page, shot.with_name(f"{shot.stem}_without_{name}.png"))
    for path in paths:
        page.evaluate("(path) => ibvs.visible(path, true)", path)
    changed = np.abs(shown.astype(int) - hidden.astype(int)).max(axis=2) > 4
    return float(changed.mean())


def _in_view(ndc: list[float]) -> bool:
    """A point in normalised device coordinates is on screen and in front of the camera."""
    x, y, z = ndc
    return abs(x) < 1.0 and abs(y) < 1.0 and -1.0 < z < 1.0


def _open(browser, url: str, allow: str):
    """A new page at ``url`` with every request outside ``allow`` (a URL prefix) blocked."""
    page = browser.new_page(viewport=VIEWPORT)
    page.set_default_timeout(PAGE_TIMEOUT_MS)
    errors: list[str] = []
    blocked: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))

    def route(request_route) -> None:
        if request_route.request.url.startswith(allow):
            request_route.continue_()
        else:
            blocked.append(request_route.request.url)
            request_route.abort()

    page.route("**/*", route)
    page.goto(url)
    page.wait_for_function("() => typeof viewer !== 'undefined'")
    page.evaluate(HELPERS)
    return page, errors, blocked


def _gripper_position(q: np.ndarray) -> np.ndarray:
    """(3,) world position of the gripper body at joint positions q (ground truth)."""
    plant = MultibodyPlant(0.0)
    robot = add_robot(plant)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, robot.arm, q)
    body = plant.GetBodyByName("gripper_base", robot.gripper)
    return plant.EvalBodyPoseInWorld(context, body).translation()


@pytest.fixture(scope="module")
def replay(chromium_browser, tmp_path_factory):
    """A short simulation's replay.html opened from ``file://`` with the network blocked:
    (page, the run's details, page errors, blocked requests)."""
    output = tmp_path_factory.mktemp("replay")
    summary = simulate(SCENARIO, duration=REPLAY_DURATION_S, output_dir=output)
    details = {"sim_time_s": summary.sim_time_s, **summary.details}
    page, errors, blocked = _open(chromium_browser, (output / "replay.html").as_uri(), "file:")
    page.evaluate("() => viewer.animator.pause()")
    try:
        yield page, details, errors, blocked
    finally:
        page.close()


def test_live_page_connects_and_shows_the_work_cell(chromium_browser, tmp_path) -> None:
    meshcat = Meshcat()  # 7000, or 7001+ when taken: ask it for its URL
    diagram, _ = build_diagram(load_scenario(SCENARIO), meshcat=meshcat)
    diagram.ForcedPublish(diagram.CreateDefaultContext())
    url = meshcat.web_url()
    page, errors, blocked = _open(chromium_browser, url, allow=url)
    try:
        page.wait_for_function(
            "() => viewer.connection && viewer.connection.readyState === 1"
            f" && ibvs.drawn('{GRIPPER_BODY}') > 0"
        )
        assert page.evaluate("() => viewer.connection.readyState") == 1
        for link in range(1, 7):
            assert page.evaluate("(p) => ibvs.drawn(p)", f"{ARM}/link{link}") > 0, link
        for led in LEDS:
            assert page.evaluate("(p) => ibvs.drawn(p)", led) == 1, led
        for camera in CAMERAS:
            frustum = page.evaluate(
                "(p) => { const o = ibvs.node(p).children.find((c) => c.name === 'frustum');"
                " return o.children[0].geometry.attributes.position.count; }",
                camera,
            )
            assert frustum == 16, camera  # 8 segments: 4 rays and the 4 sides of the far end
            assert _in_view(page.evaluate("(p) => ibvs.ndc(p + '/body')", camera)), camera
        assert page.evaluate("(p) => ibvs.drawn(p)", "/drake/drake_ibvs/goal_leds") == 5
        shot = tmp_path / "live.png"
        shown = _screenshot(page, shot)
        arm = _coverage(page, (ARM, GRIPPER), shown, shot)
        assert arm > 0.08, f"the arm covers {arm:.1%} of the view"
        assert errors == [] and blocked == []
    finally:
        page.close()


def test_replay_offline_ends_at_the_simulated_pose(replay) -> None:
    page, details, errors, blocked = replay
    duration = page.evaluate("() => viewer.animator.duration")
    assert duration == pytest.approx(details["sim_time_s"], abs=0.02)
    page.evaluate("(t) => viewer.animator.seek(t)", duration)
    shown = page.evaluate("(p) => ibvs.drake_position(p)", GRIPPER_BODY)
    expected = _gripper_position(np.array(details["final_q"]))
    np.testing.assert_allclose(shown, expected, atol=1e-3)
    # At the start it is somewhere else: the seek moved it.
    page.evaluate("() => viewer.animator.seek(0)")
    start = page.evaluate("(p) => ibvs.drake_position(p)", GRIPPER_BODY)
    assert np.linalg.norm(np.subtract(start, expected)) > 0.01
    assert errors == []
    assert blocked == []  # the page needs nothing from the network


def test_replay_opens_on_the_arm_the_cameras_and_the_path(replay, tmp_path) -> None:
    page, _, errors, _ = replay
    # As it opens (the animation starts at 0), the arm is large in the view.
    page.evaluate("() => viewer.animator.seek(0)")
    shot = tmp_path / "replay_start.png"
    arm = _coverage(page, (ARM, GRIPPER), _screenshot(page, shot), shot)
    assert arm > 0.08, f"the arm covers {arm:.1%} of the opening view"
    # At the end, the paths are drawn and in view with the cameras and the gripper.
    page.evaluate("() => viewer.animator.seek(viewer.animator.duration)")
    assert page.evaluate("(p) => ibvs.drawn(p)", f"{KNOT}/straight") >= 1
    assert page.evaluate("(p) => ibvs.drawn(p)", f"{KNOT}/executed") >= 2
    for path in (*CAMERAS, f"{KNOT}/start", f"{KNOT}/goal", GRIPPER_BODY):
        point = path + "/body" if path in CAMERAS else path
        assert _in_view(page.evaluate("(p) => ibvs.ndc(p)", point)), path
    shot = tmp_path / "replay_end.png"
    shown = _screenshot(page, shot)
    arm = _coverage(page, (ARM, GRIPPER), shown, shot)
    cameras = _coverage(page, ("/drake/drake_ibvs/cameras",), shown, shot)
    paths = _coverage(page, (KNOT,), shown, shot)
    assert arm > 0.08, f"the arm covers {arm:.1%} of the view"
    assert cameras > 0.01, f"the cameras cover {cameras:.1%} of the view"
    assert paths > 0.0005, f"the knot paths cover {paths:.2%} of the view"
    assert errors == []


def _image_plane(points: np.ndarray, eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(N, 2) tan of the angles right and up of the view axis at which points are seen."""
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    relative = points - eye
    return (relative @ np.column_stack([right, up])) / (relative @ forward)[:, None]


@pytest.mark.parametrize("direction", [(0.25, -1.0, 0.35), (-1.0, 0.3, 0.8), (0.0, 1.0, 0.1)])
def test_frame_view_centres_and_fits_the_points(direction) -> None:
    points = np.random.default_rng(3).uniform([-1, -0.5, 0], [0.5, 0.5, 1.5], size=(40, 3))
    eye, target = frame_view(Meshcat(), points, direction, aspect=1.5, margin=1.2)
    tan_half = np.tan(np.radians(MESHCAT_FOV_DEG) / 2)
    slopes = _image_plane(points, eye, target) / (tan_half * np.array([1.5, 1.0]))
    assert np.all(slopes.max(axis=0) <= 1 / 1.2 + 1e-9)
    assert np.max(np.abs(slopes)) == pytest.approx(1 / 1.2)  # no closer than needed
    np.testing.assert_allclose(slopes.max(axis=0), -slopes.min(axis=0), atol=1e-3)  # centred
    expected_back = np.asarray(direction) / np.linalg.norm(direction)
    np.testing.assert_allclose((eye - target) / np.linalg.norm(eye - target), expected_back)
    # A given target is kept, and the view still fits.
    eye, target = frame_view(Meshcat(), points, direction, target_W=points[0])
    np.testing.assert_allclose(target, points[0])
    assert np.all(np.abs(_image_plane(points, eye, target)) <= tan_half * np.array([1.5, 1]))
