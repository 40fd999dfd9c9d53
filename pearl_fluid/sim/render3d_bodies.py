"""What the 3D renderer draws into the depth buffer: the particles, the tube, the ball and the
target ring round it.

It holds the light and the shading constants; the particles' splatting (``_splat``: sphere
impostor discs whose nearest fragment wins each pixel, their normals smoothed on the screen by
``_smooth_at``, their colours gathered from the cached table of ``_particle_lut``); the
analytic ray-casting of the tube (``_draw_tube``) and of the ball with its body-frame octant
pattern (``_draw_ball``); and the depth-tested dashed ring at the target height
(``_draw_ring``). Each function draws in place into the frame and z-buffer that
``render3d.render_scene_3d`` hands it, through a ``render3d_view._View``, and none checks its
input: ``render3d`` validates at the boundary.

One of the three modules of the 3D renderer; reading order: ``render3d`` (conventions, layers,
costs, the frame's assembly), then ``render3d_view``, then this module.
"""

from __future__ import annotations

import functools
import math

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
    WATER_CORE,
    WATER_EDGE,
    _gauss_matrix,
    speed_colors,
)
from .render3d_view import _segment_alpha, _View

BALL_DARK = (150, 86, 22)  # the ball's alternate octants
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


# ---- ball and tube (ray-cast), the target ring ------------------------------------------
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
