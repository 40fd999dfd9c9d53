"""Human play: drive the tube in a Taichi GUI window, save the episode, replay it to video.

Controls of ``BallLift`` (``action_from_input`` maps them; both keys of a pair cancel out):

| input | action entry | meaning |
|---|---|---|
| ``A`` or Left arrow (held) | ``a[0] = -1`` | accelerate the tube to the left |
| ``D`` or Right arrow (held) | ``a[0] = +1`` | accelerate the tube to the right |
| left mouse button (held) | ``a[1] = -1`` | rotate clockwise |
| right mouse button (held) | ``a[1] = +1`` | rotate counter-clockwise |
| ``Escape`` or closing the window | | end the episode early |

Controls of ``BallLift3D`` (``action_from_input(pressed, dim=3)``; the default camera looks
at the box from the front, +x to the right and +z towards the viewer, so "up" on the screen
is -z):

| input | action entry | meaning |
|---|---|---|
| ``A`` / Left arrow, ``D`` / Right arrow (held) | ``a[0] = -1`` / ``+1`` | tube to -x / +x |
| ``W`` / Up arrow, ``S`` / Down arrow (held) | ``a[1] = -1`` / ``+1`` | tube to -z (away) / +z |
| ``J``, ``L`` (held) | ``a[2] = +1`` / ``-1`` | tilt the jet to -x / +x |
| left, right mouse button (held) | ``a[2] = -1`` / ``+1`` | as ``L`` / ``J`` (2D's rotation) |
| ``I``, ``K`` (held) | ``a[3] = -1`` / ``+1`` | tilt the jet to -z (away) / +z |
| ``Escape`` or closing the window | | end the episode early |

``play(env, out_dir)`` runs one episode at ``fps`` control steps per second (at most; a slow
simulation runs slower) in a window the size of the env's frames (``render_width``, 512 px for
BallLift; BallLift3D's ``render3d`` frames are 512 x 384) or ``window_width`` pixels wide,
then writes ``out_dir/episode.npz`` (actions (T, A), A = 2 or 4 in 3D, rewards (T,), heights
(T + 1,) m, times (T + 1,) s, the reset seed, the target height and the task as JSON) and
``out_dir/episode_height.png`` (ball height vs time with the target line).
``replay_to_video(npz, env, video)`` re-runs the saved actions from the same seed and task
and writes the frames to an MP4 (the replay matches the original to rounding level; with
several CPU threads the chaotic jet lets such differences grow over long episodes).

Run ``python -m pearl_fluid.commands play --help`` (or the Hydra app ``pearl-fluid-play``).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

LEFT_KEYS = frozenset({"a", "left"})
RIGHT_KEYS = frozenset({"d", "right"})
CLOCKWISE_BUTTON = "lmb"
COUNTER_CLOCKWISE_BUTTON = "rmb"
QUIT_KEYS = frozenset({"escape", "wmclose"})
# 3D only (the 2D window ignores them): the tube along z, and the jet's two tilts.
AWAY_KEYS = frozenset({"w", "up"})  # -z, into the screen
TOWARD_KEYS = frozenset({"s", "down"})  # +z, out of the screen
TILT_LEFT_KEY, TILT_RIGHT_KEY = "j", "l"  # the jet to -x (a[2] > 0) / +x
TILT_AWAY_KEY, TILT_TOWARD_KEY = "i", "k"  # the jet to -z (a[3] < 0) / +z


def action_from_input(pressed: Iterable[str], dim: int = 2) -> np.ndarray:
    """The action for the keys and mouse buttons currently held (module docstring's tables).

    Args:
        pressed: names of held keys/buttons as Taichi's GUI reports them (``"a"``, ``"Left"``,
            ``"LMB"``, ...); case is ignored.
        dim: 2 for ``BallLift``, 3 for ``BallLift3D``.

    Returns:
        float32 (2,) in {-1, 0, 1}: (horizontal, angular) acceleration command; in 3D (4,):
        (x, z, tilt about z, tilt about x) acceleration commands.
    """
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim!r}")
    held = {str(k).lower() for k in pressed}

    def axis(plus: bool, minus: bool) -> float:
        return float(plus) - float(minus)

    x = axis(bool(held & RIGHT_KEYS), bool(held & LEFT_KEYS))
    # 2D's angle: + is counter-clockwise, which tilts the jet to -x.
    spin_plus = COUNTER_CLOCKWISE_BUTTON in held or (dim == 3 and TILT_LEFT_KEY in held)
    spin_minus = CLOCKWISE_BUTTON in held or (dim == 3 and TILT_RIGHT_KEY in held)
    spin = axis(spin_plus, spin_minus)
    if dim == 2:
        return np.array([x, spin], dtype=np.float32)
    z = axis(bool(held & TOWARD_KEYS), bool(held & AWAY_KEYS))
    tilt_z = axis(TILT_TOWARD_KEY in held, TILT_AWAY_KEY in held)
    return np.array([x, z, spin, tilt_z], dtype=np.float32)


class InputState:
    """Held keys and buttons, updated from GUI Press/Release events.

    Args:
        dim: 2 or 3, the env's dimensions (``action_from_input``'s bindings).
    """

    def __init__(self, dim: int = 2) -> None:
        if dim not in (2, 3):
            raise ValueError(f"dim must be 2 or 3, got {dim!r}")
        self.dim = dim
        self.pressed: set[str] = set()
        self.quit = False

    def handle(self, kind: str, key: str) -> None:
        """Apply one event: ``kind`` is ``"Press"`` or ``"Release"``, ``key`` its key name."""
        k = str(key).lower()
        if kind.lower() == "press":
            if k in QUIT_KEYS:
                self.quit = True
            self.pressed.add(k)
        elif kind.lower() == "release":
            self.pressed.discard(k)

    def action(self) -> np.ndarray:
        """``action_from_input`` of the held inputs."""
        return action_from_input(self.pressed, self.dim)


def to_gui_image(frame: np.ndarray, width: int | None = None) -> np.ndarray:
    """An (H, W, 3) frame (row 0 at the top) as Taichi GUI's (W, H, 3), y up.

    Args:
        frame: RGB uint8 (H, W, 3).
        width: window width in pixels (nearest-neighbour resize, aspect kept), or None for
            the frame's own size.
    """
    if width is not None and width != frame.shape[1]:
        height = max(1, round(frame.shape[0] * width / frame.shape[1]))
        rows = (np.arange(height) * frame.shape[0]) // height
        cols = (np.arange(width) * frame.shape[1]) // width
        frame = frame[rows[:, None], cols[None, :]]
    return np.ascontiguousarray(np.flipud(frame).transpose(1, 0, 2))


#: The controls in one line, printed when the window opens (by dimension).
HELP = {
    2: "A/Left and D/Right accelerate the tube, left/right mouse button rotate it "
    "clockwise/counter-clockwise, Escape ends the episode.",
    3: "A/D (Left/Right) move the tube along x, W/S (Up/Down) along z (W away), J/L tilt the "
    "jet to -x/+x (also right/left mouse button), I/K tilt it away/toward you, Escape ends "
    "the episode.",
}


def _env_dim(env: Any) -> int:
    """2 or 3: the solver's dimension of a BallLift env, else from the action size (4 = 3D)."""
    sim = getattr(getattr(env, "unwrapped", env), "sim", None)
    dim = getattr(sim, "dim", None)
    if dim is None:
        shape = getattr(getattr(env, "action_space", None), "shape", None)
        dim = 3 if shape == (4,) else 2
    return int(dim)


