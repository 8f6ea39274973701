"""Pretrained weights: MAE/DropMAE encoders, OSTrack checkpoints, the official ViT-B 256 layout, bad files."""
from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from lib.config.ostrack.config import default_config
from lib.models import load_pretrained as lp
from lib.models.load_pretrained import load_pretrained
from lib.models.ostrack import build_ostrack, ostrack
from lib.train.admin.environment import make_settings
from lib.utils.errors import CheckpointError
from tests.test_model import images, tiny_cfg, tiny_model

DIM, DEPTH, GRID = 32, 2, 6  # tiny_cfg: embed 32, 2 blocks, 48 px pretrain image / patch 8


def mae_encoder(dim: int = DIM, depth: int = DEPTH, grid: int = GRID, seed: int = 0) -> dict[str, torch.Tensor]:
    """Encoder tensors named as in an MAE ``mae_pretrain_vit_*.pth`` file (patch size 8 here)."""
    gen = torch.Generator().manual_seed(seed)
    sd = {"cls_token": torch.randn(1, 1, dim, generator=gen),
          "pos_embed": torch.randn(1, 1 + grid * grid, dim, generator=gen),
          "patch_embed.proj.weight": torch.randn(dim, 3, 8, 8, generator=gen),
          "patch_embed.proj.bias": torch.randn(dim, generator=gen),
          "norm.weight": torch.randn(dim, generator=gen), "norm.bias": torch.randn(dim, generator=gen)}
    shapes = {"norm1.weight": (dim,), "norm1.bias": (dim,), "attn.qkv.weight": (3 * dim, dim),
              "attn.qkv.bias": (3 * dim,), "attn.proj.weight": (dim, dim), "attn.proj.bias": (dim,),
              "norm2.weight": (dim,), "norm2.bias": (dim,), "mlp.fc1.weight": (2 * dim, dim),
              "mlp.fc1.bias": (2 * dim,), "mlp.fc2.weight": (dim, 2 * dim), "mlp.fc2.bias": (dim,)}
    for i in range(depth):
        sd.update({f"blocks.{i}.{k}": torch.randn(*s, generator=gen) * 0.1 for k, s in shapes.items()})
    return sd


def mae_decoder(dim: int = DIM) -> dict[str, torch.Tensor]:
    """Decoder tensors of a full MAE / DropMAE checkpoint, which loading must ignore."""
    return {"mask_token": torch.zeros(1, 1, 16), "decoder_embed.weight": torch.zeros(16, dim),
            "decoder_pos_embed": torch.zeros(1, 37, 16), "decoder_blocks.0.norm1.weight": torch.zeros(16),
            "decoder_norm.weight": torch.zeros(16), "decoder_pred.weight": torch.zeros(192, 16)}


def grid_interp(pos: torch.Tensor, side: int) -> torch.Tensor:
    old = int((pos.shape[1] - 1) ** 0.5)
    grid = pos[:, 1:].transpose(1, 2).reshape(1, pos.shape[2], old, old)
    return F.interpolate(grid, size=(side, side), mode="bicubic", align_corners=False).flatten(2).transpose(1, 2)


def test_mae_encoder_loads_into_backbone(tmp_path):
    enc = mae_encoder()
    path = tmp_path / "mae_pretrain_vit_tiny.pth"
    torch.save({"model": enc}, path)
    model = tiny_model()
    head_before = model.box_head.conv1_ctr[0].weight.clone()
    report = load_pretrained(model, path)
    sd = model.state_dict()
    for key, tensor in enc.items():
        torch.testing.assert_close(sd[f"backbone.{key}"], tensor)
    torch.testing.assert_close(sd["backbone.pos_embed_z"], grid_interp(enc["pos_embed"], 4))
    torch.testing.assert_close(sd["backbone.pos_embed_x"], grid_interp(enc["pos_embed"], 8))
    assert torch.equal(model.box_head.conv1_ctr[0].weight, head_before)
    assert report.kind == "mae"
    assert len(report.loaded) == len(enc) + 2  # plus the derived pos_embed_z / pos_embed_x
    assert report.ignored == ()
    assert all(k.startswith("box_head.") for k in report.missing) and len(report.missing) == 90


