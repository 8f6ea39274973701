"""Loading pretrained weights into a tracker whose ``backbone`` is the OSTrack ViT.

Two layouts are recognised by their top-level key:

* ``model``: an MAE or DropMAE checkpoint. Its encoder tensors (``patch_embed.*``, ``cls_token``, ``pos_embed``,
  ``blocks.*``, ``norm.*``) go into ``model.backbone``; the decoder (``decoder_*``), ``mask_token`` and anything
  else are ignored. The position grid is interpolated to the backbone's ``pos_embed`` and to the template and
  search grids (``pos_embed_z``, ``pos_embed_x``). DropMAE has no ``cls_token`` but two frame-identity
  embeddings, ``temporal_pos_embed_z`` and ``temporal_pos_embed_x`` (1, 1, C), which DropTrack adds to every
  template and search token beside the position embedding; here they are added into ``pos_embed_z`` and
  ``pos_embed_x``, which gives the same tokens without new parameters.
* ``net``: an OSTrack checkpoint (the whole model, as written by OSTrack's trainer), loaded key by key.

Files are read with ``torch.load(..., weights_only=True)``; objects that hold no weights (OSTrack's trainer
settings, MAE's ``argparse.Namespace`` of arguments) are read as inert placeholders
(:func:`lib.utils.checkpoint.safe_load` with ``opaque_objects``). The backbone must be complete: an encoder tensor
of the model that the file lacks (other than ``cls_token``, which OSTrack does not use), or a ``blocks.*`` tensor
of the file that the model lacks (another depth), refuses the file. So do shape mismatches and a ``pos_embed``
that is not a class slot plus a square grid, all before a single tensor is copied.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import torch
from torch import nn

from lib.utils.checkpoint import safe_load
from lib.utils.errors import CheckpointError

logger = logging.getLogger(__name__)

_ENCODER_KEYS = ("cls_token", "pos_embed")
_ENCODER_PREFIXES = ("patch_embed.", "blocks.", "norm.")
_DERIVED_POS = ("backbone.pos_embed_z", "backbone.pos_embed_x")
_FRAME_EMBEDS = ("temporal_pos_embed_z", "temporal_pos_embed_x")  # DropMAE's template / search frame identity
_OPTIONAL = ("backbone.cls_token",)  # unused by OSTrack's one-stream backbone; DropMAE has none
_SHOWN_MISMATCHES = 5


@dataclass(frozen=True)
class LoadReport:
    """What a :func:`load_pretrained` call did. Key names are the model's (``loaded``, ``missing``) or the
    file's (``ignored``)."""

    path: str
    kind: str  # "mae" (key "model", MAE or DropMAE) or "ostrack" (key "net")
    loaded: tuple[str, ...]
    missing: tuple[str, ...]
    ignored: tuple[str, ...]

    def summary(self) -> str:
        return (f"{self.path} ({self.kind}): {len(self.loaded)} tensors loaded, {len(self.missing)} missing, "
                f"{len(self.ignored)} ignored")


def _tensor_dict(state: object, path: Path, key: str) -> dict[str, torch.Tensor]:
    if not isinstance(state, Mapping) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise CheckpointError(f"{path}: entry {key!r} is not a mapping of names to tensors")
    return {str(k).removeprefix("module."): v for k, v in state.items()}


def _read(path: Path) -> tuple[str, dict[str, torch.Tensor]]:
    """-> (kind, tensors) of the file, tensors named as in the file."""
    checkpoint = safe_load(path, opaque_objects=True)
    if isinstance(checkpoint, Mapping) and "net" in checkpoint:
        return "ostrack", _tensor_dict(checkpoint["net"], path, "net")
    if isinstance(checkpoint, Mapping) and "model" in checkpoint:
        return "mae", _tensor_dict(checkpoint["model"], path, "model")
    raise CheckpointError(f"{path}: expected a dict with key 'model' (MAE/DropMAE) or 'net' (OSTrack)")


def _map_names(kind: str, tensors: dict[str, torch.Tensor]) -> tuple[dict[str, torch.Tensor], list[str]]:
    """File names -> model names; returns (mapped, ignored file keys before the model is consulted)."""
    if kind == "ostrack":
        return dict(tensors), []
    mapped, ignored = {}, []
    for name, tensor in tensors.items():
        if name in _ENCODER_KEYS or name.startswith(_ENCODER_PREFIXES):
            mapped[f"backbone.{name}"] = tensor
        else:
            ignored.append(name)
    return mapped, ignored


def _take_frame_embeds(path: Path, tensors: dict[str, torch.Tensor],
                       dim: int) -> tuple[torch.Tensor, torch.Tensor] | None:
    """Remove DropMAE's (template, search) frame-identity embeddings from ``tensors``; each must be (1, 1, dim)."""
    found = [name for name in _FRAME_EMBEDS if name in tensors]
    if not found:
        return None
    absent = [name for name in (*_FRAME_EMBEDS, "pos_embed") if name not in tensors]
    if absent:
        raise CheckpointError(f"{path}: {found[0]} needs {' and '.join(absent)} beside it (a DropMAE file holds "
                              f"all three)")
    embeds = tuple(tensors.pop(name) for name in _FRAME_EMBEDS)
    for name, tensor in zip(_FRAME_EMBEDS, embeds):
        if tuple(tensor.shape) != (1, 1, dim):
            raise CheckpointError(f"{path}: {name} has shape {tuple(tensor.shape)}, the model needs (1, 1, {dim})")
    return embeds[0], embeds[1]