def _task_json(env: Any) -> str:
    task = getattr(env, "task", None)
    if task is None:
        return "null"
    return json.dumps({k: (list(v) if isinstance(v, tuple) else v) for k, v in dict(task).items()})


def save_episode(out_dir: Path, episode: dict[str, Any], env: Any, seed: int) -> dict[str, str]:
    """Write ``episode.npz`` and ``episode_height.png`` into ``out_dir``; return their paths."""
    from pearl_fluid.envs.traces import plot_height_trace

    out_dir.mkdir(parents=True, exist_ok=True)
    npz = out_dir / "episode.npz"
    np.savez(
        npz,
        actions=episode["actions"],
        rewards=episode["rewards"],
        heights=episode["heights"],
        times=episode["times"],
        seed=np.int64(seed),
        target_height=np.float64(episode["target_height"]),
        task=np.array(_task_json(env)),
    )
    png = plot_height_trace([episode], out_dir / "episode_height.png", title="human play")
    return {"episode_npz": str(npz), "trace_png": str(png)}


def play(
    env: Any,
    out_dir: str | Path,
    max_steps: int | None = None,
    fps: float = 25,
    seed: int = 0,
    title: str = "pearl-fluid play",
    window_width: int | None = None,
) -> dict[str, Any]:
    """Let a person control ``env`` in a Taichi GUI window for one episode and save it.

    Args:
        env: an env with a (2,) action in [-1, 1] and ``render()`` (BallLift), or a (4,) one
            (BallLift3D: the 3D bindings, ``render3d`` frames).
        out_dir: folder for ``episode.npz`` and ``episode_height.png``.
        max_steps: stop after this many steps (None = at the end of the episode).
        fps: control steps (and frames) per second, at most.
        seed: reset seed (saved, so the episode can be replayed).
        title: window title.
        window_width: window width in pixels, >= 16 (the frames are resized to it); None =
            the frames' own width (BallLift: ``render_width``).

    Returns:
        ``{"episode_npz", "trace_png", "steps", "return", "quit_early", "steps_per_second"}``
        (the last is the achieved rate of control steps, rendering included).
    """
    import taichi as ti

    if max_steps is not None and (not isinstance(max_steps, int) or max_steps < 1):
        raise ValueError(f"max_steps must be an int >= 1 or None, got {max_steps!r}")
    if not (isinstance(fps, int | float) and fps > 0):
        raise ValueError(f"fps must be > 0, got {fps!r}")
    if window_width is not None and (
        isinstance(window_width, bool) or not isinstance(window_width, int) or window_width < 16
    ):
        raise ValueError(f"window_width must be an int >= 16 or None, got {window_width!r}")
    out_dir = Path(out_dir)
    dim = _env_dim(env)
    _, info = env.reset(seed=seed)
    image = to_gui_image(env.render(), window_width)
    gui = ti.GUI(title, res=image.shape[:2])
    gui.fps_limit = fps
    print(f"{title}: {HELP[dim]}", flush=True)
    state = InputState(dim)
    dt = float(getattr(getattr(env, "sim", None), "step_duration", 1.0 / fps))
    actions, rewards = [], []
    heights = [float(info.get("ball_height", math.nan))]
    target = float(info.get("target_height", math.nan))
    try:
        gui.set_image(image)
        gui.show()
        start = time.perf_counter()
        while gui.running and not state.quit:
            for event in gui.get_events(ti.GUI.PRESS, ti.GUI.RELEASE):
                state.handle("press" if event.type == ti.GUI.PRESS else "release", event.key)
            if state.quit:
                break
            a = state.action()
            _, r, terminated, truncated, info = env.step(a)
            actions.append(a)
            rewards.append(float(r))
            heights.append(float(info.get("ball_height", math.nan)))
            gui.set_image(to_gui_image(env.render(), window_width))
            gui.show()
            if terminated or truncated or (max_steps is not None and len(actions) >= max_steps):
                break
        quit_early = bool(state.quit or not gui.running)
        elapsed = time.perf_counter() - start
    finally:
        gui.close()
    episode = {
        "actions": np.array(actions, dtype=np.float32).reshape(-1, 2 * (dim - 1)),
        "rewards": np.array(rewards),
        "heights": np.array(heights),
        "times": dt * np.arange(len(heights)),
        "target_height": target,
    }
    paths = save_episode(out_dir, episode, env, seed)
    return {
        **paths,
        "steps": len(actions),
        "return": float(np.sum(rewards)),
        "quit_early": quit_early,
        "steps_per_second": len(actions) / elapsed if elapsed > 0 else math.nan,
    }


