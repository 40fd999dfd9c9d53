"""Pure-NumPy software renderer of a 3D BallLift scene: particles, ball, tube, box, target, HUD.

No Taichi, no GPU, no display: ``render_scene_3d`` turns the 3D solver's read-outs (plain arrays
and dicts) into an RGB frame uint8 (H, W, 3), so that 3D episodes can be written to MP4 on a
headless CPU machine, as ``render.render_scene`` does in 2D. World coordinates are metres with
y up; the box is [0, Lx] x [0, Ly] x [0, Lz], its sides named as in 2D with z's pair appended:
left / right (x = 0 / Lx), bottom / top (y), front / back (z = 0 / Lz).

The camera (``Camera``, or a named view from ``VIEWS``) is fixed: it looks at the box centre
from an azimuth about the vertical and an elevation above the horizontal; azimuth 0 looks along
-z with x to the right and y up, as the 2D frame. By default the eye stands where the whole box
just fits the field of view, and the frame is zoomed so that the box fills it within a margin.

The layers, back to front:

- the box, cached per camera, frame size, walls, target and net height: the background, the
  wall faces that turn their back to the camera as translucent panels with a metric grid (they
  stand behind everything), the edges of the far faces, and the net (a dotted grey loop round
  the box at its height with a dotted mesh across, as the 2D renderer's dotted line);
- the particles, splatted as screen-space discs of radius ``0.75 * particle_spacing`` into a
  depth buffer (z-buffer) shared with the ball and the tube. Each disc is a sphere impostor:
  its depth bulges towards the camera, so the nearest surface wins pixel by pixel. The
  winners' sphere normals, smoothed over about one particle radius on the screen, light the
  body (Lambert) as one surface rather than as beads; a pixel deeper than its neighbourhood
  is shaded (screen-space occlusion), which sets a jet off from the pool behind it; nearer
  particles are brighter (depth shading: the colour fades towards the background across the
  box's depth). Water is blue, jelly warm; the ``"speed"`` style colours by speed, as in 2D;
- the tube, ray-cast as a grey metal cylinder with its dark bore open at the outlet;
- the ball, ray-cast analytically as a sphere: Lambert and a highlight from the light, an
  octant pattern in its body frame (two colours, alternating) so that rotation about any axis
  shows, and an anti-aliased dark rim; with a target height, a dashed red ring round the
  ball's vertical at that height (depth-tested), which the ball passes through on reaching it;
- the edges of the near faces and the front halves of the target outline (a dashed red loop
  round the box at the target height); near wall faces as faint glass. Edges of walls are
  solid, edges between two open sides dashed and dim, so walls and open sides read apart;
- the HUD text, with the 2D renderer's font on its darkened panel.

Costs (640x480, 20,000 particles, one core): the splatting is O(particles x disc area) float32
work, the depth test one ``np.minimum.at`` over the fragments, and the pixel colours one gather
in a cached colour table indexed by (material or speed, depth, Lambert) levels, because
per-pixel colour arithmetic over an RGB axis is several times slower in NumPy. The ball and the
tube are ray-cast only inside their screen bounding boxes. ``experiments/bench_display.py
--only3d`` measures the ms per frame.

The renderer spans three modules, read in this order:

- ``render3d`` (this one): the public names (``render_scene_3d``, ``project_points``, and
  ``Camera``, ``VIEWS``, ``SIDES`` and the style constants from the two others), the input
  validation and the frame's assembly, layer by layer;
- ``render3d_view``: the camera, the world -> pixel map, the screen-space coverage helpers and
  the box's cached layers;
- ``render3d_bodies``: the particles' splatting and the ray-cast tube, ball and target ring.

Callers import from ``render3d`` only; the two others are its parts and import nothing of it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .render import Canvas
from .render3d_bodies import (
    AMBIENT,
    BALL_DARK,
    DEPTH_FADE,
    LIGHT_DIR,
    MAX_DISC_PX,
    N_FOG,
    N_LAM,
    N_SPEED,
    PARTICLE_RADIUS,
    _draw_ball,
    _draw_ring,
    _draw_tube,
    _particle_lut,
    _splat,
    _unit,
)
from .render3d_view import FACES, GRID, OPEN_EDGE, SIDES, VIEWS, Camera, _box_layers, _view

# Every public name of the renderer, importable from this module.
__all__ = [
    "AMBIENT",
    "BALL_DARK",
    "DEPTH_FADE",
    "FACES",
    "GRID",
    "LIGHT_DIR",
    "MAX_DISC_PX",
    "N_FOG",
    "N_LAM",
    "N_SPEED",
    "OPEN_EDGE",
    "PARTICLE_RADIUS",
    "SIDES",
    "STYLES",
    "VIEWS",
    "Camera",
    "project_points",
    "render_scene_3d",
]

STYLES = ("water", "speed")


# ---- validation and the frame -----------------------------------------------------------
def _vector(name: str, value: Any, n: int) -> np.ndarray:
    """``value`` as n finite floats, or a ValueError naming ``name``."""
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {n} finite numbers, got {value!r}") from None
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be {n} finite numbers, got {value!r}")
    return v


def _positive(name: str, value: Any) -> float:
    """``value`` as a finite float > 0, or a ValueError naming ``name``."""
    ok = isinstance(value, int | float | np.floating | np.integer) and not isinstance(value, bool)
    if not (ok and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def _points(name: str, value: Any, n: int) -> np.ndarray:
    """``value`` as an (n, 3) finite float32 array, or a ValueError naming ``name``."""
    a = np.asarray(value, dtype=np.float32)
    if a.shape != (n, 3):
        raise ValueError(f"{name} must have shape ({n}, 3), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} holds non-finite values ({int(np.sum(~np.isfinite(a)))})")
    return a


def _camera(camera: Camera | str) -> Camera:
    if isinstance(camera, str):
        if camera not in VIEWS:
            raise ValueError(f"camera must be a Camera or one of {tuple(VIEWS)}, got {camera!r}")
        return VIEWS[camera]
    if not isinstance(camera, Camera):
        raise ValueError(f"camera must be a Camera or one of {tuple(VIEWS)}, got {camera!r}")
    for field in ("azimuth", "elevation", "fov", "margin"):
        value = getattr(camera, field)
        if isinstance(value, bool) or not isinstance(value, int | float | np.number):
            raise ValueError(f"camera.{field} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ValueError(f"camera.{field} must be finite, got {value!r}")
    if not -90 <= camera.elevation <= 90:
        raise ValueError(f"camera.elevation must be in [-90, 90] deg, got {camera.elevation}")
    if not 0 < camera.fov < 170:
        raise ValueError(f"camera.fov must be in (0, 170) deg, got {camera.fov}")
    if not 0 <= camera.margin < 0.5:
        raise ValueError(f"camera.margin must be in [0, 0.5), got {camera.margin}")
    if camera.distance is not None:
        _positive("camera.distance", camera.distance)
    return camera


def project_points(
    domain: Sequence[float],
    points: np.ndarray,
    width_px: int = 640,
    height_px: int | None = None,
    camera: Camera | str = "perspective",
) -> np.ndarray:
    """Where world points land in a frame of ``render_scene_3d`` with the same arguments.

    Args:
        domain: (Lx, Ly, Lz) of the box in m.
        points: (N, 3) world points in m.
        width_px, height_px, camera: as in ``render_scene_3d``.

    Returns:
        (N, 3) float64: pixel column and row (pixel edges at integers, row 0 at the top) and
        the depth in m along the line of sight; NaN column and row behind the eye.
    """
    view = _view(_camera(camera), *_frame(domain, width_px, height_px))
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    cam = view.to_camera(p)
    col, row, _ = view.project(cam)
    return np.stack([col, row, cam[:, 2]], -1)


def _frame(domain, width_px, height_px) -> tuple[tuple[float, ...], tuple[int, int]]:
    """The validated domain (Lx, Ly, Lz) and frame shape (H, W)."""
    dom = tuple(float(v) for v in _vector("domain", domain, 3))
    if min(dom) <= 0:
        raise ValueError(f"domain must be three positive lengths in m, got {tuple(domain)}")
    W = _size("width_px", width_px)
    H = round(0.75 * W) if height_px is None else _size("height_px", height_px)
    return dom, (H, W)


def render_scene_3d(
    domain: Sequence[float],
    particles: Mapping[str, np.ndarray] | None,
    ball: Mapping[str, Any] | None = None,
    tube: Mapping[str, Any] | None = None,
    target_height: float | None = None,
    hud: Sequence[str] = (),
    floor_height: float | None = None,
    width_px: int = 640,
    height_px: int | None = None,
    camera: Camera | str = "perspective",
    walls: Sequence[str] = ("top",),
    style: str = "water",
    speed_scale: float = 4.0,
    jelly_code: int = 1,
    particle_spacing: float | None = None,
) -> np.ndarray:
    """Draw one frame of a 3D BallLift-like scene (see the module docstring).

    Args:
        domain: (Lx, Ly, Lz) of the box in m.
        particles: ``{"x": (N, 3) m, "v": (N, 3) m/s, "material": (N,) int}`` or None;
            ``"v"`` is needed by the ``speed`` style only, ``"material"`` is optional (water).
        ball: ``{"pos": (3,) m, "radius": m, "orientation": (4,) (w, x, y, z)}`` or None; the
            quaternion (body -> world, normalised here) defaults to the identity.
        tube: ``{"base": (3,) m, "axis": (3,), "length": m, "radius": m}`` and optionally
            ``"wall"`` (m, default a quarter of the radius), or None: a cylinder of outer
            ``radius`` from ``base`` (on the floor) along ``axis`` (normalised here).
        target_height: height in m of the dashed target loop round the box (and of the ring
            round the ball's vertical), or None.
        hud: text lines printed at the top-left.
        floor_height: height in m of the net that catches the ball (a dotted grey loop round
            the box with a mesh across it), or None.
        width_px: frame width in pixels, >= 16.
        height_px: frame height in pixels, >= 16; None = three quarters of the width.
        camera: a ``Camera`` or the name of one of ``VIEWS``.
        walls: sides of the box that are walls (panels and solid edges); the others are open.
        style: ``"water"`` (water blue, jelly warm) or ``"speed"`` (coloured by speed).
        speed_scale: speed in m/s mapped to the brightest colour (``speed`` style).
        jelly_code: material code of jelly particles.
        particle_spacing: the particles' rest spacing in m; discs have 0.75 of it as radius.
            None = ``max(domain) / 64``.

    Returns:
        RGB frame uint8 (H, W, 3).

    Raises:
        ValueError: naming the argument: an unknown style, side or view; a size, spacing or
            speed scale that is not positive; arrays of the wrong shape or with NaN or inf; a
            camera inside the box.
    """
    if style not in STYLES:
        raise ValueError(f"style must be one of {STYLES}, got {style!r}")
    bad = [s for s in walls if s not in SIDES] if not isinstance(walls, str) else [walls]
    if isinstance(walls, str) or bad:
        raise ValueError(f"walls must be a sequence of sides from {SIDES}, got {walls!r}")
    dom, (H, W) = _frame(domain, width_px, height_px)
    speed_scale = _positive("speed_scale", speed_scale)
    spacing = max(dom) / 64 if particle_spacing is None else particle_spacing
    spacing = _positive("particle_spacing", spacing)
    view = _view(_camera(camera), dom, (H, W))
    line_px = max(1.2, W / 400)
    if target_height is not None:
        target_height = float(_vector("target_height", [target_height], 1)[0])
    if floor_height is not None:
        floor_height = float(_vector("floor_height", [floor_height], 1)[0])
    sides = tuple(sorted(set(walls)))
    base, near_idx, near_a, near_rgb = _box_layers(
        view, sides, target_height, line_px, floor_height
    )
    # The frame is a Canvas's image, so that the 2D renderer's text helper prints the HUD.
    canvas = Canvas((float(W), float(H)), W)
    canvas.img[:] = base
    img = canvas.img.reshape(-1, 3)
    depth = np.full((H, W), np.inf, dtype=np.float32)  # the z-buffer, m

    if particles is not None:
        n = len(np.asarray(particles["x"]))
        if n:
            x = _points("particles['x']", particles["x"], n)
            mat = particles.get("material")
            if mat is None:
                jelly = np.zeros(n, dtype=bool)
            else:
                mat = np.asarray(mat)
                if mat.shape != (n,):
                    raise ValueError(
                        f"particles['material'] must have shape ({n},), got {mat.shape}"
                    )
                jelly = mat == jelly_code
            code = jelly.astype(np.intp)
            if style == "speed":
                if "v" not in particles:
                    raise ValueError("particles['v'] is needed by the speed style")
                v = _points("particles['v']", particles["v"], n)
                s = np.linalg.norm(v, axis=1) * np.float32((N_SPEED - 1) / speed_scale)
                level = np.clip(s + np.float32(0.5), 0, N_SPEED - 1).astype(np.intp)
                code = level * 2 + code
            elif "v" in particles:
                _points("particles['v']", particles["v"], n)
            lut = _particle_lut(style)
            _splat(view, img, depth, x, code, PARTICLE_RADIUS * spacing, lut)

    frame = canvas.img
    if tube is not None:
        t_base = _vector("tube['base']", tube["base"], 3)
        t_axis = _vector("tube['axis']", tube["axis"], 3)
        if np.linalg.norm(t_axis) < 1e-12:
            raise ValueError(f"tube['axis'] must be a non-zero vector, got {tube['axis']!r}")
        t_len = _positive("tube['length']", tube["length"])
        t_rad = _positive("tube['radius']", tube["radius"])
        wall = tube.get("wall", 0.25 * t_rad)
        wall = min(_positive("tube['wall']", wall), t_rad)
        _draw_tube(view, frame, depth, t_base, _unit(t_axis), t_len, t_rad, wall)
    if ball is not None:
        pos = _vector("ball['pos']", ball["pos"], 3)
        radius = _positive("ball['radius']", ball["radius"])
        q = _vector("ball['orientation']", ball.get("orientation", (1.0, 0.0, 0.0, 0.0)), 4)
        if np.linalg.norm(q) < 1e-12:
            raise ValueError(f"ball['orientation'] must be a non-zero quaternion, got {tuple(q)}")
        _draw_ball(view, frame, depth, pos, radius, q / np.linalg.norm(q))
        if target_height is not None:
            _draw_ring(view, frame, depth, (pos[0], target_height, pos[2]), 1.7 * radius,
                       line_px)  # fmt: skip

    if len(near_idx):
        px = img[near_idx].astype(np.float32)
        img[near_idx] = (px * (1 - near_a) + near_rgb + 0.5).astype(np.uint8)
    if hud:
        scale = max(2, round(W / 200))
        canvas.text(hud, origin=(2 * scale, 2 * scale), scale=scale)
    return canvas.img


def _size(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 16:
        raise ValueError(f"{name} must be an int >= 16, got {value!r}")
    return int(value)
