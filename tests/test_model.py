"""Tests of the interaction model: losses, rotations, encoders, text encoders, training, inference."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.stats import multivariate_normal

from foci_core.errors import DataFileError, FociError, PluginError
from foci_core.geometry.se3 import Pose, matrix_to_rot6d, rot6d_to_matrix
from foci_core.geometry.se3_torch import rot6d_to_matrix as rot6d_to_matrix_t
from foci_core.plugins.registry import get_registry
from foci_core.types import InteractionKind, TrainingSample
from foci_policies.model import synthetic
from foci_policies.model.config import GMMHeadConfig, MaskedPointNetConfig, PointNet2Config
from foci_policies.model.heads import GMMHeadModule, gmm_log_prob
from foci_policies.model.inference import load
from foci_policies.model.pointcloud import MaskedPointNetModule, PointNet2Module, farthest_point_sample
from foci_policies.model.training import train, train_interactions
from tests.small_model import FAST, SMALL_MODEL


def random_rotations(count: int, rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=(count, 4))
    return Pose.from_pos_quat(np.zeros((count, 3)), q, "wxyz").rotation


# --------------------------------------------------------------------------- losses and rotations


def test_gmm_nll_equals_closed_form_gaussian_mixture():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(4, 9))
    mu = rng.normal(size=(4, 3, 9))
    std = rng.uniform(0.2, 1.5, size=(4, 3, 9))
    pi = rng.dirichlet(np.ones(3), size=4)
    got = gmm_log_prob(torch.tensor(x), torch.tensor(np.log(pi)), torch.tensor(mu), torch.tensor(std)).numpy()
    want = [
        np.log(sum(pi[b, m] * multivariate_normal(mu[b, m], np.diag(std[b, m] ** 2)).pdf(x[b]) for m in range(3)))
        for b in range(4)
    ]
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)

    # The head's goal loss is that NLL of the last pose under its own mixture.
    torch.manual_seed(0)
    head = GMMHeadModule(GMMHeadConfig(components=1), context_dim=16, horizon=3).double()
    h = torch.randn(5, 16, dtype=torch.float64)
    target = torch.randn(5, 3, 9, dtype=torch.float64)
    log_pi, mu_t, std_t = head.mixture(h)
    single = [
        -multivariate_normal(mu_t[b, 0].detach().numpy(), np.diag(std_t[b, 0].detach().numpy() ** 2)).logpdf(
            target[b, -1].numpy()
        )
        for b in range(5)
    ]
    assert float(head.loss(h, target)["goal"].detach()) == pytest.approx(np.mean(single), rel=1e-9)
    assert float(log_pi.detach().exp().sum()) == pytest.approx(5.0)


def test_rot6d_round_trip_and_gram_schmidt():
    rng = np.random.default_rng(1)
    rot = random_rotations(64, rng)
    np.testing.assert_allclose(rot6d_to_matrix(matrix_to_rot6d(rot)), rot, atol=1e-12)
    back = rot6d_to_matrix_t(torch.tensor(matrix_to_rot6d(rot))).numpy()
    np.testing.assert_allclose(back, rot, atol=1e-12)
    # A perturbed 6-vector still gives a proper rotation, close to the one it came from.
    noisy = matrix_to_rot6d(rot) + rng.normal(scale=0.05, size=(64, 6))
    m = rot6d_to_matrix_t(torch.tensor(noisy)).numpy()
    np.testing.assert_allclose(m @ np.swapaxes(m, 1, 2), np.broadcast_to(np.eye(3), m.shape), atol=1e-10)
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=1e-10)
    assert np.abs(m - rot).max() < 0.3


# --------------------------------------------------------------------------- encoders


@pytest.mark.parametrize(
    "module",
    [
        PointNet2Module(PointNet2Config(group_size=16), 32),
        MaskedPointNetModule(MaskedPointNetConfig(group_size=16, hidden=16), 32),
    ],
)
def test_encoders_tokens_masking_and_point_order(module):
    rng = np.random.default_rng(2)
    pts = torch.tensor(rng.normal(size=(3, 200, 3)), dtype=torch.float32)
    module.eval()
    tokens, keep = module(pts, mask_ratio=0.4)
    assert tokens.shape == (3, 10, 32) and keep.all()  # no masking outside training
    perm = torch.randperm(200, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(module(pts[:, perm])[0], tokens, atol=1e-5, rtol=1e-5)
    module.train()
    _, keep = module(pts, mask_ratio=0.4, generator=torch.Generator().manual_seed(3))
    assert (keep.sum(1) == 6).all()  # exactly 40 % of the 10 cluster tokens dropped
    _, again = module(pts, mask_ratio=0.4, generator=torch.Generator().manual_seed(3))
    assert torch.equal(keep, again)


def test_farthest_point_sampling_spreads_centres():
    corners = torch.tensor([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=torch.float32)
    inner = torch.rand(100, 3, generator=torch.Generator().manual_seed(0)) * 0.5 + 0.25
    pts = torch.cat([inner, corners])[None]
    idx = farthest_point_sample(pts, 8)[0]
    assert set(idx.tolist()) == set(range(100, 108))  # the 8 corners are the farthest-spread points


# --------------------------------------------------------------------------- text encoders


def test_hash_text_encoder_is_deterministic_and_separates_instructions():
    enc = get_registry().build("text_encoder", "hash", {"dim": 32})
    a = enc.encode(["grasp the box", "grasp the box", "insert the peg into the hole"])
    assert a.shape == (3, 32) and a.dtype == np.float32
    np.testing.assert_array_equal(a[0], a[1])
    assert float(a[0] @ a[2]) < 0.9


def test_minilm_text_encoder_offline():
    enc = get_registry().build("text_encoder", "minilm", {})
    e = enc.encode(["pick up the red cube", "lift the red block", "insert the charger into the socket"])
    assert e.shape == (3, 384) and enc.dim == 384
    np.testing.assert_allclose(np.linalg.norm(e, axis=1), 1.0, atol=1e-5)
    assert float(e[0] @ e[1]) > float(e[0] @ e[2])


def test_clip_without_local_weights_is_a_clear_error(tmp_path):
    with pytest.raises(FociError, match="needs weights"):
        get_registry().build("text_encoder", "clip", {})
    with pytest.raises(FociError, match="does not exist"):
        get_registry().build("text_encoder", "clip", {"weights": str(tmp_path / "missing.bin")})


# --------------------------------------------------------------------------- training and inference


def test_augmentation_keeps_size_and_perturbs_clouds_slightly():
    from foci_policies.model.config import AugmentationConfig
    from foci_policies.model.dataset import augment_cloud, sample_points

    rng = np.random.default_rng(0)
    cloud = synthetic.box_surface(np.array([0.1, 0.06, 0.04]), 300, rng)
    aug = AugmentationConfig(point_dropout=0.3, jitter_translation=0.005, jitter_rotation_deg=2.0, point_noise=0.0)
    out = augment_cloud(cloud, 512, aug, rng)
    assert out.shape == (512, 3)
    # A rigid jitter of at most 5 mm per axis and 2 degrees moves the centroid by under ~1 cm.
    assert 0 < np.linalg.norm(out.mean(0) - cloud.mean(0)) < 0.012
    assert np.allclose(
        sorted(np.linalg.norm(out - out.mean(0), axis=1))[-1],
        np.linalg.norm(cloud - cloud.mean(0), axis=1).max(),
        atol=0.02,
    )
    np.testing.assert_array_equal(
        sample_points(cloud, 100, np.random.default_rng(1)), sample_points(cloud, 100, np.random.default_rng(1))
    )
    assert len(np.unique(sample_points(cloud, 300, rng), axis=0)) == 300  # no repeats when enough points


class _Stop(Exception):
    pass


def test_resume_continues_to_the_same_weights(tmp_path):
    samples = synthetic.grasp_from_above(4, 2, seed=3, points=256)
    cfg = {**FAST, "steps": 40, "checkpoint_every": 20}
    whole = train(samples, SMALL_MODEL, cfg, tmp_path / "whole", show_progress=False, resume=False)

    def stop_after_snapshot(record):
        if record["step"] == 25:
            raise _Stop()

    with pytest.raises(_Stop):
        train(samples, SMALL_MODEL, cfg, tmp_path / "cut", progress=stop_after_snapshot, show_progress=False)
    assert (tmp_path / "cut" / "last.pt").is_file() and not (tmp_path / "cut" / "model.pt").exists()
    steps = []
    resumed = train(
        samples, SMALL_MODEL, cfg, tmp_path / "cut", progress=lambda r: steps.append(r["step"]), show_progress=False
    )
    assert steps[0] == 21 and steps[-1] == 40
    a, b = torch.load(whole, weights_only=True), torch.load(resumed, weights_only=True)
    for key, value in a["state_dict"].items():
        assert torch.equal(value, b["state_dict"][key]), key
    assert [h["total"] for h in a["history"]] == [h["total"] for h in b["history"]]
    with pytest.raises(FociError, match="other configs or data"):
        train(samples, SMALL_MODEL, {**cfg, "lr": 5e-4}, tmp_path / "cut", show_progress=False)


def test_goi_and_ooi_models_with_pose_features(tmp_path):
    samples = synthetic.grasp_from_above(3, 2, seed=4, points=256) + synthetic.place_on_top(3, 2, seed=5, points=256)
    model = {
        **SMALL_MODEL,
        "pose_features": True,
        "horizon": 4,
        "pointcloud_encoder": {"name": "masked-pointnet", "params": {"group_size": 16, "hidden": 16}},
    }
    seen = []
    paths = train_interactions(
        samples, model, {**FAST, "steps": 10}, tmp_path, progress=seen.append, show_progress=True
    )
    assert [r["kind"] for r in seen] == ["GOI"] * 10 + ["OOI"] * 10
    assert torch.load(paths["GOI"], weights_only=True)["resolved"]["pointcloud_encoder"]["params"]["num_tokens"] == 10
    assert set(paths) == {"GOI", "OOI"} and paths["GOI"].parent.name == "goi"
    predictor = load(paths["OOI"].parent)  # the folder works as well as the file
    assert predictor.kind is InteractionKind.OOI and predictor.horizon == 4
    s = samples[-1]
    out = predictor.predict(
        s.source_cloud, s.target_cloud, "an instruction never seen", samples=3, source_in_target=s.source_in_target
    )
    assert out.shape == (3, 4)
    np.testing.assert_allclose(np.linalg.det(out.rotation), 1.0, atol=1e-5)
    with pytest.raises(FociError, match="source_in_target"):
        predictor.predict(s.source_cloud, s.target_cloud, s.instruction)


def test_user_mistakes_are_one_line_errors(tmp_path):
    samples = synthetic.place_on_top(2, 1, seed=0, points=64)
    with pytest.raises(PluginError, match="unknown goal_head 'gmmm'"):
        train(samples, {**SMALL_MODEL, "goal_head": {"name": "gmmm"}}, {"steps": 1}, tmp_path, show_progress=False)
    with pytest.raises(FociError, match="components"):
        train(
            samples,
            {**SMALL_MODEL, "goal_head": {"name": "gmm", "params": {"components": 0}}},
            {"steps": 1},
            tmp_path,
            show_progress=False,
        )
    with pytest.raises(FociError, match=r"training\.batch_sise"):
        train(samples, SMALL_MODEL, {"batch_sise": 4}, tmp_path, show_progress=False)
    with pytest.raises(FociError, match="empty"):
        train([], SMALL_MODEL, {"steps": 1}, tmp_path, show_progress=False)
    mixed = samples + synthetic.grasp_from_above(1, 1, seed=0, points=64)
    with pytest.raises(FociError, match="mix GOI and OOI"):
        train(mixed, SMALL_MODEL, {"steps": 1}, tmp_path, show_progress=False)
    bad = TrainingSample("t", InteractionKind.OOI, "x", np.zeros((5, 2)), np.zeros((5, 3)), Pose.identity((3,)))
    with pytest.raises(FociError, match="sample 0: source_cloud"):
        train([bad], SMALL_MODEL, {"steps": 1}, tmp_path, show_progress=False)
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(DataFileError, match="junk.pt") as junk:
        load(tmp_path / "junk.pt")
    assert "\n" not in str(junk.value)
    with pytest.raises(DataFileError, match="does not exist"):
        load(tmp_path / "nowhere" / "model.pt")


def test_a_model_is_made_of_the_parts_given_where_they_are_its_choice():
    """The policy's encoders and head are the recipe's parts, built once: a model whose choice
    they are is made of them; one that chose other parameters builds its own."""
    from foci_policies.model.config import ModelConfig, PartChoice
    from foci_policies.model.model import build_model

    registry = get_registry()
    config = ModelConfig(text_encoder=PartChoice(name="hash", params={"dim": 16}), width=32, heads=2)
    text = registry.build("text_encoder", "hash", {"dim": 16})
    head = registry.build("goal_head", "gmm")
    given = {"text_encoder": ("hash", text), "goal_head": ("gmm", head)}
    built = build_model(config, registry, given)
    assert built.text_encoder is text and built.resolved["text_dim"] == 16
    other = build_model(
        config, registry, {"text_encoder": ("hash", registry.build("text_encoder", "hash", {"dim": 8}))}
    )
    assert other.text_encoder is not text and other.resolved["text_dim"] == 16  # the model's choice, built anew
