"""Sequence attributes (TC, OV, SV, FM, OC, DBC, TS, SS, MS, NS) for the per-attribute tables.

They come from the dataset (``<split>/att/<seq>.txt``, already on each :class:`Sequence`) or from a folder of the
same files given with ``--att_dir`` (the official toolkit ships them as ``annos/<split>/att/``).
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Iterable

from lib.utils.antiuav_io import ATTRIBUTES, read_attributes
from lib.utils.errors import DataError

LOG = logging.getLogger(__name__)

ATTRIBUTE_NAMES = {
    "TC": "Thermal Crossover", "OV": "Out-of-View", "SV": "Scale Variation", "FM": "Fast Motion",
    "OC": "Occlusion", "DBC": "Dynamic Background Clutter", "TS": "Tiny Size", "SS": "Small Size",
    "MS": "Medium Size", "NS": "Normal Size",
}


def load_attributes(sequences: Iterable[Any], att_dir: str | Path | None = None) -> dict[str, dict[str, bool]]:
    """Attributes by sequence name.

    Args:
        sequences: objects with ``.name`` and ``.attributes`` (dict or None).
        att_dir: folder of ``<seq>.txt`` attribute files; when given, every sequence must have one there.

    Returns:
        ``{seq: {"TC": bool, ...}}`` for the sequences that have attributes (a sequence without any is left out of
        the attribute tables, with a log line).
    """
    if att_dir is not None:
        folder = Path(att_dir)
        if not folder.is_dir():
            raise DataError(f"{folder}: attribute folder not found")
        return {seq.name: read_attributes(folder / f"{seq.name}.txt") for seq in sequences}
    found = {seq.name: seq.attributes for seq in sequences if seq.attributes is not None}
    missing = [seq.name for seq in sequences if seq.attributes is None]
    if found and missing:
        LOG.warning("no attribute file for %d sequence(s), left out of the attribute tables: %s",
                    len(missing), ", ".join(missing))
    return found


def attribute_groups(attributes: dict[str, dict[str, bool]]) -> dict[str, list[str]]:
    """``{attribute: [sequence names carrying it]}`` in :data:`ATTRIBUTES` order (empty when no attributes)."""
    if not attributes:
        return {}
    return {att: [seq for seq, flags in attributes.items() if flags.get(att, False)] for att in ATTRIBUTES}