def test_dropmae_full_checkpoint_ignores_decoder_and_resizes_grid(tmp_path):
    """A DropMAE/MAE training checkpoint holds the decoder too; its encoder grid (10x10) differs from ours."""
    enc = mae_encoder(grid=10)
    path = tmp_path / "dropmae_pretrain_vit_tiny.pth"
    torch.save({"model": {**enc, **mae_decoder()}, "epoch": 1599}, path)
    model = tiny_model()
    report = load_pretrained(model, path)
    assert sorted(report.ignored) == sorted(mae_decoder())
    torch.testing.assert_close(model.backbone.pos_embed_x.detach(), grid_interp(enc["pos_embed"], 8))
    assert model.backbone.pos_embed.shape == (1, 1 + GRID * GRID, DIM)
    torch.testing.assert_close(model.backbone.pos_embed[:, 1:].detach(), grid_interp(enc["pos_embed"], GRID))


def test_ostrack_checkpoint_round_trip_gives_same_outputs(tmp_path):
    source, target = tiny_model(seed=1), tiny_model(seed=2)
    path = tmp_path / "OSTrack_ep0030.pth.tar"
    torch.save({"net": source.state_dict(), "epoch": 30}, path)
    report = load_pretrained(target, path, strict=True)
    assert report.kind == "ostrack" and report.missing == () and report.ignored == ()
    z, x = images()
    with torch.no_grad():
        torch.testing.assert_close(target(z, x)["pred_boxes"], source(z, x)["pred_boxes"])


def test_shape_mismatch_is_refused_and_model_unchanged(tmp_path):
    path = tmp_path / "mae_pretrain_vit_wide.pth"
    torch.save({"model": mae_encoder(dim=48)}, path)
    model = tiny_model()
    before = {k: v.clone() for k, v in model.state_dict().items()}
    with pytest.raises(CheckpointError) as err:
        load_pretrained(model, path)
    message = str(err.value)
    assert "another architecture" in message and str(path) in message
    assert "file (1, 1, 48) vs model (1, 1, 32)" in message
    assert all(torch.equal(before[k], v) for k, v in model.state_dict().items())


def test_checkpoint_of_another_model_is_refused(tmp_path):
    path = tmp_path / "resnet.pth"
    torch.save({"net": {"conv1.weight": torch.zeros(64, 3, 7, 7), "fc.bias": torch.zeros(10)}}, path)
    with pytest.raises(CheckpointError, match="no tensor matches the model"):
        load_pretrained(tiny_model(), path)


def test_unknown_layout_and_strict_refusal(tmp_path):
    path = tmp_path / "weights.pth"
    torch.save({"state_dict": {}}, path)
    with pytest.raises(CheckpointError, match="'model' .* or 'net'"):
        load_pretrained(tiny_model(), path)
    torch.save({"model": mae_encoder()}, path)
    with pytest.raises(CheckpointError, match="strict loading failed, 90 missing"):
        load_pretrained(tiny_model(), path, strict=True)


def test_build_loads_pretrain_file_from_pretrained_dir_when_training(tmp_path, monkeypatch):
    settings = make_settings(tmp_path, tmp_path / "data", tmp_path / "out")
    monkeypatch.setattr(ostrack, "env_settings", lambda: settings)
    settings.pretrained_dir.mkdir()
    enc = mae_encoder(seed=5)
    torch.save({"model": enc}, settings.pretrained_dir / "mae_tiny.pth")
    cfg = tiny_cfg()
    cfg.MODEL.PRETRAIN_FILE = "mae_tiny.pth"
    trained = build_ostrack(cfg, training=True)
    torch.testing.assert_close(trained.backbone.cls_token.detach(), enc["cls_token"])
    assert not torch.equal(build_ostrack(cfg, training=False).backbone.cls_token.detach(), enc["cls_token"])
    cfg.MODEL.PRETRAIN_FILE = "missing.pth"
    with pytest.raises(CheckpointError, match="missing.pth: MODEL.PRETRAIN_FILE not found"):
        build_ostrack(cfg, training=True)


