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

- the box, cached per camera, frame size, walls and target height: the background, the wall
  faces that turn their back to the camera as translucent panels with a metric grid (they
  stand behind everything), and the edges of the far faces;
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
--scene3d`` measures the ms per frame.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .render import (
    BACKGROUND,
    BALL,
    BALL_OUTLINE,
    JELLY_EDGE,
    JELLY_REST,
    TARGET,
    TUBE,
    TUBE_BORE,
    WALL,
    WATER_CORE,
    WATER_EDGE,
    Canvas,
    _gauss_matrix,
    speed_colors,
)

STYLES = ("water", "speed")
SIDES = ("left", "right", "bottom", "top", "front", "back")
# Side -> (axis, 0 for the face at coordinate 0, 1 for the face at the domain's length).
FACES = {side: (i // 2, i % 2) for i, side in enumerate(SIDES)}

BALL_DARK = (150, 86, 22)  # the ball's alternate octants
OPEN_EDGE = (96, 104, 122)  # edges between two open sides (dashed)
GRID = (120, 128, 146)  # the metric grid on far wall panels
# Towards the light, in camera coordinates (x right, y up, z towards the viewer): from the
# top left, in front; a light fixed to the camera lights every view alike.
LIGHT_DIR = (-0.45, 0.7, 0.55)
AMBIENT = 0.38  # share of a surface's colour lit by ambient light alone
DEPTH_FADE = 0.55  # share of a particle's colour lost to the background from near to far
# Disc radius in particle spacings: above 1 / sqrt(2), a lattice seen along its axis (the
# parallel views) leaves no gap between four discs.
PARTICLE_RADIUS = 0.75
MAX_DISC_PX = 24  # cap of a particle's disc radius in px (bounds the splatting cost)
# Levels of the particles' colour table: depth over the box's depth range, Lambert over
# [0, 1], speed over [0, speed_scale].
N_FOG, N_LAM, N_SPEED = 16, 32, 32


@dataclass(frozen=True)
class Camera:
    """A fixed camera looking at the box centre.

    Attributes:
        azimuth: deg about the vertical axis; 0 looks along -z (x to the right, as the 2D
            frame), 90 looks along -x (z to the left).
        elevation: deg above the horizontal, in [-90, 90]; 90 looks straight down.
        fov: vertical field of view in deg, in (0, 170) (perspective only); a smaller one
            flattens the perspective (the eye stands further away).
        distance: m from the box centre to the eye (perspective only), or None: the eye
            stands where the box just fits ``fov`` and the frame is zoomed so that the box
            fills it within ``margin``. An explicit distance keeps ``fov`` exact and the box
            centre mid-frame.
        orthographic: a parallel projection (no perspective), the box fitted to the frame.
        margin: share of the frame's width and of its height left free on each side of the
            fitted box.
    """

    azimuth: float = 32.0
    elevation: float = 24.0
    fov: float = 35.0
    distance: float | None = None
    orthographic: bool = False
    margin: float = 0.05


# Named views: the default perspective and three parallel ones along the axes.
VIEWS = {
    "perspective": Camera(),
    "front": Camera(azimuth=0.0, elevation=0.0, orthographic=True),
    "side": Camera(azimuth=90.0, elevation=0.0, orthographic=True),
    "top": Camera(azimuth=0.0, elevation=90.0, orthographic=True),
}


class _View:
    """The camera's world -> pixel map for one box and frame size.

    Camera coordinates: x right, y up, z the depth along the line of sight (> 0 in front of
    the eye). Every pixel's ray is ``o + t d`` with ``d_z = 1``, so ``t`` is the depth.
    """

    def __init__(self, camera: Camera, domain: tuple[float, ...], shape: tuple[int, int]) -> None:
        H, W = shape
        self.shape = shape
        L = np.asarray(domain, dtype=np.float64)
        centre = 0.5 * L
        az, el = math.radians(camera.azimuth), math.radians(camera.elevation)
        back = np.array([math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)])
        right = np.array([math.cos(az), 0.0, -math.sin(az)])
        fwd = -back
        up = np.cross(right, fwd)
        self.rot = np.stack([right, up, fwd])  # world -> camera (rows)
        corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)]) * L
        q = corners - centre
        a, b, c = q @ right, q @ up, q @ back
        m = camera.margin
        diag = float(np.linalg.norm(L))
        self.ortho = bool(camera.orthographic)
        if self.ortho:
            self.eye = centre + back * (diag + 1.0)
            self.f = min((1 - 2 * m) * W / np.ptp(a), (1 - 2 * m) * H / np.ptp(b))
            self.cx = 0.5 * W - self.f * 0.5 * (a.min() + a.max())
            self.cy = 0.5 * H + self.f * 0.5 * (b.min() + b.max())
        else:
            ty = math.tan(math.radians(camera.fov) / 2)
            tx = ty * W / H
            if camera.distance is None:
                d = float(np.max(c + np.maximum(np.abs(a) / tx, np.abs(b) / ty)))
                d = max(d, float(c.max()) + 0.1 * diag)  # a corner on the axis: keep it ahead
                xn, yn = a / (d - c), b / (d - c)
                self.f = min(
                    (1 - 2 * m) * W / np.ptp(xn), (1 - 2 * m) * H / np.ptp(yn), 1e3 * H / ty
                )
                self.cx = 0.5 * W - self.f * 0.5 * (xn.min() + xn.max())
                self.cy = 0.5 * H + self.f * 0.5 * (yn.min() + yn.max())
            else:
                d = float(camera.distance)
                if d - float(c.max()) <= 1e-3 * diag:
                    raise ValueError(
                        f"camera.distance = {d} m puts the eye inside the box (the farthest "
                        f"corner is {float(c.max()):.3f} m from the centre along the view)"
                    )
                self.f = 0.5 * H / ty
                self.cx, self.cy = 0.5 * W, 0.5 * H
            self.eye = centre + back * d
        # Python floats: NumPy float64 scalars would promote float32 particle arrays.
        self.f, self.cx, self.cy = float(self.f), float(self.cx), float(self.cy)
        depth = (corners - self.eye) @ fwd
        self.z_near, self.z_far = float(depth.min()), float(depth.max())
        self.corners = corners

    def to_camera(self, p: np.ndarray) -> np.ndarray:
        """World points (..., 3) m -> camera coordinates (..., 3) m, in the dtype of ``p``."""
        rot, eye = self.rot.astype(p.dtype), self.eye.astype(p.dtype)
        return (p - eye) @ rot.T

    def project(self, cam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Camera points (..., 3) -> (col, row, px per m at their depth), pixel edges at
        integers. Points at or behind the eye get NaN."""
        z = cam[..., 2]
        if self.ortho:
            k = np.full_like(z, self.f)
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                k = np.where(z > 1e-6, self.f / z, np.nan).astype(cam.dtype)
        return self.cx + k * cam[..., 0], self.cy - k * cam[..., 1], k

    def rays(self, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Origins and directions (h, w, 3) in camera coordinates of the rays through pixel
        points (rows (h, 1), cols (1, w), pixel edges at integers); directions have d_z = 1."""
        x = (cols - self.cx) / self.f
        y = -(rows - self.cy) / self.f
        x, y = np.broadcast_arrays(x, y)
        flat, one = np.zeros_like(x), np.ones_like(x)
        if self.ortho:
            return np.stack([x, y, flat], -1), np.stack([flat, flat, one], -1)
        return np.zeros((*x.shape, 3)), np.stack([x, y, one], -1)

    def box(self, cam_points: np.ndarray, pad: float = 1.0):
        """``_window`` round the projections of camera points (n, 3); None if empty or if a
        point lies behind the eye."""
        col, row, _ = self.project(cam_points)
        if not (np.all(np.isfinite(col)) and np.all(np.isfinite(row))):
            return None
        return _window(self.shape, np.stack([col, row], -1), pad)


@functools.lru_cache(maxsize=16)
def _view(camera: Camera, domain: tuple[float, ...], shape: tuple[int, int]) -> _View:
    return _View(camera, domain, shape)


# ---- the box (cached layers) ------------------------------------------------------------
def _window(shape, pts: np.ndarray, pad: float):
    """The pixel window (slices) round (n, 2) (col, row) px points, padded by ``pad`` px and
    clipped to a frame of ``shape``, and its pixel-centre rows (h, 1) and cols (1, w); None
    if empty."""
    H, W = shape
    r0, r1 = max(0, math.floor(pts[:, 1].min() - pad)), min(H, math.ceil(pts[:, 1].max() + pad))
    c0, c1 = max(0, math.floor(pts[:, 0].min() - pad)), min(W, math.ceil(pts[:, 0].max() + pad))
    if r0 >= r1 or c0 >= c1:
        return None
    rows = np.arange(r0, r1, dtype=np.float64)[:, None] + 0.5
    cols = np.arange(c0, c1, dtype=np.float64)[None, :] + 0.5
    return (slice(r0, r1), slice(c0, c1)), rows, cols


def _segment_alpha(shape, p0, p1, width: float, dash: tuple[float, float] | None = None):
    """Window and coverage of an anti-aliased segment p0 -> p1 ((col, row) px), ``width`` px
    wide, dashed with (on, off) px if ``dash`` is given; None if off the frame."""
    box = _window(shape, np.array([p0, p1], dtype=np.float64), width + 1)
    if box is None:
        return None
    win, rows, cols = box
    (c0, r0), (c1, r1) = p0, p1
    dc, dr = c1 - c0, r1 - r0
    length = max(math.hypot(dc, dr), 1e-9)
    t = np.clip(((cols - c0) * dc + (rows - r0) * dr) / (length * length), 0.0, 1.0)
    dist = np.hypot(cols - c0 - t * dc, rows - r0 - t * dr)
    alpha = np.clip(width / 2 - dist + 0.5, 0.0, 1.0)
    if dash is not None:
        on, off = dash
        alpha *= ((t * length) % (on + off)) < on
    return win, alpha


def _polygon_alpha(shape, pts: np.ndarray):
    """Window and coverage of a convex polygon with (n, 2) (col, row) px vertices; None if
    off the frame."""
    box = _window(shape, pts, 1)
    if box is None:
        return None
    win, rows, cols = box
    area = 0.5 * np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1])
    sign = 1.0 if area > 0 else -1.0
    inside = np.full((len(rows), cols.shape[1]), np.inf)
    for p, q in zip(pts, np.roll(pts, -1, axis=0)):
        e = q - p
        n = math.hypot(e[0], e[1])
        if n < 1e-9:
            continue
        # Signed distance (px) to the edge's line, positive inside.
        sd = sign * ((cols - p[0]) * e[1] - (rows - p[1]) * e[0]) / n
        np.minimum(inside, -sd, out=inside)
    return win, np.clip(inside + 0.5, 0.0, 1.0)


