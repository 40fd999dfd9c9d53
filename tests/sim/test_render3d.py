"""The NumPy 3D renderer: frame shape, z-buffer, ball and tube placement, the box, bad input,
and recorded frame digests."""

from __future__ import annotations

import hashlib
import platform

import numpy as np
import pytest

from pearl_fluid.sim.render import BACKGROUND, HUD
from pearl_fluid.sim.render3d import (
    VIEWS,
    Camera,
    project_points,
    render_scene_3d,
)

DOMAIN = (1.0, 1.0, 1.0)
SPACING = 1.0 / 64
SMALL = {"width_px": 160, "height_px": 120}  # small frames keep the tests fast


def particles(x, v=None, material=None) -> dict:
    x = np.atleast_2d(np.asarray(x, dtype=np.float32))
    return {
        "x": x,
        "v": np.zeros_like(x) if v is None else np.asarray(v, dtype=np.float32),
        "material": np.zeros(len(x), int) if material is None else np.asarray(material),
    }


def block(lo, hi, spacing=SPACING, material=0) -> dict:
    """Particles on a lattice filling the box [lo, hi] (m), as the solver seeds water."""
    axes = [np.arange(a + spacing / 2, b, spacing) for a, b in zip(lo, hi)]
    x = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    return particles(x, material=np.full(len(x), material))


def pixel(img, point, camera="perspective", **frame) -> np.ndarray:
    """The pixel (int RGB) on which world point ``point`` lands."""
    col, row, _ = project_points(DOMAIN, [point], camera=camera, **frame)[0]
    return img[int(row), int(col)].astype(int)


def is_background(img: np.ndarray) -> np.ndarray:
    return (img == np.asarray(BACKGROUND, np.uint8)).all(-1)


@pytest.mark.parametrize(("frame", "shape"), [
    ({}, (480, 640, 3)),
    ({"width_px": 320}, (240, 320, 3)),
    ({"width_px": 200, "height_px": 200}, (200, 200, 3)),
])  # fmt: skip
def test_frame_shape_and_dtype(frame, shape) -> None:
    img = render_scene_3d(DOMAIN, block((0.4, 0.0, 0.4), (0.6, 0.2, 0.6)), **frame)
    assert img.shape == shape and img.dtype == np.uint8


@pytest.mark.parametrize("camera", ["front", Camera(azimuth=0.0, elevation=0.0)])
def test_nearer_particle_occludes_the_farther_whatever_their_order(camera) -> None:
    """Two particles on the line of sight through the box centre (both views look along -z,
    the perspective one from an eye on that line): the one of larger z is nearer and wins
    the pixels, listed first or last."""
    near, far = (0.5, 0.5, 0.8), (0.5, 0.5, 0.2)
    (c0, r0, d0), (c1, r1, d1) = project_points(DOMAIN, [near, far], camera=camera, **SMALL)
    assert (c0, r0) == pytest.approx((c1, r1)) and d0 < d1
    for order, mat in (((near, far), [0, 1]), ((far, near), [1, 0])):  # near: water
        img = render_scene_3d(DOMAIN, particles(order, material=mat), camera=camera,
                              particle_spacing=0.05, **SMALL)  # fmt: skip
        rgb = img[int(r0), int(c0)].astype(int)
        assert rgb[2] > rgb[0] + 40, rgb  # blue water, not the warm jelly behind it
    jelly_near = render_scene_3d(DOMAIN, particles((near, far), material=[1, 0]), camera=camera,
                                 particle_spacing=0.05, **SMALL)  # fmt: skip
    rgb = jelly_near[int(r0), int(c0)].astype(int)
    assert rgb[0] > rgb[2] + 40, rgb