# ---- the official ViT-B 256 checkpoint layout ----

def official_vitb256_layout() -> dict[str, tuple[int, ...]]:
    """Names and shapes of ``OSTrack_ep0300.pth.tar['net']`` for ``vitb_256_mae_32x4_ep300`` (no CE).

    Written from the official botaoye/OSTrack sources, read through the code search: ``lib/models/ostrack/vit.py``
    (VisionTransformer keeps ``cls_token`` and ``pos_embed`` (1, 197, 768), qkv with bias, timm Mlp ``fc1/fc2``,
    LayerNorm eps 1e-6, the classifier ``head`` / ``pre_logits`` commented out), ``base_backbone.py``
    ``finetune_track`` (``pos_embed_z`` (1, 64, 768) for 128 px, ``pos_embed_x`` (1, 256, 768) for 256 px) and
    ``lib/models/layers/head.py`` ``CenterPredictor`` (``conv()`` = Sequential(Conv2d, BatchNorm2d, ReLU),
    channels 256/128/64/32, 1x1 ``conv5``); the key list matches the one printed in botaoye/OSTrack issue #119.
    """
    layout = {"backbone.cls_token": (1, 1, 768), "backbone.pos_embed": (1, 197, 768),
              "backbone.pos_embed_z": (1, 64, 768), "backbone.pos_embed_x": (1, 256, 768),
              "backbone.patch_embed.proj.weight": (768, 3, 16, 16), "backbone.patch_embed.proj.bias": (768,),
              "backbone.norm.weight": (768,), "backbone.norm.bias": (768,)}
    block = {"norm1.weight": (768,), "norm1.bias": (768,), "attn.qkv.weight": (2304, 768), "attn.qkv.bias": (2304,),
             "attn.proj.weight": (768, 768), "attn.proj.bias": (768,), "norm2.weight": (768,),
             "norm2.bias": (768,), "mlp.fc1.weight": (3072, 768), "mlp.fc1.bias": (3072,),
             "mlp.fc2.weight": (768, 3072), "mlp.fc2.bias": (768,)}
    for i in range(12):
        layout.update({f"backbone.blocks.{i}.{k}": s for k, s in block.items()})
    widths = (768, 256, 128, 64, 32)
    for branch, out in (("ctr", 1), ("offset", 2), ("size", 2)):
        for j in range(4):
            p, c_in, c_out = f"box_head.conv{j + 1}_{branch}", widths[j], widths[j + 1]
            layout.update({f"{p}.0.weight": (c_out, c_in, 3, 3), f"{p}.0.bias": (c_out,),
                           f"{p}.1.weight": (c_out,), f"{p}.1.bias": (c_out,), f"{p}.1.running_mean": (c_out,),
                           f"{p}.1.running_var": (c_out,), f"{p}.1.num_batches_tracked": ()})
        layout.update({f"box_head.conv5_{branch}.weight": (out, 32, 1, 1), f"box_head.conv5_{branch}.bias": (out,)})
    return layout


OFFICIAL_KEY_COUNT = 242  # 8 + 12 * 12 backbone tensors, 3 * (4 * 7 + 2) head tensors
OFFICIAL_PARAMS = 92_518_533  # "about 92.5 M" for OSTrack-256 without candidate elimination


@pytest.fixture(scope="module")
def vitb():
    torch.manual_seed(0)
    return build_ostrack(default_config(), training=False)


def test_vitb_keys_shapes_and_parameter_count_are_official(vitb):
    layout = official_vitb256_layout()
    ours = {k: tuple(v.shape) for k, v in vitb.state_dict().items()}
    assert len(layout) == OFFICIAL_KEY_COUNT
    assert ours == layout
    assert sum(p.numel() for p in vitb.parameters()) == OFFICIAL_PARAMS