def _grid_alpha(view: _View, win, axis: int, level: float, step: float) -> np.ndarray:
    """Coverage over the window ``win`` of grid lines ``step`` m apart on the plane
    x[axis] = level (about 1 px wide)."""
    rows = np.arange(win[0].start, win[0].stop, dtype=np.float64)[:, None] + 0.5
    cols = np.arange(win[1].start, win[1].stop, dtype=np.float64)[None, :] + 0.5
    o, d = view.rays(rows, cols)
    o_w = o @ view.rot + view.eye
    d_w = d @ view.rot
    alpha = np.zeros(np.broadcast_shapes(rows.shape, cols.shape))
    # Rays parallel to the plane give inf and NaN: they lie outside the face, whose coverage
    # multiplies this one.
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = (level - o_w[..., axis]) / d_w[..., axis]
        p = o_w + t[..., None] * d_w
        for k in range(3):
            if k == axis or min(alpha.shape) < 2:
                continue
            g = p[..., k] / step
            dist = np.abs(g - np.rint(g))  # in grid steps
            dgr, dgc = np.gradient(g)
            px = np.hypot(dgr, dgc)  # grid steps per px
            a = np.clip(0.5 - dist / px + 0.5, 0.0, 1.0)
            np.maximum(alpha, np.nan_to_num(a), out=alpha)
    return alpha


