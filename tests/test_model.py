"""The OSTrack baseline model: shapes, decoding, attention variants and an independent functional reference."""
from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from lib.config.ostrack.config import default_config
from lib.models.layers.attn import set_explicit_attention
from lib.models.layers.head import CenterPredictor
from lib.models.ostrack import OSTrack, build_ostrack
from lib.utils.errors import ConfigError

TEMPLATE, SEARCH, PATCH = 32, 64, 8


def tiny_cfg(**backbone):
    """A vit_custom baseline small enough for CPU tests: 4x4 template and 8x8 search grids."""
    cfg = default_config()
    cfg.MODEL.BACKBONE.update(TYPE="vit_custom", EMBED_DIM=32, DEPTH=2, NUM_HEADS=4, MLP_RATIO=2.0,
                              STRIDE=PATCH, PRETRAIN_IMG_SIZE=48, **backbone)
    cfg.MODEL.HEAD.NUM_CHANNELS = 16
    cfg.DATA.TEMPLATE.SIZE, cfg.DATA.SEARCH.SIZE = TEMPLATE, SEARCH
    return cfg


def tiny_model(seed: int = 0) -> OSTrack:
    torch.manual_seed(seed)
    model = build_ostrack(tiny_cfg(), training=False).eval()
    with torch.no_grad():  # non-trivial BatchNorm statistics, so that the reference must apply them
        for module in model.modules():
            if isinstance(module, torch.nn.BatchNorm2d):
                module.running_mean.uniform_(-0.1, 0.1)
                module.running_var.uniform_(0.5, 1.5)
    return model


