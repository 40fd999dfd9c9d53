"""experiments/ball_lift/common.py: the evaluation band and the snapshot grid of the figures."""

from __future__ import annotations

import numpy as np


def test_band_fraction_skips_the_reset_state(common):
    heights = np.array([9.0, 0.50, 0.56, 0.44, 0.52])  # t = 0 far off, then 2 of 4 inside
    assert common.band_fraction(heights, target=0.5, band=0.05) == 0.5


def test_snapshots_show_the_frame_nearest_each_time(common, tmp_path):
    import matplotlib.image as mpimg

    # 11 frames 0.5 s apart, frame k filled with its own grey level 20 k
    frames = [np.full((8, 8, 3), 20 * k, np.uint8) for k in range(11)]
    episode = {"frames": frames, "times": np.arange(11) * 0.5}
    path = common.plot_snapshots({"a": episode, "b": episode}, tmp_path / "s.png", (1.0, 3.2, 9.0))
    img = (mpimg.imread(path)[..., :3] * 255).round().astype(int)
    grey = img[..., 0][(img[..., 0] == img[..., 1]) & (img[..., 1] == img[..., 2])]
    area = {k: int(np.sum(grey == 20 * k)) for k in range(11)}
    # t = 1.0 -> frame 2, 3.2 -> frame 6, 9.0 is past the end -> the last frame (10); each
    # fills two panels, the other frames at most a few anti-aliased edge pixels
    panel = min(area[2], area[6], area[10])
    assert panel > 2000
    assert max(area[k] for k in (1, 3, 4, 5, 7, 8, 9)) < panel / 20