def _nice_step(length: float) -> float:
    """A round grid step (1, 2 or 5 x 10^k m) of about an eighth of ``length``."""
    raw = length / 8
    k = 10 ** math.floor(math.log10(raw))
    return min((s * k for s in (1, 2, 5, 10)), key=lambda s: abs(math.log(s / raw)))


@functools.lru_cache(maxsize=16)
def _box_layers(
    view: _View, walls: tuple[str, ...], target_height: float | None, line_px: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The box's two cached layers.

    Returns:
        base: (H, W, 3) uint8, the background with the far wall panels, far edges and the far
            half of the target outline, over which the scene is drawn;
        idx, alpha, premul: the near layer as its covered pixels only, (M,) flat indices,
            (M, 1) coverage and (M, 3) premultiplied colour, composited over the scene.
    """
    H, W = view.shape
    L = view.corners.max(axis=0)
    # Each face: its corners (counter-clockwise seen from outside), outward normal, and
    # whether it turns its front to the eye.
    faces = {}
    for side, (axis, hi) in FACES.items():
        u_ax, v_ax = [k for k in range(3) if k != axis]
        quad = []
        for iu, iv in ((0, 0), (1, 0), (1, 1), (0, 1)):
            p = np.zeros(3)
            p[axis] = hi * L[axis]
            p[u_ax], p[v_ax] = iu * L[u_ax], iv * L[v_ax]
            quad.append(p)
        quad = np.array(quad)
        normal = np.zeros(3)
        normal[axis] = 1.0 if hi else -1.0
        front = float((view.eye - quad.mean(axis=0)) @ normal) > 0
        faces[side] = (quad, front)
    far = (np.zeros((H, W, 3), dtype=np.float32), np.zeros((H, W), dtype=np.float32))
    near = (np.zeros((H, W, 3), dtype=np.float32), np.zeros((H, W), dtype=np.float32))

    def over(layer, part, colour) -> None:
        """Composite ``colour`` with a (window, coverage) ``part`` over a premultiplied
        (rgb, alpha) layer."""
        if part is None:
            return
        win, alpha = part
        rgb, acc = layer[0][win], layer[1][win]
        a = alpha[..., None]
        rgb *= 1 - a
        rgb += a * np.asarray(colour, np.float32)
        acc *= 1 - alpha
        acc += alpha

    def scaled(part, k: float):
        return None if part is None else (part[0], k * part[1])

    def to_px(p):
        col, row, _ = view.project(view.to_camera(np.asarray(p, dtype=np.float64)))
        return np.stack([col, row], -1)

    step = _nice_step(float(L.max()))
    for side in walls:
        quad, front = faces[side]
        poly = _polygon_alpha((H, W), to_px(quad))
        if poly is None:
            continue
        if front:
            over(near, scaled(poly, 0.07), WALL)  # faint glass
        else:
            over(far, scaled(poly, 0.16), WALL)
            axis, hi = FACES[side]
            grid = _grid_alpha(view, poly[0], axis, hi * float(L[axis]), step)
            over(far, (poly[0], 0.35 * poly[1] * grid), GRID)
    # The 12 edges: an edge is near when either of its faces fronts the eye (the silhouette
    # included: nothing inside the box projects across it), a wall edge when either is a wall.
    for axis in range(3):
        others = [k for k in range(3) if k != axis]
        for i in (0, 1):
            for j in (0, 1):
                p0 = np.zeros(3)
                p0[others[0]], p0[others[1]] = i * L[others[0]], j * L[others[1]]
                p1 = p0.copy()
                p1[axis] = L[axis]
                sides = [SIDES[2 * others[0] + i], SIDES[2 * others[1] + j]]
                a, b = to_px(p0), to_px(p1)
                if any(s in walls for s in sides):
                    part, colour = _segment_alpha((H, W), a, b, line_px), WALL
                else:
                    dash = (3 * line_px, 3 * line_px)
                    part = scaled(_segment_alpha((H, W), a, b, 0.75 * line_px, dash), 0.8)
                    colour = OPEN_EDGE
                over(near if any(faces[s][1] for s in sides) else far, part, colour)
    if target_height is not None and 0.0 <= target_height <= L[1]:
        # The dashed loop round the four vertical faces at the target height.
        for side in ("left", "right", "front", "back"):
            quad, front = faces[side]
            axis, hi = FACES[side]
            other = 2 - axis  # the horizontal axis along this face
            p0 = np.zeros(3)
            p0[axis], p0[1] = hi * L[axis], target_height
            p1 = p0.copy()
            p1[other] = L[other]
            part = _segment_alpha((H, W), to_px(p0), to_px(p1), line_px, (4 * line_px,) * 2)
            over(near if front else far, part if front else scaled(part, 0.8), TARGET)
    bg = np.asarray(BACKGROUND, np.float32)
    base = far[0] + bg * (1 - far[1])[..., None]
    base = np.clip(base + 0.5, 0, 255).astype(np.uint8)
    idx = np.flatnonzero(near[1] > 1.0 / 512)
    alpha = near[1].reshape(-1)[idx][:, None]
    premul = near[0].reshape(-1, 3)[idx]
    return base, idx, alpha, premul


# ---- particles ---------------------------------------------------------------------------
@functools.lru_cache(maxsize=8)
def _particle_lut(style: str) -> np.ndarray:
    """Colour table of a particle pixel, indexed by ((base * N_FOG + fog) * N_LAM + lam).

    ``base`` is the material (0 water, 1 jelly) in the ``water`` style, and
    ``speed_level * 2 + material`` in the ``speed`` style.

    Returns:
        (n_base * N_FOG * N_LAM, 3) uint8.
    """
    lam = np.linspace(0.0, 1.0, N_LAM)
    fog = np.linspace(0.0, 1.0, N_FOG)
    if style == "speed":
        s = np.repeat(np.linspace(0.0, 1.0, N_SPEED), 2) * 4.0
        jelly = np.tile([False, True], N_SPEED)
        lit = speed_colors(s, 4.0, jelly).astype(np.float64)
        dark, bright = 0.55 * lit, np.minimum(1.25 * lit + 20, 255)
    else:
        dark = np.array([WATER_CORE, JELLY_REST], dtype=np.float64) * 0.75
        bright = np.array([WATER_EDGE, JELLY_EDGE], dtype=np.float64)
    # Lambert from the dark to the bright colour, plus a small highlight where n.l nears 1.
    shade = AMBIENT + (1 - AMBIENT) * lam
    body = dark[:, None, None, :] + (bright - dark)[:, None, None, :] * shade[None, None, :, None]
    body = body + 70.0 * lam[None, None, :, None] ** 24
    bg = np.asarray(BACKGROUND, dtype=np.float64)
    keep = 1.0 - DEPTH_FADE * fog
    rgb = bg + (body - bg) * keep[None, :, None, None]
    return np.clip(rgb + 0.5, 0, 255).astype(np.uint8).reshape(-1, 3)


def _splat(
    view: _View,
    img: np.ndarray,
    zbuf: np.ndarray,
    x: np.ndarray,
    base: np.ndarray,
    radius: float,
    lut: np.ndarray,
) -> None:
    """Splat particles at world positions ``x`` as lit sphere impostors.

    Each particle covers the pixels of its disc; its depth there bulges towards the eye as a
    sphere's would, so that overlapping particles intersect as balls do. The nearest fragment
    of each pixel wins (``np.minimum.at`` on the depth buffer). The winners' sphere normals,
    smoothed over the screen with a Gaussian of about one particle radius, light the body:
    per-particle normals alone would read as noise of beads two or three pixels wide.

    Args:
        view: the camera.
        img: (H * W, 3) uint8 frame, written where a particle is nearest.
        zbuf: (H, W) float32 depth buffer in m, lowered where a particle is nearest.
        x: (N, 3) float32 positions in m.
        base: (N,) intp colour-table base index of each particle.
        radius: sphere radius in m.
        lut: the colour table of ``_particle_lut``.
    """
    H, W = view.shape
    cam = view.to_camera(x)
    col, row, k = view.project(cam)
    r_px = np.minimum(np.float32(radius) * k, np.float32(MAX_DISC_PX))
    reach = r_px + 1
    ok = (col > -reach) & (col < W + reach) & (row > -reach) & (row < H + reach)  # NaN: False
    if not ok.any():
        return
    col, row, z, k, r_px, base = col[ok], row[ok], cam[ok, 2], k[ok], r_px[ok], base[ok]
    # Pixel offsets that a disc of the largest radius can touch from a centre in its pixel.
    R = math.ceil(float(r_px.max()))
    o = np.arange(-R, R + 1)
    oy, ox = (a.reshape(-1) for a in np.meshgrid(o, o, indexing="ij"))
    reachable = np.maximum(np.abs(ox) - 1, 0) ** 2 + np.maximum(np.abs(oy) - 1, 0) ** 2
    keep = reachable < (float(r_px.max()) + 0.5) ** 2
    ox, oy = ox[keep], oy[keep]
    K = len(ox)
    # A depth buffer padded by P pixels on every side takes every fragment without a bounds
    # test per fragment (N x K of them); the frame is its centre.
    P = 2 * R + 3
    Wp = W + 2 * P
    fc, fr = np.floor(col), np.floor(row)
    anchor = (fr.astype(np.int64) + P) * Wp + (fc.astype(np.int64) + P)
    du = (ox + 0.5).astype(np.float32)[None, :] - (col - fc)[:, None]  # px, pixel - centre
    dv = (oy + 0.5).astype(np.float32)[None, :] - (row - fr)[:, None]
    h2 = (r_px * r_px)[:, None] - du * du
    h2 -= dv * dv  # squared bulge in px^2, > 0 inside the disc
    frag = np.flatnonzero(h2 > 0)
    pi, ki = np.divmod(frag, K)
    flat = np.take(anchor, pi) + np.take(oy * Wp + ox, ki)
    # Sphere impostor: the surface stands sqrt(r^2 - d^2) px nearer, in m by 1 / k.
    bulge = np.sqrt(np.take(h2, frag))
    depth = np.take(z, pi) - bulge * np.take(np.float32(1.0) / k, pi)
    zpad = np.full((H + 2 * P) * Wp, np.inf, dtype=np.float32)
    np.minimum.at(zpad, flat, depth)
    win = np.flatnonzero(depth <= zpad[flat])
    zbuf[:] = zpad.reshape(H + 2 * P, Wp)[P : P + H, P : P + W]
    rr, cc = np.divmod(flat[win], Wp)
    rr -= P
    cc -= P
    inside = (rr >= 0) & (rr < H) & (cc >= 0) & (cc < W)
    win, rr, cc = win[inside], rr[inside], cc[inside]
    if len(win) == 0:
        return
    pw = pi[win]
    inv_r = np.float32(1.0) / r_px[pw]
    nx = du.reshape(-1)[frag[win]] * inv_r  # the winners' sphere normals (x right, y up)
    ny = -dv.reshape(-1)[frag[win]] * inv_r
    dw = depth[win]
    sx, sy, sd, cover = _smooth_at(
        (nx, ny, dw, np.ones_like(nx)), rr, cc, (H, W), max(1.0, float(np.median(r_px)))
    )
    cover = np.maximum(cover, np.float32(1e-6))
    sx /= cover
    sy /= cover
    sd /= cover
    # Screen-space occlusion: a pixel deeper than its neighbourhood (the pool beside a jet in
    # front of it, a crease) is shaded, which sets overlapping bodies apart.
    occluded = np.clip((dw - sd) * np.float32(1.0 / (4 * radius)), 0, 1)
    sz = np.sqrt(np.maximum(np.float32(1.0) - sx * sx - sy * sy, np.float32(0.0)))
    lx, ly, lz = (np.float32(c) for c in _unit(LIGHT_DIR))
    lam = sx * lx
    lam += sy * ly
    lam += sz * lz
    # Where few neighbours cover the screen (the body's outline, a thin jet, spray), a darker
    # rim sets the body off from what lies behind it.
    lam *= np.float32(0.55) + np.float32(0.45) * np.minimum(cover * np.float32(1.6), 1)
    lam *= np.float32(1.0) - np.float32(0.6) * occluded
    np.clip(lam * np.float32(N_LAM - 1) + np.float32(0.5), 0, N_LAM - 1, out=lam)
    fog = (dw - np.float32(view.z_near)) * np.float32(
        (N_FOG - 1) / max(view.z_far - view.z_near, 1e-9)
    )
    np.clip(fog + np.float32(0.5), 0, N_FOG - 1, out=fog)
    idx = base[pw] * N_FOG
    idx += fog.astype(np.intp)
    idx *= N_LAM
    idx += lam.astype(np.intp)
    img[rr * W + cc] = np.take(lut, idx, axis=0)


def _smooth_at(values, rr: np.ndarray, cc: np.ndarray, shape, sigma: float):
    """Gaussian-smoothed screen fields of pixel values, read back at those pixels.

    The values are summed onto cells of about ``sigma`` px, and the dense Gaussian matrices
    of the 2D renderer smooth and resample that grid at every pixel of the values' bounding
    box (two float32 matrix products per field, as its water body).

    Args:
        values: tuple of (M,) float32 values at pixels (rr, cc), each pixel once.
        rr, cc: (M,) int pixel rows and columns.
        shape: (H, W) of the frame.
        sigma: Gaussian sigma in px.

    Returns:
        One (M,) float32 array per value: its smoothed field at (rr, cc); a field of ones
        reads 1 where every pixel around is covered.
    """
    H, W = shape
    cell = int(np.clip(round(sigma), 1, 4))
    hc, wc = -(-H // cell), -(-W // cell)
    ci, cj = rr // cell, cc // cell
    a0, a1 = int(ci.min()), int(ci.max()) + 1
    b0, b1 = int(cj.min()), int(cj.max()) + 1
    p0, p1 = int(rr.min()), int(rr.max()) + 1
    q0, q1 = int(cc.min()), int(cc.max()) + 1
    h, w = a1 - a0, b1 - b0
    cell_idx = (ci - a0) * w + (cj - b0)
    grids = np.stack(
        [np.bincount(cell_idx, v, minlength=h * w).reshape(h, w) for v in values]
    ).astype(np.float32)
    ky = _gauss_matrix(H, hc, cell, round(sigma, 3))[p0:p1, a0:a1]
    kx = _gauss_matrix(W, wc, cell, round(sigma, 3))[q0:q1, b0:b1]
    kxt = np.ascontiguousarray(kx.T)
    pix = (rr - p0) * (q1 - q0) + (cc - q0)
    return tuple((ky @ g @ kxt).reshape(-1)[pix] for g in grids)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


# ---- ball and tube (ray-cast) ----------------------------------------------------------
def _quat_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3), body -> world, of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def _lit(colour, n: np.ndarray, d: np.ndarray, shine: float, power: float) -> np.ndarray:
    """Lambert plus a Blinn highlight: (..., 3) float RGB of ``colour`` under the camera's
    light, for camera-space unit normals ``n`` (..., 3) seen along ray directions ``d``."""
    light = _unit(LIGHT_DIR) * np.array([1.0, 1.0, -1.0])  # z towards the viewer -> depth
    view = -d / np.linalg.norm(d, axis=-1, keepdims=True)
    half = light + view
    half /= np.linalg.norm(half, axis=-1, keepdims=True)
    lam = np.clip(n @ light, 0.0, 1.0)
    spec = np.clip(np.sum(n * half, axis=-1), 0.0, 1.0) ** power
    rgb = np.asarray(colour, dtype=np.float64) * (AMBIENT + (1 - AMBIENT) * lam)[..., None]
    return rgb + 255.0 * shine * spec[..., None]


def _draw_ball(view: _View, img, zbuf, centre: np.ndarray, radius: float, quat: np.ndarray):
    """Ray-cast the ball into ``img`` (H, W, 3) uint8 and ``zbuf`` (H, W)."""
    c = view.to_camera(centre)
    cube = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
    box = view.box(c + radius * cube, 2)
    if box is None or c[2] - radius <= 1e-6:
        return
    win, rows, cols = box
    o, d = view.rays(rows, cols)
    oc = o - c
    A = np.sum(d * d, -1)
    B = np.sum(d * oc, -1)
    C = np.sum(oc * oc, -1) - radius * radius
    disc = B * B - A * C
    hit = disc >= 0
    t = (-B - np.sqrt(np.maximum(disc, 0))) / A
    # Distance of each ray from the centre (m) and the pixel's size there, for the soft rim.
    t_mid = -B / A
    dist = np.linalg.norm(oc + t_mid[..., None] * d, axis=-1)
    px = 1.0 / view.project(np.array([0.0, 0.0, max(c[2], 1e-6)]))[2]
    cover = np.clip((radius - dist) / px + 0.5, 0.0, 1.0)
    depth = np.where(hit, t, t_mid)
    vis = (cover > 0) & (depth < zbuf[win])
    if not vis.any():
        return
    p = o + t[..., None] * d
    n = (p - c) / radius
    n[~hit] = 0.0
    # The octant pattern in the body frame: its sign flips across the three body planes.
    nb = n @ (view.rot @ _quat_matrix(quat))
    eps = 0.06
    pattern = np.prod(np.clip(nb / eps, -1.0, 1.0), axis=-1)
    colour = (
        np.asarray(BALL, float)
        + (np.asarray(BALL_DARK, float) - BALL) * (0.5 - 0.5 * pattern)[..., None]
    )
    rgb = _lit(colour, n, d, shine=0.35, power=40)
    # A dark rim about 1.2 px wide just inside the silhouette.
    rim = np.clip((dist - (radius - 1.2 * px)) / px + 0.5, 0.0, 1.0)[..., None]
    rgb = rgb + (np.asarray(BALL_OUTLINE, float) - rgb) * rim
    region = img[win]
    a = np.where(vis, cover, 0.0)[..., None]
    region[:] = np.clip(region + (rgb - region) * a + 0.5, 0, 255).astype(np.uint8)
    zbuf[win] = np.where(vis & (cover >= 0.5), depth, zbuf[win])


def _draw_tube(view: _View, img, zbuf, base: np.ndarray, axis: np.ndarray, length: float,
               radius: float, wall: float) -> None:  # fmt: skip
    """Ray-cast the tube (a cylinder on ``base`` along unit ``axis``, open at the outlet
    where its bore of radius ``radius - wall`` shows) into ``img`` and ``zbuf``."""
    # Its bounding box: the two end discs' extents along each world axis.
    ext = radius * np.sqrt(np.clip(1 - axis * axis, 0, 1))
    top = base + length * axis
    lo, hi = np.minimum(base, top) - ext, np.maximum(base, top) + ext
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])  # fmt: skip
    box = view.box(view.to_camera(corners), 2)
    if box is None:
        return
    win, rows, cols = box
    o, d = view.rays(rows, cols)
    b, a = view.to_camera(base), view.rot @ axis
    w = o - b
    da, wa = d @ a, w @ a
    dp = d - da[..., None] * a
    wp = w - wa[..., None] * a
    A = np.maximum(np.sum(dp * dp, -1), 1e-12)
    B = np.sum(dp * wp, -1)

    def roots(r):
        disc = B * B - A * (np.sum(wp * wp, -1) - r * r)
        sq = np.sqrt(np.maximum(disc, 0))
        return disc >= 0, (-B - sq) / A, (-B + sq) / A

    hit, t1, t2 = roots(radius)
    s1 = wa + t1 * da
    side = hit & (s1 >= 0) & (s1 <= length)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_cap = (length - wa) / da
    cap = hit & ~side & (s1 > length) & (t_cap >= t1) & (t_cap <= t2)
    t_cap = np.where(np.isfinite(t_cap), t_cap, 0.0)  # rays across the axis: never the cap
    rho = np.linalg.norm(wp + t_cap[..., None] * dp, axis=-1)
    r_in = max(radius - wall, 0.0)
    bore = cap & (rho < r_in)
    _, _, t_in = roots(r_in)
    depth = np.where(side, t1, np.where(bore, t_in, t_cap))
    vis = (side | cap) & (depth < zbuf[win])
    if not vis.any():
        return
    n = (wp + t1[..., None] * dp) / radius  # the outer wall's normal
    n = np.where(cap[..., None], a, n)
    rgb = _lit(TUBE, n, d, shine=0.45, power=24)
    # The bore darkens with its depth below the outlet.
    s_in = np.clip((wa + t_in * da) / length, 0.0, 1.0)
    bore_rgb = np.asarray(TUBE_BORE, float) * (0.35 + 0.65 * s_in)[..., None]
    rgb = np.where(bore[..., None], bore_rgb, rgb)
    region = img[win]
    region[vis] = np.clip(rgb[vis] + 0.5, 0, 255).astype(np.uint8)
    zbuf[win] = np.where(vis, depth, zbuf[win])


def _draw_ring(view: _View, img, zbuf, centre, radius: float, line_px: float) -> None:
    """A dashed red ring (the target) of ``radius`` m, level, round world point ``centre``,
    depth-tested dash by dash: the ball hides its far half and passes through it when it
    reaches the target height."""
    n_dash = 16
    angles = np.linspace(0.0, 2 * np.pi, 2 * n_dash + 1)
    pts = np.asarray(centre, float) + radius * np.column_stack(
        [np.cos(angles), np.zeros_like(angles), np.sin(angles)]
    )
    cam = view.to_camera(pts)
    col, row, _ = view.project(cam)
    for i in range(0, 2 * n_dash, 2):  # every other arc: the dashes
        if not np.all(np.isfinite(col[i : i + 2])):
            continue
        part = _segment_alpha(view.shape, (col[i], row[i]), (col[i + 1], row[i + 1]), line_px)
        if part is None:
            continue
        win, alpha = part
        z = 0.5 * (cam[i, 2] + cam[i + 1, 2])
        a = np.where(z < zbuf[win], alpha, 0.0)[..., None]
        region = img[win]
        region[:] = (region + (np.asarray(TARGET, float) - region) * a + 0.5).astype(np.uint8)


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
    base, near_idx, near_a, near_rgb = _box_layers(view, tuple(sorted(set(walls))),
                                                   target_height, line_px)  # fmt: skip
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
