"""The NumPy renderer (fluid body, ball, tube, box, HUD) and the video writer."""

from __future__ import annotations

from collections import deque
from pathlib import Path

import numpy as np
import pytest

from pearl_fluid.envs.video import write_video
from pearl_fluid.sim.render import (
    BACKGROUND,
    BALL_MARK,
    BALL_OUTLINE,
    HUD,
    NET,
    TARGET,
    TUBE,
    TUBE_BORE,
    WALL,
    WALL_HATCH,
    render_scene,
    speed_colors,
)

SPACING = 1.0 / 96  # the solver's particle spacing at n_grid 48 (m)


def block(lo, hi, spacing=SPACING, velocity=(0.0, 0.0), material=0) -> dict:
    """Particles on a lattice filling the box [lo, hi] (m), as the solver seeds water."""
    xs = np.arange(lo[0] + spacing / 2, hi[0], spacing)
    ys = np.arange(lo[1] + spacing / 2, hi[1], spacing)
    x = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    return {
        "x": x,
        "v": np.tile(np.asarray(velocity, float), (len(x), 1)),
        "material": np.full(len(x), material),
    }


def merge(*parts: dict) -> dict:
    return {k: np.concatenate([p[k] for p in parts]) for k in ("x", "v", "material")}


def px(img: np.ndarray, x: float, y: float, domain=(1.0, 1.0)) -> np.ndarray:
    """The pixel of world point (x, y) m, as int RGB."""
    h, w = img.shape[:2]
    return img[int((domain[1] - y) / domain[1] * h), int(x / domain[0] * w)].astype(int)


def is_background(img: np.ndarray) -> np.ndarray:
    return (img == np.asarray(BACKGROUND, np.uint8)).all(-1)


def components(mask: np.ndarray) -> int:
    """Number of 4-connected components of True pixels."""
    seen = np.zeros_like(mask)
    count = 0
    for start in zip(*np.nonzero(mask), strict=True):
        if seen[start]:
            continue
        count += 1
        seen[start] = True
        queue = deque([start])
        while queue:
            r, c = queue.popleft()
            for nr, nc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
                inside = 0 <= nr < mask.shape[0] and 0 <= nc < mask.shape[1]
                if inside and mask[nr, nc] and not seen[nr, nc]:
                    seen[nr, nc] = True
                    queue.append((nr, nc))
    return count


@pytest.mark.parametrize(("width", "domain", "shape"), [
    (512, (1.0, 1.0), (512, 512, 3)),
    (300, (1.0, 1.0), (300, 300, 3)),
    (640, (2.0, 1.0), (320, 640, 3)),
])  # fmt: skip
def test_frame_shape_follows_width(width, domain, shape) -> None:
    img = render_scene(domain, block((0.2, 0.2), (0.4, 0.4)), width_px=width)
    assert img.shape == shape and img.dtype == np.uint8


def test_a_block_of_water_is_one_connected_body() -> None:
    """Particles two and a half pixels apart, with dots of one pixel: the dots leave the
    background between them, the water style fills the block as one body with a soft edge."""
    parts = block((0.3, 0.2), (0.6, 0.4))
    kw = {"width_px": 240, "particle_spacing": SPACING, "walls": ()}
    water = render_scene((1.0, 1.0), parts, style="water", **kw)
    dots = render_scene((1.0, 1.0), parts, style="particles", particle_px=1, **kw)
    r0, r1, c0, c1 = 240 - 96, 240 - 48, 72, 144  # rows / cols of the block
    inside = (slice(r0 + 2, r1 - 2), slice(c0 + 2, c1 - 2))
    assert not is_background(water[inside]).any()  # no hole
    assert is_background(dots[inside]).mean() > 0.5  # the dots alone are not a body
    fluid = ~is_background(water)
    assert components(fluid) == 1
    assert not fluid[: r0 - 8].any() and not fluid[:, : c0 - 8].any()  # tight around the block
    # Soft edge: colours between the background and the body across the block's top edge.
    column = water[r0 - 6 : r0 + 6, 108].astype(int).sum(-1)
    assert column[0] == sum(BACKGROUND) and len(np.unique(column)) >= 5


def test_a_jet_two_particles_wide_is_continuous() -> None:
    """The solver's thin jet (here two particles across, rows stretched to twice the rest
    spacing) is one stream, not a line of dots."""
    ys = np.arange(0.15, 0.85, 2 * SPACING)
    x = np.stack([np.repeat([0.5 - SPACING / 2, 0.5 + SPACING / 2], len(ys)), np.tile(ys, 2)], 1)
    parts = {"x": x, "v": np.zeros_like(x), "material": np.zeros(len(x))}
    img = render_scene((1.0, 1.0), parts, width_px=512, particle_spacing=SPACING, walls=())
    axis = ~is_background(img[int(0.2 * 512) : int(0.8 * 512), 256])
    assert axis.all() and components(~is_background(img)) == 1


def test_speed_colouring_changes_with_speed() -> None:
    slow = block((0.1, 0.3), (0.3, 0.5))
    fast = block((0.6, 0.3), (0.8, 0.5), velocity=(4.0, 0.0))
    parts = merge(slow, fast)
    speed = render_scene((1.0, 1.0), parts, width_px=200, speed_scale=4.0, style="speed")
    water = render_scene((1.0, 1.0), parts, width_px=200, speed_scale=4.0, style="water")
    s_slow, s_fast = px(speed, 0.2, 0.4), px(speed, 0.7, 0.4)
    assert s_fast.sum() > s_slow.sum() + 200  # white at speed_scale, dark blue at rest
    assert np.abs(s_slow - speed_colors(np.zeros(1), 4.0)[0]).max() <= 30
    assert np.abs(s_fast - speed_colors(np.full(1, 4.0), 4.0)[0]).max() <= 30
    np.testing.assert_array_equal(px(water, 0.2, 0.4), px(water, 0.7, 0.4))  # water: no speed


