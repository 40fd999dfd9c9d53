"""Pure-NumPy renderer of a BallLift scene: the fluid as a body of water, ball, tube, box, HUD.

No Taichi, no GUI: ``render_scene`` turns the solver's read-outs (plain arrays and dicts) into
an RGB frame uint8 (H, W, 3), so the same code serves ``env.render()``, videos and the human
play window. World coordinates are metres with y up; the frame's row 0 is the top of the box.

The fluid (``style``):

- ``"water"`` (default): the particles are splatted (bilinear) onto a grid of 1 to 4 pixels per
  cell, and one matrix product per axis smooths that grid with a Gaussian (sigma = one particle
  spacing) and samples it at every pixel. The result, normalised so that a block of resting
  water reads 1, fades in through a smooth step into a body with a soft edge: light blue at
  the rim, deeper blue inside, lit from the top left along the density's slope. A jet a few
  particles wide, or stretched to rows twice the rest spacing apart, reads as one stream; a
  lone particle (spray) as a faint droplet.
- ``"speed"``: the same body, coloured by the smoothed particle speed (dark blue at rest ->
  cyan -> white at ``speed_scale``).
- ``"particles"``: every particle as a square dot coloured by its speed (the solver's view).

Jelly is tinted warm in every style. The ball is a shaded gold disc with a dark outline and a
radius mark that shows its rotation; the tube a grey nozzle with its bore; the target height a
dashed red line, the ball's net a dotted grey one. Sides of the box listed in ``walls`` are
drawn as hatched bars; open sides are left undrawn, so water and ball visibly leave through
them. The HUD prints text lines with a built-in 3x5 pixel font on a darkened panel, scaled with
the frame width.

Costs: splatting is O(particles); the smoothing is two dense float32 matrix products over the
rows and columns the fluid occupies; the pixel colours come from one gather in a cached colour
table indexed by the quantised density, slope (and speed), because per-pixel colour arithmetic
over an RGB axis is several times slower in NumPy. ``experiments/bench_display.py`` measures
the ms per frame.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

STYLES = ("water", "speed", "particles")
SIDES = ("left", "right", "bottom", "top")

BACKGROUND = (16, 20, 31)
WATER_EDGE = (120, 196, 242)  # rim of the water body
WATER_CORE = (26, 92, 186)  # deep inside it
JELLY_REST = (150, 30, 60)
JELLY_EDGE = (240, 150, 90)  # rim of a jelly body (the "water" style)
JELLY_FAST = (250, 230, 80)
BALL = (236, 184, 48)
BALL_OUTLINE = (28, 20, 6)
BALL_MARK = (60, 40, 10)
TUBE = (170, 174, 182)
TUBE_OUTLINE = (40, 44, 52)
TUBE_BORE = (78, 82, 92)
TARGET = (220, 50, 50)
NET = (150, 154, 162)
WALL = (150, 156, 170)
WALL_HATCH = (80, 86, 100)
HUD = (240, 240, 240)
# The speed colour map: at rest, at half ``speed_scale``, at ``speed_scale`` and above.
SPEED_LO = (20, 60, 160)
SPEED_MID = (40, 200, 240)
SPEED_HI = (245, 250, 255)

# Smoothing width (Gaussian sigma) of the fluid body in particle spacings s. Rows of particles
# a period T apart sum to a density rippling by 2 exp(-2 pi^2 sigma^2 / T^2) of its mean: 1e-8
# at rest (T = s), 1.4 % for a jet stretched to T = 2 s, so neither shows stripes.
SMOOTHING = 1.0
# Normalised density (1 = resting water) over which the body fades in: its soft edge. A lone
# particle peaks at 1 / (2 pi SMOOTHING^2) = 0.16, inside it: a faint droplet.
EDGE = (0.08, 0.26)
# Normalised density from which the body has its deep colour: a jet stretched to half its rest
# density still reads as one body of water, not as bands of rim colour.
FULL = 0.6
# Brightness swing of the light from the top left on the fluid's slopes.
LIGHT = 0.25

# 3x5 bitmap font: 5 rows of 3 bits per glyph (lower case is drawn as upper case).
_FONT_ROWS = {
    "0": "111 101 101 101 111", "1": "010 110 010 010 111", "2": "111 001 111 100 111",
    "3": "111 001 111 001 111", "4": "101 101 111 001 001", "5": "111 100 111 001 111",
    "6": "111 100 111 101 111", "7": "111 001 001 010 010", "8": "111 101 111 101 111",
    "9": "111 101 111 001 111", "A": "010 101 111 101 101", "B": "110 101 110 101 110",
    "C": "011 100 100 100 011", "D": "110 101 101 101 110", "E": "111 100 110 100 111",
    "F": "111 100 110 100 100", "G": "011 100 101 101 011", "H": "101 101 111 101 101",
    "I": "111 010 010 010 111", "J": "001 001 001 101 010", "K": "101 101 110 101 101",
    "L": "100 100 100 100 111", "M": "101 111 111 101 101", "N": "110 101 101 101 101",
    "O": "010 101 101 101 010", "P": "110 101 110 100 100", "Q": "010 101 101 110 011",
    "R": "110 101 110 101 101", "S": "011 100 010 001 110", "T": "111 010 010 010 010",
    "U": "101 101 101 101 111", "V": "101 101 101 101 010", "W": "101 101 111 111 101",
    "X": "101 101 010 101 101", "Y": "101 101 010 010 010", "Z": "111 001 010 100 111",
    ".": "000 000 000 000 010", ":": "000 010 000 010 000", "-": "000 000 111 000 000",
    "=": "000 111 000 111 000", "/": "001 001 010 100 100", "+": "000 010 111 010 000",
    "(": "010 100 100 100 010", ")": "010 001 001 001 010", "%": "101 001 010 100 101",
    "_": "000 000 000 000 111", "*": "000 101 010 101 000", " ": "000 000 000 000 000",
}  # fmt: skip
FONT: dict[str, np.ndarray] = {
    ch: np.array([[c == "1" for c in row] for row in rows.split()], dtype=bool)
    for ch, rows in _FONT_ROWS.items()
}


@functools.cache
def _glyph(ch: str, scale: int) -> np.ndarray:
    """The glyph of ``ch`` (space if unknown) scaled up ``scale`` times, as a bool mask."""
    return np.kron(FONT.get(ch, FONT[" "]), np.ones((scale, scale), dtype=bool))


def _smoothstep(lo: float, hi: float, x: np.ndarray) -> np.ndarray:
    """0 below ``lo``, 1 above ``hi``, a C1 cubic between (in the dtype of ``x``)."""
    t = x - x.dtype.type(lo)
    t *= x.dtype.type(1.0 / (hi - lo))
    np.clip(t, 0.0, 1.0, out=t)
    out = t * t
    t *= -2.0
    t += 3.0
    out *= t
    return out


def speed_colors(speed: np.ndarray, scale: float, jelly: np.ndarray | None = None) -> np.ndarray:
    """Colour from speed: water dark blue -> cyan -> white, jelly dark red -> yellow.

    Args:
        speed: (...) speeds in m/s (per particle or per pixel).
        scale: speed (m/s) that maps to the brightest colour, > 0.
        jelly: (...) bool or weight in [0, 1] of the jelly colour map, or None (water).

    Returns:
        (..., 3) uint8 colours.
    """
    return np.clip(_speed_rgb(np.asarray(speed, dtype=np.float64), scale, jelly), 0, 255).astype(
        np.uint8
    )


def _speed_rgb(speed: np.ndarray, scale: float, jelly: Any = None) -> np.ndarray:
    """``speed_colors`` as float RGB (..., 3) in [0, 255], in the dtype of ``speed``."""
    s = np.clip(speed / max(scale, 1e-12), 0.0, 1.0)[..., None]
    lo, mid, hi = (np.asarray(c, dtype=speed.dtype) for c in (SPEED_LO, SPEED_MID, SPEED_HI))
    # Piecewise linear: dark blue (s = 0) -> cyan (s = 0.5) -> white (s = 1).
    rgb = np.where(s < 0.5, lo + (mid - lo) * (2 * s), mid + (hi - mid) * (2 * s - 1))
    if jelly is not None:
        w = np.asarray(jelly, dtype=speed.dtype)[..., None]
        warm = (
            np.asarray(JELLY_REST, speed.dtype)
            + (np.asarray(JELLY_FAST, speed.dtype) - np.asarray(JELLY_REST, speed.dtype)) * s
        )
        rgb = rgb + (warm - rgb) * w
    return rgb


@functools.lru_cache(maxsize=32)
def _gauss_matrix(n_px: int, n_cells: int, cell_px: int, sigma_px: float) -> np.ndarray:
    """(n_px, n_cells) float32: 1D Gaussian weight (1/px) from each cell centre to each pixel."""
    p = np.arange(n_px) + 0.5
    c = (np.arange(n_cells) + 0.5) * cell_px
    d = (p[:, None] - c[None, :]) / sigma_px
    k = np.exp(-0.5 * d * d) / (math.sqrt(2.0 * math.pi) * sigma_px)
    # Cut at 4 sigma: the tail would otherwise hold float32 subnormals, which are slow.
    k[np.abs(d) > 4.0] = 0.0
    return k.astype(np.float32)


# Levels of the fluid's colour table: normalised density over [0, 1] (full water and above
# share the last level; the soft edge spans 23 levels), lit slope over [-1, 1], speed over
# [0, speed_scale], jelly share over [0, 1].
N_RHO, N_SLOPE, N_SPEED, N_JELLY = 128, 16, 32, 8


@functools.lru_cache(maxsize=16)
def _fluid_lut(style: str, jelly: bool, background: tuple[int, ...]) -> np.ndarray:
    """Colour table of a fluid pixel, composited over ``background``.

    Returns:
        (N_RHO * N_SLOPE [* N_SPEED if style is "speed"] [* N_JELLY if jelly], 3) uint8,
        indexed by ((i_rho * N_SLOPE + i_slope) * N_SPEED + i_speed) * N_JELLY + i_jelly.
    """
    rho = np.linspace(0.0, 1.0, N_RHO)
    slope = np.linspace(-1.0, 1.0, N_SLOPE)
    speed = np.linspace(0.0, 1.0, N_SPEED) if style == "speed" else np.zeros(1)
    share = np.linspace(0.0, 1.0, N_JELLY) if jelly else np.zeros(1)
    r, sl, v, j = np.meshgrid(rho, slope, speed, share, indexing="ij")
    alpha = _smoothstep(EDGE[0], EDGE[1], r)[..., None]
    if style == "speed":
        body = _speed_rgb(v, 1.0, j)
    else:
        depth = _smoothstep(EDGE[1], FULL, r)[..., None]
        edge, core = np.asarray(WATER_EDGE, float), np.asarray(WATER_CORE, float)
        body = edge + (core - edge) * depth
        jelly_body = (
            np.asarray(JELLY_EDGE, float)
            + (np.asarray(JELLY_REST, float) - np.asarray(JELLY_EDGE, float)) * depth
        )
        body = body + (jelly_body - body) * j[..., None]
    body = body * (1.0 + LIGHT * sl)[..., None]
    bg = np.asarray(background, dtype=float)
    rgb = bg + (body - bg) * alpha
    return np.clip(rgb + 0.5, 0, 255).astype(np.uint8).reshape(-1, 3)


class Canvas:
    """An RGB image with a world -> pixel map for a rectangular domain.

    Args:
        domain: (width, height) of the world window in m (its origin is the lower-left corner).
        width_px: image width in pixels; the height follows the domain's aspect ratio.
        background: RGB fill colour.
    """

    def __init__(self, domain: Sequence[float], width_px: int = 512, background=BACKGROUND) -> None:
        if isinstance(width_px, bool) or not isinstance(width_px, int | np.integer):
            raise ValueError(f"width_px must be an int >= 16, got {width_px!r}")
        if width_px < 16:
            raise ValueError(f"width_px must be an int >= 16, got {width_px!r}")
        w, h = float(domain[0]), float(domain[1])
        if not (w > 0 and h > 0 and math.isfinite(w) and math.isfinite(h)):
            raise ValueError(f"domain must be two positive lengths in m, got {tuple(domain)}")
        self.domain = (w, h)
        self.scale = width_px / w  # pixels per m
        self.shape = (max(1, round(h * self.scale)), int(width_px))
        self.background = tuple(int(c) for c in background)
        self.img = np.empty((*self.shape, 3), dtype=np.uint8)
        # Filled row by row from one row: broadcasting an RGB triple over the image is slow.
        row = np.empty((self.shape[1], 3), dtype=np.uint8)
        row[:] = self.background
        self.img[:] = row
        # Line width in px that reads alike at every frame size (1.5 px at 256 px).
        self.line_px = max(1.5, 1.5 * width_px / 256)

    def to_px(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points (..., 2) in m -> (row, col) float pixel coordinates (edges at integers)."""
        xy = np.asarray(xy, dtype=np.float64)
        col = xy[..., 0] * self.scale
        row = (self.domain[1] - xy[..., 1]) * self.scale
        return row, col

    # ---- compositing -------------------------------------------------------------------
    def _box(self, center_rc: tuple[float, float], reach_px: float):
        """Slices of the pixel box within ``reach_px`` of a (row, col) point, clipped to the
        image, and its pixel-centre coordinates (rows (h, 1), cols (1, w)); None if empty."""
        H, W = self.shape
        r, c = center_rc
        r0, r1 = max(0, math.floor(r - reach_px)), min(H, math.ceil(r + reach_px))
        c0, c1 = max(0, math.floor(c - reach_px)), min(W, math.ceil(c + reach_px))
        if r0 >= r1 or c0 >= c1:
            return None
        rows = (np.arange(r0, r1) + 0.5)[:, None]
        cols = (np.arange(c0, c1) + 0.5)[None, :]
        return (slice(r0, r1), slice(c0, c1)), rows, cols

    def blend(self, window: tuple[slice, slice], alpha: np.ndarray, color) -> None:
        """Paint ``color`` (RGB, or an (h, w, 3) array) over ``window`` with coverage ``alpha``."""
        region = self.img[window]
        a = np.clip(alpha, 0.0, 1.0, dtype=np.float32)[..., None]
        base = region.astype(np.float32)
        region[:] = base + (np.asarray(color, dtype=np.float32) - base) * a + 0.5

    # ---- primitives (anti-aliased: coverage from the distance to the edge in px) ---------
    def points(self, xy: np.ndarray, colors: np.ndarray, size: int = 2) -> None:
        """Splat (N, 2) world points as ``size`` x ``size`` pixel squares of (N, 3) colours."""
        if len(xy) == 0:
            return
        row, col = self.to_px(xy)
        r0 = np.floor(row - size / 2 + 0.5).astype(np.int64)
        c0 = np.floor(col - size / 2 + 0.5).astype(np.int64)
        H, W = self.shape
        for dr in range(size):
            for dc in range(size):
                r, c = r0 + dr, c0 + dc
                ok = (r >= 0) & (r < H) & (c >= 0) & (c < W)
                self.img[r[ok], c[ok]] = colors[ok]

    def disc(
        self,
        center: Sequence[float],
        radius: float,
        color,
        outline=None,
        outline_px: float = 0.0,
        shade: float = 0.0,
    ) -> None:
        """Fill a disc (world centre and radius in m), optionally outlined and shaded.

        Args:
            center: (x, y) in m.
            radius: in m.
            color: fill RGB.
            outline: RGB of a ring ``outline_px`` wide just inside the edge, or None.
            outline_px: ring width in px.
            shade: brightness swing of a light from the top left, 0 = flat.
        """
        rc = self.to_px(np.asarray(center, dtype=np.float64))
        r_px = float(radius) * self.scale
        box = self._box((float(rc[0]), float(rc[1])), r_px + 1)
        if box is None:
            return
        win, rows, cols = box
        dr, dc = rows - rc[0], cols - rc[1]
        dist = np.hypot(dr, dc)
        inner = r_px - (outline_px if outline is not None else 0.0)
        if outline is not None:
            self.blend(win, r_px - dist + 0.5, outline)
        fill = np.broadcast_to(np.asarray(color, dtype=np.float64), (*dist.shape, 3))
        if shade:
            # Lambert-like term: brighter towards the top left, darker at the bottom right.
            light = -(dr + dc) / (math.sqrt(2.0) * max(r_px, 1e-9))
            fill = np.clip(fill * (1.0 + shade * light)[..., None], 0, 255)
        self.blend(win, inner - dist + 0.5, fill)

    def rotated_rect(
        self,
        center: Sequence[float],
        half: Sequence[float],
        angle: float,
        color,
        outline=None,
        outline_px: float = 0.0,
    ) -> None:
        """Fill a rectangle of half extents (hx, hy) m rotated by ``angle`` rad (CCW)."""
        rc = self.to_px(np.asarray(center, dtype=np.float64))
        hx, hy = float(half[0]) * self.scale, float(half[1]) * self.scale
        box = self._box((float(rc[0]), float(rc[1])), math.hypot(hx, hy) + 1)
        if box is None:
            return
        win, rows, cols = box
        dx, dy = cols - rc[1], -(rows - rc[0])  # px, y up
        ca, sa = math.cos(angle), math.sin(angle)
        u = ca * dx + sa * dy
        v = -sa * dx + ca * dy
        # Distance outside the box (negative inside), exact enough for a 1 px soft edge.
        sd = np.maximum(np.abs(u) - hx, np.abs(v) - hy)
        if outline is not None:
            self.blend(win, 0.5 - sd, outline)
            sd = sd + outline_px
        self.blend(win, 0.5 - sd, color)

    def segment(self, a: Sequence[float], b: Sequence[float], color, width_px: float = 1.5) -> None:
        """Draw a world segment a -> b (m) of ``width_px`` pixels."""
        ra, ca_ = (float(t) for t in self.to_px(np.asarray(a, dtype=np.float64)))
        rb, cb = (float(t) for t in self.to_px(np.asarray(b, dtype=np.float64)))
        mid = (0.5 * (ra + rb), 0.5 * (ca_ + cb))
        box = self._box(mid, 0.5 * math.hypot(rb - ra, cb - ca_) + width_px + 1)
        if box is None:
            return
        win, rows, cols = box
        d_r, d_c = rb - ra, cb - ca_
        L2 = max(d_r * d_r + d_c * d_c, 1e-12)
        t = np.clip(((rows - ra) * d_r + (cols - ca_) * d_c) / L2, 0.0, 1.0)
        dist = np.hypot(rows - ra - t * d_r, cols - ca_ - t * d_c)
        self.blend(win, width_px / 2 - dist + 0.5, color)

    def hline_dashed(
        self, y: float, color, dash_px: int = 6, gap_px: int | None = None, width_px: int = 1
    ) -> None:
        """Dashed horizontal line across the image at world height ``y`` (m): dashes of
        ``dash_px`` pixels, gaps of ``gap_px`` (default the same), ``width_px`` rows thick."""
        row = int(np.rint(self.to_px(np.array([0.0, y]))[0])) - width_px // 2
        r0, r1 = max(0, row), min(self.shape[0], row + width_px)
        if r0 < r1:
            cols = np.arange(self.shape[1])
            period = dash_px + (dash_px if gap_px is None else gap_px)
            on = (cols % period) < dash_px
            self.img[r0:r1, on] = color

    def wall(self, side: str, thickness_px: int) -> None:
        """A hatched bar along ``side`` (``left/right/bottom/top``) of the image: a wall."""
        H, W = self.shape
        t = max(1, min(int(thickness_px), H, W))
        win = {
            "top": (slice(0, t), slice(0, W)),
            "bottom": (slice(H - t, H), slice(0, W)),
            "left": (slice(0, H), slice(0, t)),
            "right": (slice(0, H), slice(W - t, W)),
        }[side]
        region = self.img[win]
        rr, cc = np.mgrid[win[0], win[1]]
        period = max(4, 2 * t)
        hatch = ((rr + cc) % period) < period // 2
        region[:] = WALL
        region[hatch] = WALL_HATCH

    def text(
        self, lines: Sequence[str], origin=(3, 3), scale: int = 2, color=HUD, panel: bool = True
    ) -> None:
        """Print text lines with the 3x5 font from the top-left ``origin`` (row, col) pixels.

        Unknown characters are drawn as spaces; ``panel`` darkens the box behind the text so it
        stays readable over water.
        """
        if not lines:
            return
        H, W = self.shape
        pad = scale
        if panel:
            width = max(len(line) for line in lines) * 4 * scale - scale
            height = len(lines) * 7 * scale - 2 * scale
            r0, c0 = max(0, origin[0] - pad), max(0, origin[1] - pad)
            r1, c1 = min(H, origin[0] + height + pad), min(W, origin[1] + width + pad)
            if r0 < r1 and c0 < c1:
                box = self.img[r0:r1, c0:c1]
                box[:] = (box * 0.35 + np.asarray(BACKGROUND) * 0.3).astype(np.uint8)
        r = origin[0]
        for line in lines:
            c = origin[1]
            for ch in line.upper():
                big = _glyph(ch, scale)
                gh, gw = big.shape
                if r + gh <= H and c + gw <= W:
                    region = self.img[r : r + gh, c : c + gw]
                    region[big] = color
                c += (3 + 1) * scale
            r += (5 + 2) * scale

    # ---- the fluid -----------------------------------------------------------------------
    def fluid(
        self,
        x: np.ndarray,
        speed: np.ndarray,
        jelly: np.ndarray,
        spacing: float,
        style: str,
        speed_scale: float,
    ) -> None:
        """Draw particles at (N, 2) world positions ``x`` as a continuous body (see the module
        docstring): ``speed`` (N,) in m/s, ``jelly`` (N,) bool, ``spacing`` the particles'
        rest spacing in m. The body is composited over the background colour, so it is the
        first layer drawn."""
        H, W = self.shape
        s_px = spacing * self.scale
        sigma = max(SMOOTHING * s_px, 0.7)  # px; below ~0.7 px a lattice would alias
        # Cells of about one sigma: bilinear splatting keeps each particle's centre exact, so
        # the cell size only limits detail finer than the smoothing itself.
        cell = int(np.clip(round(sigma), 1, 4))
        hc, wc = -(-H // cell), -(-W // cell)
        row, col = self.to_px(x)
        u, v = col / cell - 0.5, row / cell - 0.5  # cell coordinates (centres at integers)
        i0, j0 = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
        fu, fv = u - i0, v - j0
        channels = [np.ones(len(x))]
        if style == "speed":
            channels.append(speed)
        any_jelly = bool(np.any(jelly))
        if any_jelly:
            channels.append(jelly.astype(np.float64))
        grid = np.zeros((len(channels), hc * wc), dtype=np.float64)
        for dj, wj in ((0, 1 - fv), (1, fv)):
            for di, wi in ((0, 1 - fu), (1, fu)):
                jj, ii = j0 + dj, i0 + di
                ok = (jj >= 0) & (jj < hc) & (ii >= 0) & (ii < wc)
                flat, w = jj[ok] * wc + ii[ok], (wj * wi)[ok]
                for k, ch in enumerate(channels):
                    grid[k] += np.bincount(flat, w * ch[ok], minlength=hc * wc)
        grid = grid.reshape(len(channels), hc, wc).astype(np.float32)
        occupied_r = np.flatnonzero(grid[0].any(axis=1))
        occupied_c = np.flatnonzero(grid[0].any(axis=0))
        if len(occupied_r) == 0:
            return
        # Only the rows and columns the fluid occupies, and the pixels within 4 sigma of them.
        a0, a1 = int(occupied_r[0]), int(occupied_r[-1]) + 1
        b0, b1 = int(occupied_c[0]), int(occupied_c[-1]) + 1
        reach = 4 * sigma
        p0, p1 = max(0, int(a0 * cell - reach)), min(H, math.ceil(a1 * cell + reach))
        q0, q1 = max(0, int(b0 * cell - reach)), min(W, math.ceil(b1 * cell + reach))
        ky = _gauss_matrix(H, hc, cell, round(sigma, 4))[p0:p1, a0:a1]
        kx = _gauss_matrix(W, wc, cell, round(sigma, 4))[q0:q1, b0:b1]
        # Per channel and contiguous, so that NumPy hands each product to BLAS.
        kxt = np.ascontiguousarray(kx.T)
        field = np.stack([ky @ np.ascontiguousarray(g[a0:a1, b0:b1]) @ kxt for g in grid])
        # Quantise (density, lit slope[, speed][, jelly share]) into an index of the colour
        # table: one gather gives the RGB pixels, where mixing colours per pixel would cost
        # several times more in NumPy.
        count = field[0]
        height = np.minimum(count, np.float32(1.0 / (s_px * s_px)))
        height *= np.float32(s_px * s_px)  # normalised density, 1 = resting water and above
        # Light from the top left: the density as a height map, its slope towards the light
        # (a one-sided diagonal difference; np.gradient costs more than the smoothing).
        slope = np.zeros_like(height)
        np.subtract(height[1:, 1:], height[:-1, :-1], out=slope[1:, 1:])
        slope *= np.float32(0.6 * sigma * (N_SLOPE - 1) / 2)
        slope += np.float32((N_SLOPE - 1) / 2 + 0.5)
        np.clip(slope, 0, N_SLOPE - 1, out=slope)
        height *= np.float32(N_RHO - 1)
        height += np.float32(0.5)
        idx = height.astype(np.intp)
        idx *= N_SLOPE
        idx += slope.astype(np.intp)
        if style == "speed" or any_jelly:
            inv_count = np.float32(1.0) / np.maximum(count, np.float32(1e-12))
        if style == "speed":
            v = field[1] * inv_count
            v *= np.float32((N_SPEED - 1) / speed_scale)
            np.clip(v + np.float32(0.5), 0, N_SPEED - 1, out=v)
            idx *= N_SPEED
            idx += v.astype(np.intp)
        if any_jelly:
            j = field[-1] * inv_count
            np.clip(j * np.float32(N_JELLY - 1) + np.float32(0.5), 0, N_JELLY - 1, out=j)
            idx *= N_JELLY
            idx += j.astype(np.intp)
        rgb = np.take(_fluid_lut(style, any_jelly, self.background), idx, axis=0)
        self.img[p0:p1, q0:q1] = rgb


def render_scene(
    domain: Sequence[float],
    particles: Mapping[str, np.ndarray] | None,
    ball: Mapping[str, Any] | None = None,
    tube: Mapping[str, Any] | None = None,
    target_height: float | None = None,
    hud: Sequence[str] = (),
    width_px: int = 512,
    speed_scale: float = 4.0,
    jelly_code: int = 1,
    particle_px: int | None = None,
    floor_height: float | None = None,
    style: str = "water",
    particle_spacing: float | None = None,
    walls: Sequence[str] = ("top",),
) -> np.ndarray:
    """Draw one frame of a BallLift-like scene.

    Args:
        domain: (width, height) in m.
        particles: ``{"x": (N, 2) m, "v": (N, 2) m/s, "material": (N,) int}`` or None.
        ball: ``{"pos": (2,) m, "radius": m, "angle": rad}`` or None.
        tube: ``{"x": m, "angle": rad (from vertical, CCW), "length": m, "width": m}`` and
            optionally ``"wall"`` (m, the nozzle's wall thickness: its bore is drawn), or
            None; the tube stands on the floor at ``x``.
        target_height: height of the dashed target line in m, or None.
        hud: text lines printed at the top-left.
        width_px: frame width in pixels (the height follows the domain's aspect ratio).
        speed_scale: speed in m/s mapped to the brightest colour (``speed``, ``particles``).
        jelly_code: material code of jelly particles (tinted warm).
        particle_px: side of each dot in pixels (``particles`` style; None = one spacing).
        floor_height: height in m of the net that catches the ball (dotted grey), or None.
        style: ``"water"`` (a body of water), ``"speed"`` (the body coloured by speed) or
            ``"particles"`` (one dot per particle).
        particle_spacing: the particles' rest spacing in m (the solver's ``spacing``, i.e.
            ``dx / particles_per_cell``); it scales the smoothing and the density that reads
            as full water. None = ``max(domain) / 96``, the solver default (n_grid 48).
        walls: sides of the box drawn as walls (hatched bars); the others are open.

    Returns:
        RGB frame uint8 (H, W, 3).

    Raises:
        ValueError: an unknown style or side, a non-positive width, spacing or speed scale,
            or a domain that is not two positive lengths.
    """
    if style not in STYLES:
        raise ValueError(f"style must be one of {STYLES}, got {style!r}")
    bad = [s for s in walls if s not in SIDES]
    if isinstance(walls, str) or bad:
        raise ValueError(f"walls must be a sequence of sides from {SIDES}, got {walls!r}")
    if not (isinstance(speed_scale, int | float) and speed_scale > 0):
        raise ValueError(f"speed_scale must be > 0 m/s, got {speed_scale!r}")
    canvas = Canvas(domain, width_px)
    spacing = max(canvas.domain) / 96 if particle_spacing is None else particle_spacing
    if not (isinstance(spacing, int | float) and spacing > 0 and math.isfinite(spacing)):
        raise ValueError(f"particle_spacing must be > 0 m, got {particle_spacing!r}")
    lw = canvas.line_px
    if particles is not None and len(particles["x"]):
        x = np.asarray(particles["x"], dtype=np.float64).reshape(-1, 2)
        speed = np.linalg.norm(np.asarray(particles["v"], dtype=np.float64).reshape(-1, 2), axis=1)
        jelly = np.asarray(particles.get("material", np.zeros(len(x)))) == jelly_code
        if style == "particles":
            size = particle_px or max(2, round(spacing * canvas.scale))
            canvas.points(x, speed_colors(speed, speed_scale, jelly), size=int(size))
        else:
            canvas.fluid(x, speed, jelly, float(spacing), style, float(speed_scale))
    if tube is not None:
        angle = float(tube["angle"])
        length, width = float(tube["length"]), float(tube["width"])
        # The tube's axis points along (-sin, cos)(angle): angle 0 is vertical, CCW positive.
        axis = np.array([-np.sin(angle), np.cos(angle)])
        center = np.array([float(tube["x"]), 0.0]) + 0.5 * length * axis
        half = (0.5 * width, 0.5 * length)
        canvas.rotated_rect(center, half, angle, TUBE, TUBE_OUTLINE, max(1.0, lw / 1.5))
        wall = float(tube.get("wall", 0.0))
        if 0 < wall < 0.5 * width:
            # The bore, open at the outlet: it shows where the jet leaves.
            bore_c = center + 0.5 * wall * axis
            canvas.rotated_rect(bore_c, (0.5 * width - wall, 0.5 * length - 0.5 * wall), angle,
                                TUBE_BORE)  # fmt: skip
    if floor_height is not None and floor_height > 0:
        dot = max(2, round(lw))
        canvas.hline_dashed(float(floor_height), NET, dash_px=dot, gap_px=2 * dot, width_px=dot)
    if target_height is not None:
        canvas.hline_dashed(
            float(target_height), TARGET, dash_px=round(4 * lw), width_px=max(1, round(lw))
        )
    if ball is not None:
        pos = np.asarray(ball["pos"], dtype=np.float64)
        radius = float(ball["radius"])
        angle = float(ball.get("angle", 0.0))
        canvas.disc(pos, radius, BALL, BALL_OUTLINE, max(1.0, 0.8 * lw), shade=0.25)
        rim = pos + 0.85 * radius * np.array([np.cos(angle), np.sin(angle)])
        canvas.segment(pos, rim, BALL_MARK, width_px=max(lw, 0.18 * radius * canvas.scale))
    wall_px = round(2 * lw)
    for side in walls:
        canvas.wall(side, wall_px)
    if hud:
        scale = max(2, round(width_px / 170))
        top = (wall_px if "top" in walls else 0) + 2 * scale
        left = (wall_px if "left" in walls else 0) + 2 * scale
        canvas.text(hud, origin=(top, left), scale=scale)
    return canvas.img