@pytest.mark.parametrize("camera", ["perspective", "front", Camera(azimuth=-60, elevation=40)])
def test_ball_appears_where_projected(camera) -> None:
    pos, radius = np.array([0.3, 0.6, 0.4]), 0.08
    img = render_scene_3d(DOMAIN, None, ball={"pos": pos, "radius": radius}, camera=camera,
                          walls=(), **SMALL)  # fmt: skip
    col, row, _ = project_points(DOMAIN, [pos], camera=camera, **SMALL)[0]
    centre = img[int(row) - 2 : int(row) + 3, int(col) - 2 : int(col) + 3].astype(int)
    red, blue = centre[..., 0].mean(), centre[..., 2].mean()
    assert red > 100 and red > blue + 40, centre  # the warm ball (gold, brown, a highlight)
    # Nothing of the ball a radius and a half away along the screen axes (the box's edges,
    # dashed, may cross there: only the gold is checked).
    far = project_points(DOMAIN, [pos + 1.6 * radius * e for e in np.eye(3)[:2]],
                         camera=camera, **SMALL)  # fmt: skip
    for c, r, _ in far:
        rgb = img[int(r), int(c)].astype(int)
        assert not (rgb[0] > 100 and rgb[0] > rgb[2] + 40), rgb


def test_ball_rotation_shows_on_its_surface_not_its_outline() -> None:
    ball = {"pos": (0.5, 0.5, 0.5), "radius": 0.15}
    a = render_scene_3d(DOMAIN, None, ball={**ball, "orientation": (1, 0, 0, 0)}, **SMALL)
    turn = (np.cos(0.5), 0.0, np.sin(0.5), 0.0)  # 57 deg about y
    b = render_scene_3d(DOMAIN, None, ball={**ball, "orientation": turn}, **SMALL)
    assert (a != b).any(-1).sum() > 100
    np.testing.assert_array_equal(is_background(a), is_background(b))


def test_target_ring_round_the_ball_is_drawn_at_the_target_height() -> None:
    ball, target, frame = {"pos": (0.5, 0.4, 0.5), "radius": 0.06}, 0.65, SMALL
    img = render_scene_3d(DOMAIN, None, ball=ball, target_height=target, walls=(), **frame)
    no_ball = render_scene_3d(DOMAIN, None, target_height=target, walls=(), **frame)
    ring = [(0.5 + 0.1 * np.cos(a), target, 0.5 + 0.1 * np.sin(a)) for a in np.arange(0, 6.3, 0.3)]
    cols, rows, _ = project_points(DOMAIN, ring, **frame).T
    win = (slice(int(rows.min()) - 2, int(rows.max()) + 3),
           slice(int(cols.min()) - 2, int(cols.max()) + 3))  # fmt: skip
    red = lambda im: ((im[..., 0] > 150) & (im[..., 1] < 90)).sum()  # noqa: E731
    assert red(img[win]) >= red(no_ball[win]) + 10


def test_empty_scene_renders_the_box_only() -> None:
    img = render_scene_3d(DOMAIN, None, **SMALL)
    none = render_scene_3d(DOMAIN, particles(np.zeros((0, 3))), **SMALL)
    np.testing.assert_array_equal(img, none)
    drawn = ~is_background(img)
    assert 0.01 < drawn.mean() < 0.5  # edges and the top's faint glass, nothing else
    rgb = img[drawn].astype(int)
    assert (rgb.max(-1) - rgb.min(-1) <= 40).all()  # greys of the box: no water, ball, target
    # The eight corners of the box are drawn.
    corners = [[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)]
    for c, r, _ in project_points(DOMAIN, corners, **SMALL):
        r0, c0 = min(int(r), 119), min(int(c), 159)
        assert drawn[max(r0 - 1, 0) : r0 + 2, max(c0 - 1, 0) : c0 + 2].any()


