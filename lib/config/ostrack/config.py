"""Default configuration of the ``ostrack`` script (the OSTrack baseline).

Key names follow the official OSTrack ``lib/config/ostrack/config.py``; keys that OSTrack does not have are marked
"(cmrtrack platform)". Experiment files ``experiments/ostrack/<name>.yaml`` override these values.
"""
from __future__ import annotations

from pathlib import Path

from lib.config.core import ConfigNode, apply_cfg_options, merge_experiment_file


def default_config() -> ConfigNode:
    """Return a fresh copy of the baseline defaults."""
    return ConfigNode({
        "MODEL": {
            "PRETRAIN_FILE": "",  # MAE/DropMAE (key "model") or OSTrack (key "net") checkpoint; "" = random init
            "EXTRA_MERGER": False,
            "RETURN_INTER": False,
            "RETURN_STAGES": [],
            "BACKBONE": {
                "TYPE": "vit_base_patch16_224",  # or vit_large_patch16_224, or vit_custom (sizes below)
                "STRIDE": 16,  # patch size
                "CAT_MODE": "direct",
                "SEP_SEG": False,
                "ADD_CLS_TOKEN": False,
                "CE_LOC": [],
                "CE_KEEP_RATIO": [],
                "CE_TEMPLATE_RANGE": "ALL",
                "EMBED_DIM": 768,  # (cmrtrack platform) used by vit_custom
                "DEPTH": 12,  # (cmrtrack platform) used by vit_custom
                "NUM_HEADS": 12,  # (cmrtrack platform) used by vit_custom
                "MLP_RATIO": 4.0,  # (cmrtrack platform) used by vit_custom
                "PRETRAIN_IMG_SIZE": 224,  # (cmrtrack platform) image size of the pretrained position grid
            },
            "HEAD": {
                "TYPE": "CENTER",
                "NUM_CHANNELS": 256,
            },
        },
        "TRAIN": {
            "LR": 0.0001,
            "WEIGHT_DECAY": 0.0001,
            "EPOCH": 300,
            "LR_DROP_EPOCH": 240,
            "BATCH_SIZE": 32,
            "NUM_WORKER": 8,
            "OPTIMIZER": "ADAMW",
            "BACKBONE_MULTIPLIER": 0.1,
            "GIOU_WEIGHT": 2.0,
            "L1_WEIGHT": 5.0,
            "FOCAL_WEIGHT": 1.0,  # (cmrtrack platform) OSTrack hard-codes 1
            "FREEZE_LAYERS": [0],
            "PRINT_INTERVAL": 50,
            "VAL_EPOCH_INTERVAL": 20,
            "SAVE_INTERVAL": 1,  # (cmrtrack platform) checkpoint every N epochs (and always after the last)
            "GRAD_CLIP_NORM": 0.1,
            "AMP": False,
            "AMP_DTYPE": "bf16",  # (cmrtrack platform) bf16 on CPU and CUDA, or fp16 on CUDA
            "DROP_PATH_RATE": 0.1,
            "SCHEDULER": {
                "TYPE": "step",  # step or cosine
                "DECAY_RATE": 0.1,
                "MIN_LR_RATIO": 0.0,  # (cmrtrack platform) cosine floor as a fraction of LR
                "WARMUP_EPOCHS": 0,  # (cmrtrack platform) linear warm-up epochs
            },
        },
        "DATA": {
            "SAMPLER_MODE": "causal",
            "MEAN": [0.485, 0.456, 0.406],
            "STD": [0.229, 0.224, 0.225],
            "MAX_SAMPLE_INTERVAL": 200,
            "NEG_RATIO": 0.0,  # (cmrtrack platform) share of negative samples; the paper uses 0.3 (7:3)
            "HISTORY": {
                "MAX_GAP": 1,  # (cmrtrack platform) history frame t-k with k in [1, MAX_GAP]
            },
            "AUG": {  # (cmrtrack platform) OSTrack's fixed augmentation probabilities, made configurable
                "GRAY_PROB": 0.05,
                "BRIGHTNESS_JITTER": 0.2,
                "FLIP_PROB": 0.5,
            },
            "TRAIN": {
                "DATASETS_NAME": ["ANTIUAV410_train"],
                "DATASETS_RATIO": [1],
                "SAMPLE_PER_EPOCH": 60000,
            },
            "VAL": {
                "DATASETS_NAME": ["ANTIUAV410_val"],
                "DATASETS_RATIO": [1],
                "SAMPLE_PER_EPOCH": 10000,
            },
            "SEARCH": {
                "SIZE": 256,
                "FACTOR": 4.0,
                "CENTER_JITTER": 3.0,
                "SCALE_JITTER": 0.25,
                "NUMBER": 1,
            },
            "TEMPLATE": {
                "NUMBER": 1,
                "SIZE": 128,
                "FACTOR": 2.0,
                "CENTER_JITTER": 0.0,
                "SCALE_JITTER": 0.0,
            },
        },
        "TEST": {
            "TEMPLATE_FACTOR": 2.0,
            "TEMPLATE_SIZE": 128,
            "SEARCH_FACTOR": 4.0,
            "SEARCH_SIZE": 256,
            "EPOCH": 300,
            "WINDOW": True,  # (cmrtrack platform) Hann window on the score map
            "ABSENT_THRESHOLD": 0.0,  # (cmrtrack platform) report [] below this windowed peak score; 0 disables
        },
    })


def update_config_from_file(path: str | Path, cfg: ConfigNode | None = None) -> ConfigNode:
    """Merge the experiment yaml at ``path`` over ``cfg`` (default: fresh defaults) and return the result."""
    return merge_experiment_file(default_config() if cfg is None else cfg, path)


def load_config(path: str | Path, options: list[str] | None = None) -> ConfigNode:
    """Defaults, then the yaml at ``path``, then ``--cfg-options`` overrides."""
    return apply_cfg_options(update_config_from_file(path), options)
