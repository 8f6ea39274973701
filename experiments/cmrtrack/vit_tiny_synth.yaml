# CMRTrack on the synthetic thermal-IR benchmark, 2 CPU cores. Equal to experiments/ostrack/vit_tiny_synth.yaml
# (a test checks it) except for MODEL.CMR, the plugin's loss weights and TEST.HISTORY_MODE.
DATA:
  MAX_SAMPLE_INTERVAL: 50
  NEG_RATIO: 0.3
  HISTORY:
    MAX_GAP: 1
  SEARCH:
    CENTER_JITTER: 3.0
    FACTOR: 4.0
    SCALE_JITTER: 0.25
    SIZE: 128
  TEMPLATE:
    FACTOR: 2.0
    SIZE: 64
  TRAIN:
    DATASETS_NAME: [SYNTH_IR_train]
    DATASETS_RATIO: [1]
    SAMPLE_PER_EPOCH: 2048
  VAL:
    DATASETS_NAME: [SYNTH_IR_val]
    DATASETS_RATIO: [1]
    SAMPLE_PER_EPOCH: 256
MODEL:
  PRETRAIN_FILE: ""
  BACKBONE:
    TYPE: vit_custom
    STRIDE: 8
    EMBED_DIM: 96
    DEPTH: 4
    NUM_HEADS: 4
    MLP_RATIO: 2.0
    PRETRAIN_IMG_SIZE: 128
  CMR:
    MOTION_SOURCE: learned
    MOTION_HIDDEN: 16
    MOTION_INPUT_STRIDE: 4     # CPU setting: Phi on D_t averaged 4x4 (targets are ~32 px in the 128 crop)
    TOKEN_MODULATION: True
    ALPHA: 0.5
    SCORE_FUSION: True
    BETA: 0.5
    RELIABILITY: learned
    COUNTERFACTUAL: True
    ERASE_SCALE: 1.0
    ERASE_MODE: global_mean
    MARGIN: 0.12
    TAU: 0.05
  HEAD:
    TYPE: CENTER
    NUM_CHANNELS: 64
TRAIN:
  MOTION_WEIGHT: 1.0
  CF_WEIGHT: 1.0
  CF_BG_WEIGHT: 1.0
  REL_WEIGHT: 1.0
  FUSION_WEIGHT: 1.0
  BACKBONE_MULTIPLIER: 1.0     # no pretrained backbone: train it at the full rate
  DROP_PATH_RATE: 0.0
  BATCH_SIZE: 32
  EPOCH: 10
  LR: 0.001
  LR_DROP_EPOCH: 8
  NUM_WORKER: 2
  PRINT_INTERVAL: 10
  SAVE_INTERVAL: 1
  VAL_EPOCH_INTERVAL: 1
  WEIGHT_DECAY: 0.0001
  GRAD_CLIP_NORM: 1.0
  SCHEDULER:
    TYPE: cosine
TEST:
  HISTORY_MODE: aligned
  EPOCH: 10
  SEARCH_FACTOR: 4.0
  SEARCH_SIZE: 128
  TEMPLATE_FACTOR: 2.0
  TEMPLATE_SIZE: 64
