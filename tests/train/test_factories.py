"""Factories: the runtime asks the task family whether to start Taichi; the observation
adapter's field modes (``ae.mode``), the pooled raw field of the ablation, 3D fields.

``ae.mode=pool`` must feed the per-channel scaled field averaged over blocks, with the width
``C * rows * cols``, survive a state-dict round trip, reject grids that do not divide the
field before any work, and leave the default (``conv``) layout unchanged.
"""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces

from pearl_fluid.config import compose
from pearl_fluid.train.obs_adapter import ObsAdapter, pool_field

FIELD = (3, 8, 12)  # C, H, W


def _space(field_shape: tuple[int, ...] = FIELD) -> spaces.Dict:
    return spaces.Dict(
        {
            "state": spaces.Box(-np.inf, np.inf, shape=(5,), dtype=np.float32),
            "field": spaces.Box(-np.inf, np.inf, shape=field_shape, dtype=np.float32),
        }
    )


def _obs(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    return {
        "state": rng.normal(size=(n, 5)).astype(np.float32),
        "field": rng.normal(size=(n, *FIELD)).astype(np.float32),
    }


def test_pool_field_is_the_block_mean_of_a_known_field() -> None:
    # Field value = 100 c + 10 row + col: block means are known in closed form.
    c, r, w = np.meshgrid(np.arange(3), np.arange(8), np.arange(12), indexing="ij")
    field = (100.0 * c + 10.0 * r + w)[None].astype(np.float32)
    pooled = pool_field(field, (2, 3))
    assert pooled.shape == (1, 3 * 2 * 3)
    grid = pooled.reshape(3, 2, 3)
    for ch in range(3):
        for i in range(2):
            for j in range(3):
                # rows 4i..4i+3 (mean 4i + 1.5), cols 4j..4j+3 (mean 4j + 1.5)
                want = 100 * ch + 10 * (4 * i + 1.5) + (4 * j + 1.5)
                assert grid[ch, i, j] == pytest.approx(want, rel=1e-6)
    # The full grid is the identity; a 1 x 1 grid is the channel mean.
    np.testing.assert_allclose(pool_field(field, (8, 12)), field.reshape(1, -1))
    np.testing.assert_allclose(pool_field(field, (1, 1))[0], field[0].mean(axis=(1, 2)), rtol=1e-6)


@pytest.mark.parametrize("shape", [(3, 4), (8, 5), (0, 4), (2,), (2, 2, 2), (2.0, 4)])
def test_pool_shape_that_does_not_divide_the_field_is_rejected(shape: tuple) -> None:
    with pytest.raises(ValueError, match=r"ae\.pool_shape"):
        ObsAdapter(_space(), ae_cfg={"mode": "pool", "pool_shape": list(shape)})


def test_unknown_mode_is_rejected() -> None:
    with pytest.raises(ValueError, match=r"ae\.mode"):
        ObsAdapter(_space(), ae_cfg={"mode": "pca"})


def test_pool_mode_feeds_the_scaled_pooled_field_and_round_trips() -> None:
    rng = np.random.default_rng(0)
    cfg = {"mode": "pool", "pool_shape": [2, 4]}
    adapter = ObsAdapter(_space(), oracle_dim=2, ae_cfg=cfg)
    assert adapter.dim == 5 + 3 * 2 * 4 + 2
    assert adapter.needs_ae  # the scale comes from the initial collection
    fields = rng.normal(size=(64, *FIELD)).astype(np.float32) * np.array([1.0, 3.0, 0.01])[
        None, :, None, None
    ].astype(np.float32)
    metrics = adapter.fit(fields, np.random.default_rng(1))
    assert metrics == {"ae/n_fields": 64.0}
    assert not adapter.needs_ae and adapter.ae is None
    np.testing.assert_allclose(adapter.field_scale, fields.std(axis=(0, 2, 3)) + 1e-6, rtol=1e-5)
    obs, oracle = _obs(rng, 4), rng.normal(size=(4, 2)).astype(np.float32)
    out = adapter(obs, oracle)
    assert out.shape == (4, adapter.dim) and out.dtype == np.float32
    scaled = obs["field"] / adapter.field_scale[None, :, None, None]
    want = scaled.reshape(4, 3, 2, 4, 4, 3).mean(axis=(3, 5)).reshape(4, -1)
    np.testing.assert_array_equal(out[:, :5], obs["state"])
    np.testing.assert_allclose(out[:, 5:-2], want, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(out[:, -2:], oracle)
    # A fresh adapter restored from the state dict gives the same observation.
    again = ObsAdapter(_space(), oracle_dim=2, ae_cfg=cfg)
    again.load_state_dict(adapter.state_dict())
    np.testing.assert_array_equal(again(obs, oracle), out)
    # ... and a conv adapter (another width) refuses it.
    with pytest.raises(ValueError, match="observation width"):
        ObsAdapter(_space(), oracle_dim=2).load_state_dict(adapter.state_dict())


def test_default_config_keeps_the_auto_encoder_layout() -> None:
    cfg = compose()
    assert cfg.ae.mode == "conv" and cfg.ae.enabled
    conv = ObsAdapter(_space(), ae_cfg={"enabled": True, "latent_dim": 16})
    assert conv.mode == "conv" and conv.pool_shape is None
    assert conv.dim == 5 + 16 and conv.needs_ae
    pool = compose(["ae=pool"]).ae
    assert pool.mode == "pool" and list(pool.pool_shape) == [4, 4]


FIELD_3D = (4, 8, 10, 9)  # C, D, H, W


def test_conv_mode_follows_a_3d_field_and_round_trips() -> None:
    rng = np.random.default_rng(0)
    cfg = {"mode": "conv", "latent_dim": 3, "base_channels": 4, "epochs": 1, "batch_size": 8}
    adapter = ObsAdapter(_space(FIELD_3D), ae_cfg=cfg)
    assert adapter.dim == 5 + 3 and adapter.needs_ae
    scale = np.array([1.0, 2.0, 0.5, 0.01], dtype=np.float32)[None, :, None, None, None]
    fields = rng.normal(size=(16, *FIELD_3D)).astype(np.float32) * scale
    metrics = adapter.fit(fields, np.random.default_rng(1))
    assert np.isfinite(metrics["ae/val_mse"])
    assert adapter.ae.resolution == (8, 10, 9) and adapter.ae.to_latent.out_features == 3
    assert adapter.ae.encoder_convs[0].out_channels == 4  # ae.base_channels reaches the model
    np.testing.assert_allclose(adapter.field_scale, fields.std(axis=(0, 2, 3, 4)) + 1e-6, rtol=1e-5)
    obs = {
        "state": rng.normal(size=(2, 5)).astype(np.float32),
        "field": rng.normal(size=(2, *FIELD_3D)).astype(np.float32),
    }
    out = adapter(obs)
    assert out.shape == (2, 8) and out.dtype == np.float32
    again = ObsAdapter(_space(FIELD_3D), ae_cfg=cfg)
    again.load_state_dict(adapter.state_dict())
    np.testing.assert_array_equal(again(obs), out)


def test_3d_fields_the_mode_cannot_take_are_rejected() -> None:
    with pytest.raises(ValueError, match=r"ae\.mode=pool pools \(C, H, W\).*ae=conv3d"):
        ObsAdapter(_space(FIELD_3D), ae_cfg={"mode": "pool"})
    with pytest.raises(ValueError, match=r"field of shape \(4, 8, 4, 9\).*resolution H = 4"):
        ObsAdapter(_space((4, 8, 4, 9)), ae_cfg={"mode": "conv"})
    with pytest.raises(ValueError, match=r"\(C, H, W\) or \(C, D, H, W\)"):
        ObsAdapter(_space((8, 8)), ae_cfg={"mode": "conv"})
    # Dropping the field needs no check of its shape.
    assert ObsAdapter(_space((4, 8, 4, 9)), ae_cfg={"enabled": False}).dim == 5


def test_conv3d_config_is_the_conv_mode_with_a_larger_code() -> None:
    ae = compose(["ae=conv3d"]).ae
    assert ae.enabled and ae.mode == "conv" and ae.latent_dim == 32
    assert (ae.base_channels, ae.max_channels) == (16, 64)


@pytest.mark.slow
def test_ball_lift_meta_train_with_the_pooled_field(taichi_cpu, tmp_path) -> None:
    from pearl_fluid.train import checkpoint as ck
    from pearl_fluid.train.meta_train import meta_train

    tiny = [
        "debug=default",
        "task=ball_lift",
        "ae=pool",
        "ae.pool_shape=[2,4]",
        "ae.max_fields=16",
        "task.num_train_tasks=2",
        "task.num_test_tasks=1",
        "task.max_episode_steps=8",
        "train.num_iterations=1",
        "train.num_initial_steps=16",
        "train.num_steps_prior=8",
        "train.num_extra_rl_steps_posterior=0",
        "train.num_eval_train_tasks=0",
        "train.num_eval_test_tasks=1",
        "train.num_eval_episodes=1",
        "meta_test.num_tasks=1",
        "meta_test.num_episodes=1",
        "+task.params.warmup_time=0.04",  # s; every reset warms the jet up (the test's cost)
        "logger.video=false",
        "logger.plots=false",
        f"run_dir={tmp_path / 'run'}",
    ]
    summary = meta_train(compose(tiny))
    assert np.isfinite(summary["meta_test"]["return_by_episode"]).all()
    state = ck.load_checkpoint(tmp_path / "run")
    adapter = state["adapter"]
    # 11 state entries + 3 channels x 2 x 4 cells; no auto-encoder weights
    assert state["agent"]["obs_dim"] == adapter["dim"] == 11 + 3 * 2 * 4
    assert adapter["ae_trained"] and adapter["ae"] is None
    assert adapter["field_scale"].shape == (3,) and np.isfinite(adapter["field_scale"]).all()


def test_entry_points_ask_the_family_whether_to_start_taichi(monkeypatch) -> None:
    import pearl_fluid.sim.runtime as runtime
    from pearl_fluid.config import compose
    from pearl_fluid.train.factories import init_runtime, make_family

    calls = []
    monkeypatch.setattr(runtime, "init_taichi", lambda **kw: calls.append(kw))
    init_runtime(compose(["debug=default"]))  # point_goal: no simulator
    assert calls == []
    user = compose(
        [
            "debug=default",
            "task.name=null",
            "task._target_=tests.train.tiny_families:SimPointGoalFamily",
            "sim.cpu_max_num_threads=1",
        ]
    )
    family = make_family(user)
    assert family.requires_sim
    init_runtime(user)
    init_runtime(user, family=family)
    assert [c["threads"] for c in calls] == [1, 1]  # from the sim section
    init_runtime(user, taichi=False)
    assert len(calls) == 2