def test_official_layout_checkpoint_loads_strictly(vitb, tmp_path):
    """A file built from the official layout alone (not from our model) loads with strict=True."""
    sd = {}
    for i, (name, shape) in enumerate(official_vitb256_layout().items()):
        sd[name] = torch.tensor(7) if name.endswith("num_batches_tracked") else torch.full(shape, i * 1e-3)
    path = tmp_path / "OSTrack_ep0300.pth.tar"
    torch.save({"net": sd, "epoch": 300, "net_type": "OSTrack"}, path)
    report = load_pretrained(vitb, path, strict=True)
    assert len(report.loaded) == OFFICIAL_KEY_COUNT
    assert torch.equal(vitb.state_dict()["box_head.conv5_size.bias"], sd["box_head.conv5_size.bias"])
    assert torch.equal(vitb.backbone.pos_embed_x.detach(), sd["backbone.pos_embed_x"])
    assert vitb.load_state_dict(lp.safe_load(path)["net"], strict=True).missing_keys == []


# ---- the released file layouts: DropMAE's encoder, objects beside the weights, incomplete encoders ----

def dropmae_encoder(grid: int = GRID, seed: int = 3) -> dict[str, torch.Tensor]:
    """Encoder tensors as DropMAE's ``models_mae.py`` names them: no ``cls_token`` (the ``pos_embed`` keeps its
    class slot), and the template / search frame-identity embeddings ``temporal_pos_embed_z`` / ``_x``."""
    enc = mae_encoder(grid=grid, seed=seed)
    del enc["cls_token"]
    gen = torch.Generator().manual_seed(seed + 1)
    enc["temporal_pos_embed_z"] = torch.randn(1, 1, DIM, generator=gen)
    enc["temporal_pos_embed_x"] = torch.randn(1, 1, DIM, generator=gen)
    return enc


def save_with_foreign_objects(tmp_path, path, content: dict) -> None:
    """``torch.save`` ``content`` plus what the public trainers store beside the weights: an ``argparse.Namespace``
    (MAE/DropMAE ``args``), numpy statistics and an object of a class from a module that does not exist here
    (OSTrack's ``lib.train.admin.settings``-style ``settings``)."""
    package = tmp_path / "foreign_pkg"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "settings.py").write_text("class Settings:\n    def __init__(self):\n        self.lr = 1e-4\n")
    sys.path.insert(0, str(tmp_path))
    try:
        settings = importlib.import_module("foreign_pkg.settings").Settings()
        torch.save({**content, "args": argparse.Namespace(P=0.1), "settings": settings,
                    "stats": {"loss": np.float64(0.5), "curve": np.zeros(3)}}, path)
    finally:
        sys.path.remove(str(tmp_path))
        for name in [n for n in sys.modules if n.startswith("foreign_pkg")]:
            del sys.modules[name]


def test_dropmae_layout_adds_frame_embeddings_to_the_track_grids(tmp_path):
    """DropTrack adds temporal_pos_embed_z / _x to every template / search token beside the position embedding;
    folded into pos_embed_z / pos_embed_x, the tokens are the same."""
    enc = dropmae_encoder(grid=10)
    path = tmp_path / "dropmae_pretrain_vit_tiny.pth"
    save_with_foreign_objects(tmp_path, path, {"model": {**enc, **mae_decoder()}, "epoch": 1599})
    model = tiny_model()
    report = load_pretrained(model, path)
    torch.testing.assert_close(model.backbone.pos_embed_z.detach(),
                               grid_interp(enc["pos_embed"], 4) + enc["temporal_pos_embed_z"])
    torch.testing.assert_close(model.backbone.pos_embed_x.detach(),
                               grid_interp(enc["pos_embed"], 8) + enc["temporal_pos_embed_x"])
    torch.testing.assert_close(model.backbone.blocks[1].attn.qkv.weight.detach(), enc["blocks.1.attn.qkv.weight"])
    assert sorted(report.ignored) == sorted(mae_decoder())
    assert "backbone.cls_token" in report.missing and not any(k.startswith("backbone.blocks") for k in report.missing)
    z, x = images()
    tokens = model.backbone.embed_tokens(z, x)
    patches_x = model.backbone.patch_embed(x)
    expected_x = patches_x + grid_interp(enc["pos_embed"], 8) + enc["temporal_pos_embed_x"]
    torch.testing.assert_close(tokens[:, 16:], expected_x)