def test_walls_and_open_sides_are_drawn_apart() -> None:
    """A far wall is a panel; open sides leave the background between their edges."""
    back_open = render_scene_3d(DOMAIN, None, walls=(), camera="front", **SMALL)
    # The front view looks along -z: the front side (z = 0) is the far one.
    front_wall = render_scene_3d(DOMAIN, None, walls=("front",), camera="front", **SMALL)
    inside = (slice(30, 90), slice(50, 110))
    assert is_background(back_open[inside]).all()
    assert not is_background(front_wall[inside]).any()
    # The edges of a wall are solid, those between open sides dashed (gaps on the edge).
    left_open = back_open[10:110, int(project_points(DOMAIN, [(0, 0.5, 0)], camera="front",
                                                      **SMALL)[0, 0])]  # fmt: skip
    walls = render_scene_3d(DOMAIN, None, walls=("left",), camera="front", **SMALL)
    left_wall = walls[10:110, int(project_points(DOMAIN, [(0, 0.5, 0)], camera="front",
                                                  **SMALL)[0, 0])]  # fmt: skip
    assert is_background(left_open).any() and not is_background(left_wall).any()


def test_target_outline_tube_and_hud() -> None:
    tube = {"base": (0.5, 0.0, 0.5), "axis": (0.0, 1.0, 0.0), "length": 0.3, "radius": 0.06}
    img = render_scene_3d(DOMAIN, None, tube=tube, target_height=0.7, hud=["T 1.00S"],
                          width_px=320, height_px=240)  # fmt: skip
    frame = {"width_px": 320, "height_px": 240}
    side = pixel(img, (0.5, 0.15, 0.5 + 0.0), **frame)  # on the axis: the wall facing us
    assert abs(side[0] - side[1]) < 20 and abs(side[1] - side[2]) < 30 and side.sum() > 150
    # The red dashed loop round the box at the target height: red pixels, all near the
    # projected loop (within the band its four corners span).
    rgb = img.astype(int)
    red = (rgb[..., 0] > 150) & (rgb[..., 1] < 90)
    loop = project_points(DOMAIN, [(i, 0.7, k) for i in (0, 1) for k in (0, 1)], **frame)
    rows = np.nonzero(red)[0]
    assert red.sum() > 40
    assert rows.min() >= loop[:, 1].min() - 3 and rows.max() <= loop[:, 1].max() + 3
    assert (img[4:30, 4:90] == HUD).all(-1).sum() > 30


def test_the_net_is_a_grey_plane_at_its_height_behind_the_scene() -> None:
    frame = {"width_px": 320, "height_px": 240}
    bare = render_scene_3d(DOMAIN, None, **frame)
    netted = render_scene_3d(DOMAIN, None, floor_height=0.15, **frame)
    changed = (netted != bare).any(-1)
    assert changed.sum() > 100
    rgb = netted[changed].astype(int)
    assert (rgb.max(-1) - rgb.min(-1) <= 40).all()  # greys only
    # Every changed pixel lies inside the band the net's four corners span on the screen.
    plane = project_points(DOMAIN, [(i, 0.15, k) for i in (0, 1) for k in (0, 1)], **frame)
    rows = np.nonzero(changed)[0]
    assert rows.min() >= plane[:, 1].min() - 3 and rows.max() <= plane[:, 1].max() + 3
    # A ball resting on the net is drawn over it.
    ball = {"pos": (0.5, 0.15, 0.5), "radius": 0.05}
    with_ball = render_scene_3d(DOMAIN, None, ball=ball, floor_height=0.15, **frame)
    c, r, _ = project_points(DOMAIN, [ball["pos"]], **frame)[0]
    np.testing.assert_array_equal(
        with_ball[int(r), int(c)], render_scene_3d(DOMAIN, None, ball=ball, **frame)[int(r), int(c)]
    )


