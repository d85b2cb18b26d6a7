"""Pictures of the envs: per-agent colours, solid arms, the leader's path, a camera that frames
the team (``rgb_array`` up to 1920 x 1080; 1280 x 720 for 720p).

Nothing here edits the scene builder (``ftf_mj/sim/scene.py``) or the MJCF assets: the compiled
model's visual properties are set by name (``style_model``: geom colours and sizes, site
sizes, the offscreen buffer) and the extra geometry that the scene lacks is added to MuJoCo's
``mjvScene`` at every frame (``SceneRenderer``): joint and base geoms and pedestals of the
arms, each follower's desired slot, the leader's trail. The camera is a free camera aimed
at the team's bounding box unless a named scene camera is asked for.

What to draw follows the scenario's domain (``ftf_mj.domains``): a domain whose output is a
tip (``joint_observation``, the arms) is drawn as solid links on pedestals, framed from the
side; one whose output is its joints (the point masses) as coloured spheres with their
desired slots around the leader and its trail, framed from above.

Headless: ``headless_gl()`` (called before the first renderer is made, never at import)
selects EGL when ``MUJOCO_GL`` is unset and there is no display; set ``MUJOCO_GL`` yourself
(egl, osmesa, glfw) to choose.
"""

from __future__ import annotations

import importlib
import math
import os
import sys

import mujoco
import numpy as np

#: One colour per follower (a colour-blind-friendly palette without red, the leader's).
PALETTE = np.array([
    [0.12, 0.47, 0.71], [1.00, 0.50, 0.05], [0.17, 0.63, 0.17], [0.58, 0.40, 0.74],
    [0.55, 0.34, 0.29], [0.89, 0.47, 0.76], [0.50, 0.50, 0.50], [0.74, 0.74, 0.13],
    [0.09, 0.75, 0.81],
])
LEADER_RGBA = (0.90, 0.12, 0.12, 1.0)
TARGET_RGBA = (0.98, 0.85, 0.15, 0.9)
ARM_RADIUS = 0.14  # capsule radius of the links (m; the MJCF's is 0.06)
AGENT_RADIUS = 0.18  # sphere radius of a point mass (m; the MJCF's is 0.12)
TRAIL = 400  # leader positions kept for the trail


def headless_gl() -> None:
    """On Linux without a display and with ``MUJOCO_GL`` unset: select EGL for MuJoCo's
    renderer (``MUJOCO_GL=egl``, MuJoCo's GL-context module reloaded to pick it up). Called
    when a renderer is about to be made, so importing the envs changes no environment."""
    if (not sys.platform.startswith("linux") or os.environ.get("MUJOCO_GL")
            or os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return
    os.environ["MUJOCO_GL"] = "egl"
    try:
        from mujoco.rendering.classic import gl_context
    except ImportError:  # another MuJoCo layout: it reads MUJOCO_GL itself
        return
    importlib.reload(gl_context)


def colour(i: int, alpha: float = 1.0) -> np.ndarray:
    """RGBA of follower i (0-based)."""
    return np.append(PALETTE[i % len(PALETTE)], alpha)


def _geom_id(model: mujoco.MjModel, name: str) -> int:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)


def style_model(model: mujoco.MjModel, scenario, *, offscreen=(1920, 1080)) -> None:
    """Visual properties of a compiled scene, by name: a colour per follower, solid links,
    the leader and targets visible, the offscreen buffer large enough for 1080p."""
    from ftf_mj.domains import domain_of

    n = scenario.n_followers
    domain = domain_of(scenario)
    if domain.joint_observation:  # links ending in a tip
        for i in range(n):
            for k, link in enumerate(("link1_geom", "link2_geom")):
                g = _geom_id(model, domain.element(i, link))
                if g < 0:
                    continue
                rgba = colour(i)
                if k == 1:  # the forearm a shade lighter
                    rgba = np.append(0.65 * rgba[:3] + 0.35, 1.0)
                model.geom_rgba[g] = rgba
                model.geom_size[g, 0] = ARM_RADIUS
            g = _geom_id(model, f"target{i + 1}_geom")
            if g >= 0:
                model.geom_rgba[g] = TARGET_RGBA
                model.geom_size[g, 0] = 0.16
        for s in range(model.nsite):
            name = model.site(s).name
            if name.startswith("circle"):
                model.site_size[s, 0] = 0.05
                model.site_rgba[s] = (0.98, 0.85, 0.15, 0.55)
    else:
        for i in range(n):
            g = _geom_id(model, domain.element(i, "geom"))
            if g >= 0:
                model.geom_rgba[g] = colour(i)
                model.geom_size[g, 0] = AGENT_RADIUS
        g = _geom_id(model, "leader_geom")
        if g >= 0:
            model.geom_rgba[g] = LEADER_RGBA
            model.geom_size[g, 0] = 0.22
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), int(offscreen[0]))
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), int(offscreen[1]))