def images(batch: int = 2, seed: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    return (torch.randn(batch, 3, TEMPLATE, TEMPLATE, generator=gen),
            torch.randn(batch, 3, SEARCH, SEARCH, generator=gen))


# ---- independent functional reference, written from the OSTrack paper/code description on raw tensors ----

def ref_vit(sd: dict, z: torch.Tensor, x: torch.Tensor, heads: int, patch: int) -> torch.Tensor:
    """Patchify both images, add pos_embed_z / pos_embed_x, concatenate [z, x], pre-norm blocks, final norm."""
    def tokens(img, pos):
        t = F.conv2d(img, sd["backbone.patch_embed.proj.weight"], sd["backbone.patch_embed.proj.bias"], stride=patch)
        return t.flatten(2).transpose(1, 2) + pos

    def ln(t, name):
        return F.layer_norm(t, t.shape[-1:], sd[f"{name}.weight"], sd[f"{name}.bias"], eps=1e-6)

    h = torch.cat([tokens(z, sd["backbone.pos_embed_z"]), tokens(x, sd["backbone.pos_embed_x"])], dim=1)
    depth = 1 + max(int(k.split(".")[2]) for k in sd if k.startswith("backbone.blocks."))
    b, n, c = h.shape
    for i in range(depth):
        p = f"backbone.blocks.{i}"
        qkv = F.linear(ln(h, f"{p}.norm1"), sd[f"{p}.attn.qkv.weight"], sd[f"{p}.attn.qkv.bias"])
        q, k, v = qkv.view(b, n, 3, heads, c // heads).permute(2, 0, 3, 1, 4)
        attn = torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(c // heads), dim=-1)
        mixed = (attn @ v).transpose(1, 2).reshape(b, n, c)
        h = h + F.linear(mixed, sd[f"{p}.attn.proj.weight"], sd[f"{p}.attn.proj.bias"])
        hidden = F.gelu(F.linear(ln(h, f"{p}.norm2"), sd[f"{p}.mlp.fc1.weight"], sd[f"{p}.mlp.fc1.bias"]))
        h = h + F.linear(hidden, sd[f"{p}.mlp.fc2.weight"], sd[f"{p}.mlp.fc2.bias"])
    return ln(h, "backbone.norm")


def ref_head(sd: dict, fmap: torch.Tensor) -> dict:
    """Three towers of (conv3x3 + BN(eval) + ReLU) x4 then conv1x1; sigmoid-clamped score and size maps."""
    def tower(name):
        t = fmap
        for i in range(1, 5):
            p = f"box_head.conv{i}_{name}"
            t = F.conv2d(t, sd[f"{p}.0.weight"], sd[f"{p}.0.bias"], padding=1)
            t = F.batch_norm(t, sd[f"{p}.1.running_mean"], sd[f"{p}.1.running_var"], sd[f"{p}.1.weight"],
                             sd[f"{p}.1.bias"], training=False, eps=1e-5)
            t = F.relu(t)
        return F.conv2d(t, sd[f"box_head.conv5_{name}.weight"], sd[f"box_head.conv5_{name}.bias"])

    score = tower("ctr").sigmoid().clamp(1e-4, 1 - 1e-4)
    size = tower("size").sigmoid().clamp(1e-4, 1 - 1e-4)
    offset = tower("offset")
    fs = score.shape[-1]
    boxes = []
    for s, sz, off in zip(score, size, offset):
        flat = int(torch.argmax(s.flatten()))
        row, col = divmod(flat, fs)
        boxes.append(torch.stack([(col + off[0, row, col]) / fs, (row + off[1, row, col]) / fs,
                                  sz[0, row, col], sz[1, row, col]]))
    return {"score_map": score, "size_map": size, "offset_map": offset, "pred_boxes": torch.stack(boxes)[:, None]}


def reference_forward(sd: dict, z: torch.Tensor, x: torch.Tensor, heads: int, patch: int) -> dict:
    feat = ref_vit(sd, z, x, heads, patch)
    n_x = (x.shape[-1] // patch) ** 2
    fmap = feat[:, -n_x:].transpose(1, 2).reshape(feat.shape[0], feat.shape[2], x.shape[-2] // patch, -1)
    return {**ref_head(sd, fmap), "backbone_feat": feat}


# ---- tests ----

def test_forward_shapes_and_ranges():
    out = tiny_model()(*images())
    grid = SEARCH // PATCH
    assert out["pred_boxes"].shape == (2, 1, 4)
    assert out["score_map"].shape == (2, 1, grid, grid)
    assert out["size_map"].shape == (2, 2, grid, grid)
    assert out["offset_map"].shape == (2, 2, grid, grid)
    assert out["backbone_feat"].shape == (2, (TEMPLATE // PATCH) ** 2 + grid ** 2, 32)
    assert out["score_map"].min() >= 1e-4 and out["score_map"].max() <= 1 - 1e-4


def test_matches_independent_reference():
    model = tiny_model()
    z, x = images()
    with torch.no_grad():
        ours = model(z, x)
        ref = reference_forward(model.state_dict(), z, x, heads=4, patch=PATCH)
    for key in ("backbone_feat", "score_map", "size_map", "offset_map", "pred_boxes"):
        torch.testing.assert_close(ours[key], ref[key], atol=1e-5, rtol=1e-5, msg=key)


def test_explicit_attention_gives_same_outputs():
    model = tiny_model()
    z, x = images()
    with torch.no_grad():
        fused = model(z, x)
        assert set_explicit_attention(model, True) == 2
        explicit = model(z, x)
    torch.testing.assert_close(fused["backbone_feat"], explicit["backbone_feat"], atol=1e-5, rtol=1e-5)


def test_reusable_pieces_compose_to_forward():
    model = tiny_model()
    z, x = images()
    with torch.no_grad():
        out = model(z, x)
        feat = model.forward_backbone(z, x)
        fmap = model.search_feature_map(feat)
        head = model.forward_head(fmap)
    grid = SEARCH // PATCH
    assert fmap.shape == (2, 32, grid, grid)
    torch.testing.assert_close(fmap[:, :, 1, 2], feat[:, (TEMPLATE // PATCH) ** 2 + grid + 2])
    for key in head:
        torch.testing.assert_close(head[key], out[key])


def test_cal_bbox_decodes_at_peak_of_any_map():
    score = torch.zeros(2, 1, 4, 5)
    score[0, 0, 2, 3] = 1.0
    score[1, 0, 0, 4] = 1.0
    size = torch.rand(2, 2, 4, 5)
    offset = torch.rand(2, 2, 4, 5)
    boxes = CenterPredictor.cal_bbox(score, size, offset)
    expected0 = [(3 + offset[0, 0, 2, 3]) / 5, (2 + offset[0, 1, 2, 3]) / 4, size[0, 0, 2, 3], size[0, 1, 2, 3]]
    expected1 = [(4 + offset[1, 0, 0, 4]) / 5, (0 + offset[1, 1, 0, 4]) / 4, size[1, 0, 0, 4], size[1, 1, 0, 4]]
    torch.testing.assert_close(boxes, torch.tensor([expected0, expected1]))


def test_pos_embeds_are_bicubic_interpolations_of_pretrained_grid():
    model = tiny_model()
    bb = model.backbone
    grid = bb.pos_embed[:, 1:].detach().transpose(1, 2).reshape(1, 32, 6, 6)
    expected_z = F.interpolate(grid, size=(4, 4), mode="bicubic", align_corners=False).flatten(2).transpose(1, 2)
    torch.testing.assert_close(bb.pos_embed_z.detach(), expected_z)
    assert bb.pos_embed_x.shape == (1, 64, 32)


def test_drop_path_only_when_training():
    cfg = tiny_cfg()
    cfg.TRAIN.DROP_PATH_RATE = 0.2
    trained = build_ostrack(cfg, training=True)
    assert trained.backbone.blocks[-1].drop_path.drop_prob == pytest.approx(0.2)
    assert isinstance(build_ostrack(cfg, training=False).backbone.blocks[-1].drop_path, torch.nn.Identity)


def test_deterministic_under_seed():
    a, b, other = (tiny_model(seed=k).state_dict() for k in (3, 3, 4))
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert any(not torch.equal(a[k], other[k]) for k in a)  # the seed is what sets them


def test_unknown_backbone_type_names_key():
    cfg = tiny_cfg()
    cfg.MODEL.BACKBONE.TYPE = "resnet50"
    with pytest.raises(ConfigError, match="MODEL.BACKBONE.TYPE"):
        build_ostrack(cfg, training=False)


@pytest.mark.parametrize("key,value", [("CE_LOC", [3, 6]), ("CAT_MODE", "partition")])
def test_unsupported_options_name_key(key, value):
    cfg = tiny_cfg()
    cfg.MODEL.BACKBONE[key] = value
    with pytest.raises(ConfigError, match=f"MODEL.BACKBONE.{key}"):
        build_ostrack(cfg, training=False)


def test_bf16_forward_close_to_fp32():
    model = tiny_model()
    z, x = images()
    with torch.no_grad():
        fp32 = model(z, x)
        bf16 = model.to(torch.bfloat16)(z.bfloat16(), x.bfloat16())
    assert bf16["pred_boxes"].dtype == torch.float32
    torch.testing.assert_close(bf16["backbone_feat"].float(), fp32["backbone_feat"], atol=0.15, rtol=0.05)


def test_layer_norms_use_official_eps():
    norms = [m for m in tiny_model().modules() if isinstance(m, torch.nn.LayerNorm)]
    assert len(norms) == 2 * 2 + 1 and all(m.eps == 1e-6 for m in norms)