def test_speed_style_and_jelly_colours() -> None:
    slow = block((0.1, 0.0, 0.4), (0.3, 0.2, 0.6))
    fast = block((0.7, 0.0, 0.4), (0.9, 0.2, 0.6))
    fast["v"][:] = (4.0, 0.0, 0.0)
    parts = {k: np.concatenate([slow[k], fast[k]]) for k in slow}
    img = render_scene_3d(DOMAIN, parts, style="speed", camera="front", **SMALL)
    s, f = pixel(img, (0.2, 0.1, 0.6), "front", **SMALL), pixel(img, (0.8, 0.1, 0.6), "front",
                                                                 **SMALL)  # fmt: skip
    assert f.sum() > s.sum() + 150  # white when fast, dark blue at rest
    parts["material"][len(slow["x"]) :] = 1
    img = render_scene_3d(DOMAIN, parts, camera="front", **SMALL)
    water, jelly = (
        pixel(img, (0.2, 0.1, 0.6), "front", **SMALL),
        pixel(img, (0.8, 0.1, 0.6), "front", **SMALL),
    )
    assert water[2] > water[0] and jelly[0] > jelly[2]


def test_deterministic_and_independent_of_particle_order() -> None:
    rng = np.random.default_rng(0)
    x = rng.uniform(0.1, 0.9, (3000, 3))
    kw = {"ball": {"pos": (0.5, 0.7, 0.5), "radius": 0.1, "orientation": (0.9, 0.1, 0.3, 0.2)},
          "tube": {"base": (0.4, 0.0, 0.5), "axis": (0.2, 1.0, 0.1), "length": 0.2,
                   "radius": 0.04}, "target_height": 0.6, **SMALL}  # fmt: skip
    a = render_scene_3d(DOMAIN, particles(x), **kw)
    b = render_scene_3d(DOMAIN, particles(x), **kw)
    perm = rng.permutation(len(x))
    c = render_scene_3d(DOMAIN, particles(x[perm]), **kw)
    np.testing.assert_array_equal(a, b)
    # Only the smoothing's float sums depend on the order: a level of rounding at most.
    assert np.abs(a.astype(int) - c).max() <= 12 and (a != c).any(-1).mean() < 0.01


@pytest.mark.parametrize("view", sorted(VIEWS))
def test_every_view_tolerates_particles_outside_the_frame(view) -> None:
    x = np.array([[-5.0, 0.5, 0.5], [0.5, 9.0, 0.5], [0.5, 0.5, 40.0], [0.5, 0.5, 0.5]])
    img = render_scene_3d(DOMAIN, particles(x), camera=view, **SMALL)
    assert img.shape == (120, 160, 3)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"particles": particles(np.zeros((4, 2)))}, r"particles\['x'\]"),
    ({"particles": particles([[0.5, np.nan, 0.5]])}, r"particles\['x'\]"),
    ({"particles": particles([[0.5, 0.5, 0.5]], v=[[0.0, np.inf, 0.0]])}, r"particles\['v'\]"),
    ({"particles": particles([[0.5] * 3], material=[0, 1])}, r"particles\['material'\]"),
    ({"ball": {"pos": (0.5, np.nan, 0.5), "radius": 0.1}}, r"ball\['pos'\]"),
    ({"ball": {"pos": (0.5, 0.5), "radius": 0.1}}, r"ball\['pos'\]"),
    ({"ball": {"pos": (0.5, 0.5, 0.5), "radius": -0.1}}, r"ball\['radius'\]"),
    ({"ball": {"pos": (0.5,) * 3, "radius": 0.1, "orientation": (1, 0, 0)}}, "orientation"),
    ({"ball": {"pos": (0.5,) * 3, "radius": 0.1, "orientation": (0, 0, 0, 0)}}, "orientation"),
    ({"tube": {"base": (0.5, 0, 0.5), "axis": (0, 0, 0), "length": 0.1, "radius": 0.02}},
     r"tube\['axis'\]"),
    ({"tube": {"base": (0.5, 0, 0.5), "axis": (0, 1, 0), "length": np.nan, "radius": 0.02}},
     r"tube\['length'\]"),
    ({"target_height": float("nan")}, "target_height"),
    ({"domain": (1.0, 1.0)}, "domain"),
    ({"domain": (1.0, 0.0, 1.0)}, "domain"),
    ({"width_px": 8}, "width_px"),
    ({"height_px": 20.5}, "height_px"),
    ({"style": "dots"}, "style"),
    ({"walls": "top"}, "walls"),
    ({"walls": ("lid",)}, "walls"),
    ({"camera": "iso"}, "camera"),
    ({"camera": Camera(fov=0.0)}, "camera.fov"),
    ({"camera": Camera(elevation=float("nan"))}, "camera.elevation"),
    ({"camera": Camera(distance=0.3)}, "camera.distance"),
    ({"particle_spacing": 0.0}, "particle_spacing"),
    ({"speed_scale": -1.0}, "speed_scale"),
    ({"floor_height": float("nan")}, "floor_height"),
])  # fmt: skip
def test_bad_input_raises_naming_the_argument(kwargs, match) -> None:
    args = {"domain": DOMAIN, "particles": None, **SMALL, **kwargs}
    with pytest.raises(ValueError, match=match):
        render_scene_3d(**args)


