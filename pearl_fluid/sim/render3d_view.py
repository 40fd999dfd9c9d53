"""The 3D renderer's camera and box: where a world point lands on the screen, and the box drawn
behind and in front of the scene.

It holds ``Camera`` and the named ``VIEWS``; ``_View``, the world -> camera -> pixel map of one
camera, box and frame size (cached by ``_view``), with the pixel rays that the ray-cast bodies
trace; the screen-space coverage helpers (the pixel window round points, anti-aliased segments,
convex polygons, a metric grid on a plane); and ``_box_layers``, the box's two layers cached
per camera, frame size, walls and target height: the far one (background, far wall panels with
their grid, far edges, the back of the target outline) and the near one (near edges, the front
of the target outline, faint glass on near walls).

One of the three modules of the 3D renderer; reading order: ``render3d`` (conventions, layers,
costs, the frame's assembly), then this module, then ``render3d_bodies``. It imports neither.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .render import BACKGROUND, NET, TARGET, WALL

SIDES = ("left", "right", "bottom", "top", "front", "back")
# Side -> (axis, 0 for the face at coordinate 0, 1 for the face at the domain's length).
FACES = {side: (i // 2, i % 2) for i, side in enumerate(SIDES)}

OPEN_EDGE = (96, 104, 122)  # edges between two open sides (dashed)
GRID = (120, 128, 146)  # the metric grid on far wall panels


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


# ---- screen-space coverage ---------------------------------------------------------------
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


# ---- the box (cached layers) ------------------------------------------------------------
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
    view: _View,
    walls: tuple[str, ...],
    target_height: float | None,
    line_px: float,
    floor_height: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The box's two cached layers.

    Returns:
        base: (H, W, 3) uint8, the background with the far wall panels, far edges, the far
            half of the target outline and the net (a dotted grey loop round the box at
            ``floor_height`` with a dotted mesh across it), over which the scene is drawn;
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
    if floor_height is not None and 0.0 <= floor_height <= L[1]:
        # The net: behind everything drawn later (water passes through it, the ball rests on
        # it), its loop as the 2D renderer's dotted line and a mesh at the grid's step.
        dots = (1.2 * line_px, 2.4 * line_px)
        for side in ("left", "right", "front", "back"):
            axis, hi = FACES[side]
            other = 2 - axis
            p0 = np.zeros(3)
            p0[axis], p0[1] = hi * L[axis], floor_height
            p1 = p0.copy()
            p1[other] = L[other]
            part = _segment_alpha((H, W), to_px(p0), to_px(p1), line_px, dots)
            over(far, scaled(part, 0.9), NET)
        for axis in (0, 2):
            other = 2 - axis
            for u in np.arange(step, float(L[axis]) - 1e-9, step):
                p0 = np.zeros(3)
                p0[axis], p0[1] = u, floor_height
                p1 = p0.copy()
                p1[other] = L[other]
                part = _segment_alpha((H, W), to_px(p0), to_px(p1), 0.75 * line_px, dots)
                over(far, scaled(part, 0.45), NET)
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