def test_speed_colors_brighten_with_speed() -> None:
    c = speed_colors(np.array([0.0, 2.0, 4.0, 40.0]), 4.0).astype(int).sum(1)
    assert c[0] < c[1] < c[2] == c[3]
    assert speed_colors(np.zeros((3, 4)), 1.0).shape == (3, 4, 3)


def test_jelly_is_tinted_warm() -> None:
    parts = merge(block((0.1, 0.3), (0.3, 0.5)), block((0.6, 0.3), (0.8, 0.5), material=1))
    img = render_scene((1.0, 1.0), parts, width_px=200, jelly_code=1)
    water, jelly = px(img, 0.2, 0.4), px(img, 0.7, 0.4)
    assert water[2] > water[0] and jelly[0] > jelly[2]


def test_ball_outline_rotation_mark_tube_lines_and_hud() -> None:
    img = render_scene(
        (1.0, 1.0),
        None,
        ball={"pos": (0.5, 0.6), "radius": 0.05, "angle": 0.0},
        tube={"x": 0.3, "angle": 0.0, "length": 0.12, "width": 0.06, "wall": 0.01},
        target_height=0.45,
        floor_height=0.15,
        hud=["T 1.00S"],
        width_px=400,
    )
    # The ball: a dark outline at the rim, the gold fill inside, the mark along the angle.
    rim = img[int(0.4 * 400), int(0.5 * 400) - 19]  # 1 px inside the 20 px radius, left
    assert np.abs(rim.astype(int) - BALL_OUTLINE).max() <= 40
    left, mark = px(img, 0.47, 0.6), px(img, 0.53, 0.6)
    assert left[0] > 150 and left[1] > 100 and left[2] < 100  # gold
    assert np.abs(mark - BALL_MARK).max() <= 10
    assert is_background(img[int(0.4 * 400), int(0.5 * 400) - 23 : int(0.5 * 400) - 21]).all()
    # The tube: grey walls, the darker bore between them.
    assert np.abs(px(img, 0.3 - 0.023, 0.05) - TUBE).max() <= 10
    assert np.abs(px(img, 0.3, 0.05) - TUBE_BORE).max() <= 10
    assert tuple(img[int(0.55 * 400), 0]) == TARGET  # dashed line starts with a dash
    assert tuple(img[int(0.85 * 400), 0]) == NET
    # HUD: text at a glyph scale that grows with the frame, on a darkened panel.
    hud = img[6:40, 6:80]
    assert (hud == HUD).all(-1).sum() > 60


def test_walls_are_drawn_only_on_wall_sides() -> None:
    """The seed's box: open left, right and bottom (nothing drawn), a wall at the top."""
    wall_colours = {WALL, WALL_HATCH}
    seed = render_scene((1.0, 1.0), None, width_px=256)
    assert {tuple(c) for c in seed[0]} <= wall_colours
    for edge in (seed[128:, 0], seed[128:, -1], seed[-1]):
        assert is_background(edge).all()
    closed = render_scene((1.0, 1.0), None, width_px=256, walls=("left", "right", "bottom"))
    for edge in (closed[:, 0], closed[:, -1], closed[-1]):
        assert {tuple(c) for c in edge} <= wall_colours
    assert is_background(closed[0, 64:192]).all()


def test_renderer_tolerates_objects_outside_the_frame() -> None:
    parts = block((-0.5, -0.5), (-0.1, 0.2))  # all outside
    img = render_scene((2.0, 1.0), parts, ball={"pos": (-1.0, -1.0), "radius": 0.1}, width_px=64)
    assert img.shape == (32, 64, 3)
    assert is_background(img[8:]).all()


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"style": "dots"}, "style must be one of"),
    ({"walls": ("front",)}, "walls"),
    ({"walls": "top"}, "walls"),
    ({"width_px": 8}, "width_px"),
    ({"width_px": 256.0}, "width_px"),
    ({"particle_spacing": 0.0}, "particle_spacing"),
    ({"speed_scale": -1.0}, "speed_scale"),
    ({"domain": (0.0, 1.0)}, "domain"),
])  # fmt: skip
def test_bad_arguments_raise_clear_errors(kwargs, match) -> None:
    domain = kwargs.pop("domain", (1.0, 1.0))
    with pytest.raises(ValueError, match=match):
        render_scene(domain, block((0.2, 0.2), (0.3, 0.3)), **kwargs)


def test_write_video_mp4_and_gif(tmp_path: Path) -> None:
    frames = np.random.default_rng(0).integers(0, 255, size=(5, 33, 47, 3), dtype=np.uint8)
    mp4 = write_video(tmp_path / "a.mp4", frames, fps=10)
    gif = write_video(tmp_path / "b.gif", list(frames), fps=10)
    assert mp4.suffix in (".mp4", ".gif") and mp4.stat().st_size > 0
    assert gif.suffix == ".gif" and gif.stat().st_size > 0
    with pytest.raises(ValueError, match="uint8"):
        write_video(tmp_path / "c.mp4", frames.astype(np.float32), fps=10)
    with pytest.raises(ValueError, match="must end in"):
        write_video(tmp_path / "c.avi", frames, fps=10)