# SHA-256 of three frames recorded with commit c9fdd29 (the renderer in one module), NumPy 2.4.6
# with OpenBLAS 0.3.31 on x86-64. A change of any byte fails here; if it is meant, record the
# digests again and say why in the changelog. The particles' normals are smoothed by float32
# matrix products, so another BLAS build may round a few pixels differently.
RECORDED_FRAMES = {
    "perspective_water": "68fee750b9e946d88ad8e5d67a49ed1d1d6ea49865695d99a8b23aee382a809f",
    "top_speed": "a9c49df0667f6042067e2064e907809964cbb60acc86251c0fe5d1b7515cc762",
    "near_eye": "4321b38cfc6318e2b7e32320b607401e69bdde1a4280024e7fc68d9efcb59e85",
}
FRAME_CASES = {
    "perspective_water": {},
    "top_speed": {"camera": "top", "style": "speed", "speed_scale": 3.0},
    "near_eye": {"camera": Camera(azimuth=-50.0, elevation=35.0, fov=50.0, distance=1.6)},
}


RECORDED_STACK = ("2.4.6", "x86_64")  # NumPy version and machine the digests hold for


@pytest.mark.skipif(
    (np.__version__, platform.machine()) != RECORDED_STACK,
    reason="frame digests are recorded for NumPy 2.4.6 on x86-64 (float32 BLAS rounding)",
)
@pytest.mark.parametrize("case", sorted(FRAME_CASES))
def test_frame_matches_its_recorded_digest(case) -> None:
    """A fixed scene with every layer (water and jelly blocks, a turned ball, a tilted tube,
    the target, walls and open sides, the HUD) in a non-cubic box, byte for byte."""
    spacing = 1.0 / 40
    water = block((0.05, 0.0, 0.05), (0.55, 0.2, 0.55), spacing)["x"]
    jelly = block((0.6, 0.05, 0.2), (0.8, 0.25, 0.4), spacing)["x"]
    x = np.concatenate([water, jelly])
    v = np.zeros_like(x)
    v[:, 0] = 3.0 * x[:, 1] / 0.25
    v[:, 1] = np.sin(7.0 * x[:, 0])
    img = render_scene_3d(
        (1.0, 0.8, 0.6),
        particles(x, v, np.r_[np.zeros(len(water), int), np.ones(len(jelly), int)]),
        ball={"pos": (0.45, 0.45, 0.3), "radius": 0.07, "orientation": (0.9, 0.1, 0.3, 0.2)},
        tube={"base": (0.88, 0.0, 0.5), "axis": (-0.2, 1.0, -0.1), "length": 0.3,
              "radius": 0.03},
        target_height=0.55,
        hud=["T 0.50S"],
        walls=("left", "right", "bottom", "back"),
        particle_spacing=spacing,
        **SMALL,
        **FRAME_CASES[case],
    )  # fmt: skip
    assert img.shape == (120, 160, 3)
    assert hashlib.sha256(img.tobytes()).hexdigest() == RECORDED_FRAMES[case]
