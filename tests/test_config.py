"""Config: attribute access, strict yaml merging with ``_BASE_`` inheritance, ``--cfg-options`` parsing."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from lib.config.core import ConfigNode, apply_cfg_options, parse_cfg_options
from lib.config.ostrack.config import default_config, update_config_from_file
from lib.models.ostrack.vit import build_vit_backbone
from lib.registry import get_script
from lib.train.base_functions import check_data_keys
from lib.utils.errors import ConfigError


def test_attribute_access_and_plain_dict_round_trip() -> None:
    cfg = default_config()
    assert cfg.MODEL.BACKBONE.TYPE == cfg["MODEL"]["BACKBONE"]["TYPE"] == "vit_base_patch16_224"
    cfg.TRAIN.LR = 1e-3
    assert cfg["TRAIN"]["LR"] == 1e-3
    assert ConfigNode(cfg.to_dict()) == cfg and type(cfg.to_dict()["MODEL"]) is dict
    with pytest.raises(AttributeError, match="NO_SUCH"):
        _ = cfg.NO_SUCH


def test_choice_returns_an_allowed_value_and_names_the_key_otherwise() -> None:
    cfg = ConfigNode({"TEST": {"MODE": "a"}})
    assert cfg.choice("TEST.MODE", ("a", "b")) == "a"
    with pytest.raises(ConfigError, match=r"TEST.MODE must be one of b, c, got 'a'"):
        cfg.choice("TEST.MODE", ("b", "c"))
    with pytest.raises(ConfigError, match="unknown config key 'TEST.NONE'"):
        cfg.choice("TEST.NONE", ("a",))


def test_experiment_file_overrides_defaults_and_inherits_base(tmp_path: Path) -> None:
    (tmp_path / "base.yaml").write_text("TRAIN:\n  EPOCH: 7\n  LR: 1\nDATA:\n  SEARCH:\n    SIZE: 128\n")
    (tmp_path / "child.yaml").write_text("_BASE_: base.yaml\nTRAIN:\n  EPOCH: 3\n  WEIGHT_DECAY: 1e-4\n")
    cfg = update_config_from_file(tmp_path / "child.yaml")
    assert cfg.TRAIN.EPOCH == 3 and cfg.DATA.SEARCH.SIZE == 128 and cfg.TRAIN.WEIGHT_DECAY == 1e-4
    assert cfg.TRAIN.LR == 1.0 and isinstance(cfg.TRAIN.LR, float)  # ints widen to floats
    assert cfg.MODEL.BACKBONE.TYPE == default_config().MODEL.BACKBONE.TYPE


@pytest.mark.parametrize("text, message", [
    ("TRAIN:\n  NO_SUCH: 1\n", "unknown config key TRAIN.NO_SUCH"),
    ("TRAIN:\n  EPOCH: 2.5\n", "TRAIN.EPOCH expects int, got float"),
    ("TRAIN:\n  AMP: 1\n", "TRAIN.AMP expects bool, got int"),
    ("TRAIN: 3\n", "TRAIN is a section"),
    ("TRAIN:\n  EPOCH: [1\n", "invalid yaml"),
    ("- 1\n", "expected a mapping"),
    ("_BASE_: missing.yaml\n", "missing.yaml"),
])
def test_bad_experiment_files_name_the_file_and_key(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as info:
        update_config_from_file(path)
    assert "bad.yaml" in str(info.value) or "missing.yaml" in str(info.value)


def test_base_cycles_are_refused(tmp_path: Path) -> None:
    (tmp_path / "a.yaml").write_text("_BASE_: b.yaml\n")
    (tmp_path / "b.yaml").write_text("_BASE_: a.yaml\n")
    with pytest.raises(ConfigError, match="a.yaml"):
        update_config_from_file(tmp_path / "a.yaml")


def test_cfg_options_parse_as_yaml_and_empty_is_the_empty_string() -> None:
    """Values are yaml (where PyYAML reads ``1e-3`` as a string; float keys accept it as a number)."""
    assert parse_cfg_options(["TRAIN.LR=1e-3", "DATA.TRAIN.DATASETS_NAME=[A, B]", "TRAIN.AMP=true",
                              "MODEL.PRETRAIN_FILE="]) == {
        "TRAIN": {"LR": "1e-3", "AMP": True}, "DATA": {"TRAIN": {"DATASETS_NAME": ["A", "B"]}},
        "MODEL": {"PRETRAIN_FILE": ""}}
    cfg = apply_cfg_options(default_config(), ["MODEL.PRETRAIN_FILE=", "TRAIN.EPOCH=5", "TRAIN.LR=1e-3"])
    assert cfg.MODEL.PRETRAIN_FILE == "" and cfg.TRAIN.EPOCH == 5 and cfg.TRAIN.LR == 1e-3
    with pytest.raises(ConfigError, match="--cfg-options: expected KEY=VALUE"):
        parse_cfg_options(["TRAIN.EPOCH"])
    with pytest.raises(ConfigError, match="--cfg-options: config key TRAIN.EPOCH expects int"):
        apply_cfg_options(default_config(), ["TRAIN.EPOCH="])


def test_cfg_options_that_conflict_and_list_items_of_the_wrong_type_are_refused() -> None:
    for options, message in ((["TRAIN.LR=1e-3", "TRAIN.LR.X=1"], "TRAIN.LR.X needs TRAIN.LR to be a section"),
                             (["TRAIN=1", "TRAIN.LR=2"], "TRAIN.LR needs TRAIN to be a section"),
                             (["TRAIN.LR.X=1", "TRAIN.LR=2"], "TRAIN.LR gives a value to a section"),
                             (["DATA.TRAIN.DATASETS_RATIO=[a]"], "DATA.TRAIN.DATASETS_RATIO[0] expects float"),
                             (["DATA.MEAN=[0.5, x, 1]"], "DATA.MEAN[1] expects float, got str 'x'"),
                             (["DATA.TRAIN.DATASETS_NAME=[A, 3]"], "DATASETS_NAME[1] expects str, got int 3")):
        with pytest.raises(ConfigError, match=re.escape(message)):
            apply_cfg_options(default_config(), options)
    cfg = apply_cfg_options(default_config(), ["DATA.TRAIN.DATASETS_RATIO=[0.7, 1]", "DATA.MEAN=[0, 0.5, 1]"])
    assert cfg.DATA.TRAIN.DATASETS_RATIO == [0.7, 1] and cfg.DATA.MEAN == [0.0, 0.5, 1.0]


def test_ostrack_options_that_are_not_implemented_are_refused_at_other_values() -> None:
    for option, message in (("DATA.SAMPLER_MODE=trident_pro", "DATA.SAMPLER_MODE='trident_pro' is not implemented"),
                            ("DATA.SEARCH.NUMBER=3", "DATA.SEARCH.NUMBER=3 is not implemented (only 1)"),
                            ("TRAIN.FREEZE_LAYERS=[0, 1]", "TRAIN.FREEZE_LAYERS=[0, 1] is not implemented"),
                            ("TRAIN.EPOCH=-5", "TRAIN.EPOCH: must be at least 1, got -5"),
                            ("TRAIN.SAVE_INTERVAL=0", "TRAIN.SAVE_INTERVAL: must be at least 1"),
                            ("DATA.MEAN=[0.5]", "DATA.MEAN: expected three per-channel values, got [0.5]"),
                            ("DATA.STD=[0.2, 0, 0.2]", "DATA.STD: expected three per-channel values, all positive")):
        with pytest.raises(ConfigError, match=re.escape(message)):
            check_data_keys(apply_cfg_options(default_config(), [option]))
    for option, key in (("MODEL.EXTRA_MERGER=true", "MODEL.EXTRA_MERGER"), ("MODEL.RETURN_STAGES=[2]",
                                                                            "MODEL.RETURN_STAGES")):
        with pytest.raises(ConfigError, match=f"{key}=.* is not supported"):
            build_vit_backbone(apply_cfg_options(default_config(), [option]), training=False)


def test_scripts_are_found_by_name_and_unknown_names_refused() -> None:
    for name in ("ostrack", "cmrtrack"):
        spec = get_script(name)
        assert spec.load_config("vit_tiny_synth").TRAIN.EPOCH > 0
    with pytest.raises(ConfigError, match="siamrpn"):
        get_script("siamrpn")