def _check_pos_grid(path: Path, pos_embed: torch.Tensor, start: int) -> None:
    """CheckpointError unless ``pos_embed`` (1, start + G*G, C) holds ``start`` class slots and a square grid."""
    grid = pos_embed.shape[1] - start
    if grid <= 0 or math.isqrt(grid) ** 2 != grid:
        raise CheckpointError(f"{path}: pos_embed has {pos_embed.shape[1]} tokens, not {start} class slot(s) plus a "
                              f"square grid")


def _refuse_partial_encoder(path: Path, missing: tuple[str, ...], ignored: list[str]) -> None:
    """CheckpointError when the file does not fill the model's encoder (``missing``: the model tensors it does not
    load) or holds blocks that the model lacks (among ``ignored``)."""
    missing = [n for n in missing if n.startswith("backbone.") and n not in _OPTIONAL]
    extra = [n for n in ignored if n.removeprefix("backbone.").startswith("blocks.")]
    if missing or extra:
        raise CheckpointError(f"{path}: the encoder does not match the model's ({len(missing)} backbone tensors "
                              f"missing, first {missing[:2]}; {len(extra)} block tensors the model lacks, first "
                              f"{extra[:2]}): another depth or layout?")


def _shape_problem(name: str, tensor: torch.Tensor, target: torch.Tensor, kind: str) -> bool:
    """True when ``tensor`` cannot be loaded into ``target``. An MAE ``pos_embed`` may have another grid size."""
    if kind == "mae" and name == "backbone.pos_embed":
        return tensor.ndim != 3 or tensor.shape[0] != 1 or tensor.shape[2] != target.shape[2]
    return tensor.shape != target.shape


def _refuse_mismatches(path: Path, mapped: dict[str, torch.Tensor], targets: dict[str, torch.Tensor],
                       kind: str) -> None:
    bad = [name for name, tensor in mapped.items() if _shape_problem(name, tensor, targets[name], kind)]
    if bad:
        shown = "; ".join(f"{name}: file {tuple(mapped[name].shape)} vs model {tuple(targets[name].shape)}"
                          for name in bad[:_SHOWN_MISMATCHES])
        raise CheckpointError(f"{path}: {len(bad)} tensor shapes differ from the model (checkpoint of another "
                              f"architecture?): {shown}")


def load_pretrained(model: nn.Module, path: str | Path, strict: bool = False) -> LoadReport:
    """Load the MAE/DropMAE (key ``model``) or OSTrack (key ``net``) file at ``path`` into ``model`` in place.

    Args:
        model: a module with a ``backbone`` attribute (:class:`~lib.models.ostrack.base_backbone.BaseBackbone`).
        path: checkpoint file.
        strict: refuse the file unless every model tensor is loaded and no file tensor is ignored.

    Raises:
        CheckpointError: unreadable file, unknown layout, shape mismatches, no tensor in common with the model,
            an incomplete encoder or one of another depth, a malformed ``pos_embed`` or frame embedding, or
            (``strict``) missing or ignored tensors. The model is unchanged then.
    """
    path = Path(path)
    kind, tensors = _read(path)
    targets = model.state_dict()
    frame_embeds = _take_frame_embeds(path, tensors, model.backbone.pos_embed.shape[2]) if kind == "mae" else None
    mapped, ignored = _map_names(kind, tensors)
    ignored += [name for name in mapped if name not in targets]
    mapped = {name: tensor for name, tensor in mapped.items() if name in targets}
    if not mapped:
        raise CheckpointError(f"{path}: no tensor matches the model (checkpoint of another architecture?)")
    _refuse_mismatches(path, mapped, targets, kind)
    pos_embed = mapped.pop("backbone.pos_embed") if kind == "mae" and "backbone.pos_embed" in mapped else None
    if pos_embed is not None:
        _check_pos_grid(path, pos_embed, model.backbone.patch_start_index)
    loaded = set(mapped) | ({"backbone.pos_embed", *_DERIVED_POS} if pos_embed is not None else set())
    missing = tuple(name for name in targets if name not in loaded)
    _refuse_partial_encoder(path, missing, ignored)
    if strict and (missing or ignored):
        raise CheckpointError(f"{path}: strict loading failed, {len(missing)} missing (first: {list(missing[:3])}),"
                              f" {len(ignored)} unexpected (first: {ignored[:3]})")
    with torch.no_grad():
        model.load_state_dict(mapped, strict=False)
        if pos_embed is not None:
            model.backbone.load_pos_embed(pos_embed, frame_embeds)
    report = LoadReport(str(path), kind, tuple(n for n in targets if n in loaded), missing, tuple(ignored))
    logger.info("pretrained weights %s", report.summary())
    return report
