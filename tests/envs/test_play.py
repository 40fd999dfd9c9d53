"""Human play: key/mouse mapping (2D and 3D), window size, BallLift frames, a 3D episode
through a scripted stand-in for the GUI, and the real Taichi GUI window under Xvfb + xdotool."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace
from typing import ClassVar

import numpy as np
import pytest

from pearl_fluid.envs.play import (
    InputState,
    action_from_input,
    play,
    replay_to_video,
    to_gui_image,
)
from tests.envs.shared import single_env

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("held", "expected"),
    [
        ((), (0, 0)),
        (("a",), (-1, 0)),
        (("Left",), (-1, 0)),
        (("d",), (1, 0)),
        (("Right",), (1, 0)),
        (("a", "d"), (0, 0)),  # opposite keys cancel
        (("LMB",), (0, -1)),  # clockwise = negative angular acceleration
        (("RMB",), (0, 1)),
        (("LMB", "RMB"), (0, 0)),
        (("D", "LMB"), (1, -1)),
        (("w", "Shift_L"), (0, 0)),  # other keys do nothing
    ],
)
def test_action_from_input(held, expected) -> None:
    a = action_from_input(held)
    assert a.dtype == np.float32 and a.tolist() == list(expected)


@pytest.mark.parametrize(
    ("held", "expected"),
    [
        ((), (0, 0, 0, 0)),
        (("a",), (-1, 0, 0, 0)),
        (("Right",), (1, 0, 0, 0)),
        (("w",), (0, -1, 0, 0)),  # away from the viewer: -z
        (("Up",), (0, -1, 0, 0)),
        (("s",), (0, 1, 0, 0)),
        (("Down",), (0, 1, 0, 0)),
        (("w", "s"), (0, 0, 0, 0)),  # opposite keys cancel
        (("j",), (0, 0, 1, 0)),  # + tilts the jet to -x
        (("l",), (0, 0, -1, 0)),
        (("LMB",), (0, 0, -1, 0)),  # clockwise, as in 2D
        (("RMB",), (0, 0, 1, 0)),
        (("j", "l"), (0, 0, 0, 0)),
        (("i",), (0, 0, 0, -1)),  # + tilts the jet to +z (toward the viewer)
        (("K",), (0, 0, 0, 1)),
        (("D", "W", "J", "I"), (1, -1, 1, -1)),
        (("Shift_L", "q"), (0, 0, 0, 0)),  # other keys do nothing
    ],
)
def test_action_from_input_3d(held, expected) -> None:
    a = action_from_input(held, dim=3)
    assert a.dtype == np.float32 and a.tolist() == list(expected)


def test_3d_keys_do_nothing_in_2d_and_dims_are_checked() -> None:
    assert action_from_input(("w", "s", "j", "i", "k"), dim=2).tolist() == [0, 0]
    assert action_from_input(("l",)).tolist() == [0, 0]
    with pytest.raises(ValueError, match="dim"):
        action_from_input((), dim=1)
    with pytest.raises(ValueError, match="dim"):
        InputState(dim=4)


def test_input_state_tracks_press_and_release() -> None:
    s = InputState()
    s.handle("Press", "d")
    s.handle("Press", "LMB")
    assert s.action().tolist() == [1, -1]
    s.handle("Release", "d")
    assert s.action().tolist() == [0, -1]
    s.handle("Release", "LMB")
    s.handle("Press", "Left")
    assert s.action().tolist() == [-1, 0] and not s.quit
    s.handle("Press", "Escape")
    assert s.quit
    s3 = InputState(dim=3)
    s3.handle("Press", "Up")
    s3.handle("Press", "k")
    assert s3.action().tolist() == [0, -1, 0, 1]
    s3.handle("Release", "Up")
    assert s3.action().tolist() == [0, 0, 0, 1]


def test_gui_image_orientation() -> None:
    frame = np.zeros((4, 6, 3), dtype=np.uint8)
    frame[0, 5] = 255  # top-right pixel of the frame
    img = to_gui_image(frame)
    assert img.shape == (6, 4, 3)  # (W, H, 3) for ti.GUI
    assert img[5, 3, 0] == 255  # x = right edge, y = top (y up)


def test_gui_image_resizes_to_the_window_width() -> None:
    frame = np.zeros((4, 6, 3), dtype=np.uint8)
    frame[0, 5] = 255  # top-right pixel
    img = to_gui_image(frame, width=12)
    assert img.shape == (12, 8, 3)  # aspect kept
    assert (img[10:, 6:, 0] == 255).all() and img[:10, :, 0].sum() == 0  # still top right
    assert to_gui_image(frame, width=6).shape == (6, 4, 3)


@pytest.mark.parametrize("width", [8, 300.0, True])
def test_play_rejects_a_bad_window_width_before_opening_a_window(tmp_path, width) -> None:
    with pytest.raises(ValueError, match="window_width"):
        play(object(), tmp_path, window_width=width)


def test_ball_lift_frames_follow_render_width_and_style(taichi_cpu) -> None:
    """The default frame is 512 px; ``render_width`` sets the size of frames and window."""
    from pearl_fluid.sim.render import BACKGROUND

    env = single_env()
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros(2))
    assert env.sim.config.render_width == 512 and env.render().shape == (512, 512, 3)
    try:
        env.sim.config.render_width = 320  # read by every frame; nothing is recompiled
        frames = {s: env.sim.frame(0, ["T"], style=s) for s in ("water", "speed", "particles")}
    finally:
        env.sim.config.render_width = 512
    assert {f.shape for f in frames.values()} == {(320, 320, 3)}
    assert to_gui_image(frames["water"]).shape == (320, 320, 3)
    fluid = {s: (f != np.asarray(BACKGROUND, np.uint8)).any(-1).sum() for s, f in frames.items()}
    assert fluid["water"] > 1.5 * fluid["particles"]  # a body, not dots
    assert not np.array_equal(frames["water"], frames["speed"])
    with pytest.raises(ValueError, match="style"):
        env.sim.frame(0, [], style="smoke")


class ScriptedGUI:
    """Stands in for ``ti.GUI``: hands ``play`` one list of (kind, key) events per frame and
    keeps the images it is shown."""

    PRESS, RELEASE = "Press", "Release"
    script: ClassVar[list[list[tuple[str, str]]]] = []
    last: ClassVar[ScriptedGUI | None] = None

    def __init__(self, title: str, res: tuple[int, int]) -> None:
        self.res, self.running, self.fps_limit, self.images = res, True, None, []
        self.frame, self.closed = 0, False
        ScriptedGUI.last = self

    def get_events(self, *kinds):
        events = self.script[self.frame] if self.frame < len(self.script) else []
        self.frame += 1
        return [SimpleNamespace(type=kind, key=key) for kind, key in events]

    def set_image(self, image: np.ndarray) -> None:
        self.images.append(image.shape)

    def show(self) -> None:
        pass

    def close(self) -> None:
        self.closed = True


@pytest.fixture(scope="module")
def env3d(taichi_cpu):
    """One BallLift3D for the module (a cold build compiles the 3D solver)."""
    from pearl_fluid.envs.ball_lift_3d import BallLift3D

    return BallLift3D(config={"max_episode_steps": 6})


def test_play_3d_episode_through_a_scripted_window(env3d, tmp_path, monkeypatch) -> None:
    """The play loop on BallLift3D: 3D bindings drive (4,) actions, the window shows
    render3d frames (512 x 384), the saved episode replays to the same heights."""
    import taichi as ti

    press, release = ScriptedGUI.PRESS, ScriptedGUI.RELEASE
    ScriptedGUI.script = [
        [(press, "d"), (press, "w")],
        [(release, "d"), (press, "j")],
        [(release, "w"), (release, "j"), (press, "k"), (press, "LMB")],
        [(press, "Escape")],
    ]
    monkeypatch.setattr(ti, "GUI", ScriptedGUI)
    out = play(env3d, tmp_path / "play", fps=1000, seed=3)
    gui = ScriptedGUI.last
    assert gui.closed and gui.res == (512, 384)  # (W, H) of the 512 x 384 render3d frame
    assert set(gui.images) == {(512, 384, 3)} and len(gui.images) == 4  # reset + 3 steps
    assert out["steps"] == 3 and out["quit_early"]
    data = np.load(out["episode_npz"])
    expected = [[1, -1, 0, 0], [0, -1, 1, 0], [0, 0, -1, 1]]
    assert data["actions"].shape == (3, 4) and data["actions"].tolist() == expected
    assert len(data["heights"]) == 4 and data["heights"][0] > 0.8
    assert Path(out["trace_png"]).stat().st_size > 1000
    replay = replay_to_video(out["episode_npz"], env3d, tmp_path / "replay.mp4")
    assert replay["steps"] == 3 and Path(replay["video"]).stat().st_size > 0
    np.testing.assert_allclose(replay["heights"], data["heights"], atol=1e-3)


#: Where every X server keeps its display locks and sockets: fixed by the X11 protocol's local
#: transport (not TMPDIR), so a free display number is one with neither file there.
X11_DIR = Path("/tmp")


def _free_display() -> int:
    for n in range(90, 140):
        if not (X11_DIR / f".X{n}-lock").exists() and not (X11_DIR / f".X11-unix/X{n}").exists():
            return n
    pytest.skip("no free X display number")


def _xdotool(display: str, *args: str) -> None:
    env = {**os.environ, "DISPLAY": display}
    subprocess.run(["xdotool", *args], env=env, check=True, capture_output=True, timeout=30)


# The window process: BallLift's default task in a 400-step episode, one Taichi thread. The
# ball gets side walls (``ball_walls``): in the seed's open box it may leave through a side
# within a second or two, which would end the episode before all the inputs are sent.
WINDOW_SCRIPT = """
import sys
from pearl_fluid.sim.runtime import init_taichi
init_taichi("cpu", threads=1)
from pearl_fluid.envs.ball_lift import BallLift
from pearl_fluid.envs.play import play
env = BallLift(config={"ball_walls": True, "max_episode_steps": 400})
print(play(env, sys.argv[1], max_steps=400, fps=25, title=sys.argv[2]), flush=True)
"""


@pytest.mark.skipif(
    shutil.which("Xvfb") is None or shutil.which("xdotool") is None,
    reason="Xvfb and xdotool are not installed (apt-get install -y xvfb xdotool)",
)
def test_play_window_under_xvfb(tmp_path: Path, taichi_cpu) -> None:
    """The real window: synthetic keys and mouse buttons drive the tube, the episode is
    saved, and replaying it reproduces the ball-height trace."""
    n = _free_display()
    display = f":{n}"
    xvfb = subprocess.Popen(
        # Larger than the 512 x 512 window (BallLift's default render_width).
        ["Xvfb", display, "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    out_dir = tmp_path / "play"
    title = f"pfplay{os.getpid()}"
    window = None
    try:
        for _ in range(100):
            if (X11_DIR / f".X11-unix/X{n}").exists():
                break
            time.sleep(0.05)
        # TI_OFFLINE_CACHE=0: the window process compiles its own kernels instead of racing
        # this test process for the shared on-disk kernel cache.
        env = {**os.environ, "DISPLAY": display, "PYTHONPATH": str(ROOT), "TI_OFFLINE_CACHE": "0"}
        window = subprocess.Popen(
            [sys.executable, "-c", WINDOW_SCRIPT, str(out_dir), title],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )  # fmt: skip
        search = subprocess.run(
            ["xdotool", "search", "--sync", "--name", title],
            env={**os.environ, "DISPLAY": display},
            capture_output=True,
            text=True,
            timeout=120,
        )
        win = search.stdout.split()[0]
        time.sleep(0.5)
        for down, up, hold in (
            (["keydown", "--window", win, "d"], ["keyup", "--window", win, "d"], 1.2),
            (["keydown", "--window", win, "Left"], ["keyup", "--window", win, "Left"], 1.2),
            (["mousedown", "--window", win, "1"], ["mouseup", "--window", win, "1"], 1.2),
            (["mousedown", "--window", win, "3"], ["mouseup", "--window", win, "3"], 1.2),
        ):
            if down[0] == "mousedown":
                _xdotool(display, "mousemove", "--window", win, "100", "100")
            _xdotool(display, *down)
            time.sleep(hold)
            _xdotool(display, *up)
            time.sleep(0.3)
        # Best effort: on a slow machine the episode may already have reached its horizon
        # and closed the window; the return code and the saved episode below decide.
        subprocess.run(
            ["xdotool", "key", "--window", win, "Escape"],
            env={**os.environ, "DISPLAY": display},
            capture_output=True,
            timeout=30,
        )
        log, _ = window.communicate(timeout=120)
        assert window.returncode == 0, log
    finally:
        if window is not None and window.poll() is None:
            window.kill()
        xvfb.terminate()
        xvfb.wait(timeout=10)
    data = np.load(out_dir / "episode.npz")
    actions = data["actions"]
    seen = {tuple(a) for a in actions.tolist()}
    assert {(1.0, 0.0), (-1.0, 0.0), (0.0, -1.0), (0.0, 1.0)} <= seen, seen
    assert (out_dir / "episode_height.png").stat().st_size > 1000
    assert len(data["heights"]) == len(actions) + 1 and data["heights"][0] > 0.8

    # Replay the first steps in this process (same task and seed from the file); in these six
    # steps the ball is far from the sides, so its side walls make no difference.
    env = single_env()
    out = replay_to_video(out_dir / "episode.npz", env, tmp_path / "replay.mp4")
    assert Path(out["video"]).stat().st_size > 0 and out["steps"] == env.max_episode_steps
    np.testing.assert_allclose(out["heights"], data["heights"][: out["steps"] + 1], atol=1e-3)