def replay_to_video(
    npz_path: str | Path, env: Any, video_path: str | Path, fps: float | None = None
) -> dict[str, Any]:
    """Replay a saved episode's actions in ``env`` and write its frames as a video.

    Args:
        npz_path: an ``episode.npz`` written by ``play``.
        env: an env of the same kind (its task is set from the file when it has ``set_task``).
        video_path: output ``.mp4`` (GIF fallback, see ``write_video``).
        fps: frames per second (None = the env's ``render_fps``).

    Returns:
        ``{"video": path, "steps": T, "return": replayed return, "heights": (T + 1,)}``.
    """
    from pearl_fluid.envs.video import write_video

    with np.load(npz_path, allow_pickle=False) as data:
        actions = data["actions"]
        seed = int(data["seed"])
        task = json.loads(str(data["task"]))
    if task is not None and hasattr(env, "set_task"):
        env.set_task(task)
    _, info = env.reset(seed=seed)
    frames = [env.render()]
    heights = [float(info.get("ball_height", math.nan))]
    total = 0.0
    for a in actions:
        _, r, terminated, truncated, info = env.step(a)
        frames.append(env.render())
        heights.append(float(info.get("ball_height", math.nan)))
        total += float(r)
        if terminated or truncated:
            break
    fps = fps or env.metadata.get("render_fps", 25)
    video = write_video(video_path, frames, fps)
    return {"video": str(video), "steps": len(frames) - 1, "return": total, "heights": heights}