def test_trainer_objects_beside_the_weights_are_read_as_placeholders(tmp_path):
    """OSTrack's trainer stores settings and stats objects beside ``net``; the weights load with weights_only,
    strictly, while a training checkpoint of this code with such objects is still refused."""
    source, target = tiny_model(seed=1), tiny_model(seed=2)
    path = tmp_path / "OSTrack_ep0300.pth.tar"
    save_with_foreign_objects(tmp_path, path, {"net": source.state_dict(), "epoch": 300})
    report = load_pretrained(target, path, strict=True)
    assert report.missing == () and report.ignored == ()
    z, x = images()
    with torch.no_grad():
        torch.testing.assert_close(target(z, x)["pred_boxes"], source(z, x)["pred_boxes"])
    with pytest.raises(CheckpointError, match="refused.*Unsupported global: GLOBAL argparse.Namespace"):
        lp.safe_load(path)


class _Payload:
    """Unpickling it would create ``marker``: what a malicious checkpoint's object does with ``__reduce__``."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def test_code_that_a_pretrained_file_names_is_never_run(tmp_path):
    """A function call in the pickle (not an object restored from its state) is refused even with placeholders."""
    marker = tmp_path / "ran"
    path = tmp_path / "mae_pretrain.pth"
    torch.save({"net": tiny_model(seed=1).state_dict(), "args": _Payload(marker)}, path)
    for opaque_objects in (True, False):
        with pytest.raises(CheckpointError, match="mae_pretrain.pth: refused"):
            lp.safe_load(path, opaque_objects=opaque_objects)
    with pytest.raises(CheckpointError, match="refused"):
        load_pretrained(tiny_model(seed=2), path, strict=True)
    assert not marker.exists()
    with pytest.raises(CheckpointError, match="checkpoint file not found"):
        lp.safe_load(tmp_path / "none.pth")


@pytest.mark.parametrize("depth", [1, 3])
def test_encoder_of_another_depth_is_refused(tmp_path, depth):
    path = tmp_path / f"mae_depth{depth}.pth"
    torch.save({"model": mae_encoder(depth=depth)}, path)
    model = tiny_model()
    before = {k: v.clone() for k, v in model.state_dict().items()}
    with pytest.raises(CheckpointError, match="encoder does not match.*another depth"):
        load_pretrained(model, path)
    assert all(torch.equal(before[k], v) for k, v in model.state_dict().items())


@pytest.mark.parametrize("change", ["no class slot", "one frame embedding", "frame embedding shape"])
def test_malformed_position_or_frame_embedding_is_refused_before_copying(tmp_path, change):
    enc = dropmae_encoder()
    if change == "no class slot":
        enc["pos_embed"] = enc["pos_embed"][:, 1:]
        expected = "pos_embed has 36 tokens, not 1 class slot"
    elif change == "one frame embedding":
        del enc["temporal_pos_embed_x"]
        expected = "temporal_pos_embed_z needs temporal_pos_embed_x"
    else:
        enc["temporal_pos_embed_x"] = torch.zeros(1, 2, DIM)
        expected = r"temporal_pos_embed_x has shape \(1, 2, 32\)"
    path = tmp_path / "dropmae_bad.pth"
    torch.save({"model": enc}, path)
    model = tiny_model()
    before = {k: v.clone() for k, v in model.state_dict().items()}
    with pytest.raises(CheckpointError, match=expected):
        load_pretrained(model, path)
    assert all(torch.equal(before[k], v) for k, v in model.state_dict().items())