def _add_geom(scene: mujoco.MjvScene, kind, size, pos, rgba, mat=None) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, kind, np.asarray(size, float), np.asarray(pos, float),
                        np.eye(3).ravel() if mat is None else mat, np.asarray(rgba, np.float32))
    g.category = int(mujoco.mjtCatBit.mjCAT_DECOR)
    scene.ngeom += 1


def _add_connector(scene: mujoco.MjvScene, kind, width: float, a, b, rgba) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, kind, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                        np.asarray(rgba, np.float32))
    mujoco.mjv_connector(g, kind, width, np.asarray(a, float), np.asarray(b, float))
    g.category = int(mujoco.mjtCatBit.mjCAT_DECOR)
    scene.ngeom += 1


class SceneRenderer:
    """Offscreen frames of a ``Simulation`` (its ``model`` styled by ``style_model``)."""

    def __init__(self, simulation, width: int = 1280, height: int = 720, *,
                 camera: str | None = None, trail=None):
        self.simulation = simulation
        self.trail_source = trail  # () -> (K, 2) leader positions so far, or None
        self.width, self.height = int(width), int(height)
        self.camera_name = camera
        model = simulation.model
        domain = simulation.domain
        self.articulated = domain.joint_observation  # links ending in a tip (the arms)
        headless_gl()
        try:
            self.renderer = mujoco.Renderer(model, self.height, self.width)
        except Exception as exc:  # no GL platform: say how to get one
            raise RuntimeError(
                f"could not create a MuJoCo renderer ({exc}); for headless rendering set "
                f"MUJOCO_GL=egl (or osmesa) before mujoco is first imported") from exc
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.option = mujoco.MjvOption()
        self.option.sitegroup[:] = 1
        self.trail: list[np.ndarray] = []
        self._last_t = -1.0
        if self.articulated:
            el = domain.element
            self._links = [(model.body(el(i, "link1")).id, model.body(el(i, "link2")).id,
                            model.site(el(i, "tip")).id) for i in range(simulation.n)]
            self._floor = -4.5
            g = _geom_id(model, "floor")
            if g >= 0:
                self._floor = float(model.geom_pos[g, 2])

    # -- camera -----------------------------------------------------------------------------
    def _frame_team(self) -> None:
        d = self.simulation.data
        cam = self.camera
        aspect = self.width / self.height
        fovy = math.radians(45.0)
        if self.articulated:
            ids = [b for link in self._links for b in link[:2]]
            pts = np.concatenate([d.xpos[ids], d.site_xpos[[s for *_, s in self._links]]])
            lo, hi = pts.min(0) - 1.2, pts.max(0) + 1.2
            lo[2], hi[2] = min(lo[2], -1.0), max(hi[2], 2.5)
            center = (lo + hi) / 2
            half_w, half_h = (hi[0] - lo[0]) / 2, (hi[2] - lo[2]) / 2
            cam.azimuth, cam.elevation = 90.0, -8.0
        else:
            sim = self.simulation
            q, _ = sim.joint_state()
            leader = sim.leader_state()[0]
            pts = np.vstack([q, leader[None]])
            lo, hi = pts.min(0) - 1.5, pts.max(0) + 1.5
            center = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.0])
            half_w, half_h = (hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2
            half_w, half_h = max(half_w, 3.0), max(half_h, 2.0)
            cam.azimuth, cam.elevation = 90.0, -62.0
        tan_y = math.tan(fovy / 2)
        distance = max(half_h / tan_y, half_w / (tan_y * aspect)) * 1.05 + 1.0
        cam.lookat[:] = center
        cam.distance = distance

    # -- decorations ------------------------------------------------------------------------
    def _decorate(self, scene: mujoco.MjvScene) -> None:
        sim = self.simulation
        d = sim.data
        if self.articulated:
            for i, (b1, b2, tip) in enumerate(self._links):
                base, elbow, end = d.xpos[b1], d.xpos[b2], d.site_xpos[tip]
                dark = np.append(0.45 * PALETTE[i % len(PALETTE)], 1.0)
                _add_connector(scene, mujoco.mjtGeom.mjGEOM_CYLINDER, 0.12,
                               [base[0], base[1] + 0.3, self._floor],
                               [base[0], base[1] + 0.3, base[2] - 0.3],
                               (0.35, 0.37, 0.42, 1.0))  # pedestal
                _add_geom(scene, mujoco.mjtGeom.mjGEOM_BOX, [0.35, 0.25, 0.3],
                          [base[0], base[1] + 0.15, base[2]], (0.3, 0.32, 0.36, 1.0))  # base
                _add_geom(scene, mujoco.mjtGeom.mjGEOM_SPHERE, [0.24, 0, 0], base, dark)
                _add_geom(scene, mujoco.mjtGeom.mjGEOM_SPHERE, [0.21, 0, 0], elbow, dark)
                _add_geom(scene, mujoco.mjtGeom.mjGEOM_SPHERE, [0.17, 0, 0], end,
                          colour(i))
            return
        q, _ = sim.joint_state()
        leader = sim.leader_state()[0]
        offsets = np.asarray(sim.domain.offsets(sim.scenario), float)
        p0 = np.array([leader[0], leader[1], 0.0])
        if sim.t < self._last_t:  # a new episode
            self.trail.clear()
        self._last_t = sim.t
        if self.trail_source is not None:  # the episode's leader path, step by step
            path = np.asarray(self.trail_source(), dtype=float).reshape(-1, 2)
            keep = [0]
            for k in range(1, len(path)):
                if np.linalg.norm(path[k] - path[keep[-1]]) > 0.05:
                    keep.append(k)
            self.trail = [np.array([x, y, 0.0]) for x, y in path[keep][-TRAIL:]]
            self.trail.append(p0)
        elif not self.trail or np.linalg.norm(self.trail[-1] - p0) > 0.05:
            self.trail.append(p0)
            del self.trail[:-TRAIL]
        for a, b in zip(self.trail[:-1], self.trail[1:]):
            _add_connector(scene, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.04, a, b,
                           (0.9, 0.2, 0.2, 0.6))
        for i, off in enumerate(offsets):
            slot = p0 + np.array([off[0], off[1], 0.0])
            _add_geom(scene, mujoco.mjtGeom.mjGEOM_CYLINDER, [0.26, 0.01, 0], slot - [0, 0, 0.17],
                      colour(i, 0.45))  # the desired slot, a disc
            _add_connector(scene, mujoco.mjtGeom.mjGEOM_LINE, 2.0, p0, slot,
                           (1.0, 1.0, 1.0, 0.25))
            _add_connector(scene, mujoco.mjtGeom.mjGEOM_LINE, 2.0,
                           [q[i, 0], q[i, 1], 0.0], slot, colour(i, 0.7))

    # -- frames -----------------------------------------------------------------------------
    def render(self) -> np.ndarray:
        """One (height, width, 3) uint8 frame of the current state."""
        r = self.renderer
        if self.camera_name is None:
            self._frame_team()
            r.update_scene(self.simulation.data, camera=self.camera, scene_option=self.option)
        else:
            r.update_scene(self.simulation.data, camera=self.camera_name,
                           scene_option=self.option)
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False  # 4x faster in software GL
        self._decorate(r.scene)
        return r.render()

    def close(self) -> None:
        self.renderer.close()


__all__ = ["PALETTE", "SceneRenderer", "colour", "headless_gl", "style_model"]
