# CMRTrack, ViT-B/16, 256 search: the paper's Anti-UAV410 setting (Implementation Details), DropMAE
# initialisation through MODEL.PRETRAIN_FILE. DATA, TRAIN and TEST equal experiments/ostrack/vitb_256.yaml
# (a test checks it), so the comparison with the baseline is fair; only MODEL.CMR, the plugin's loss
# weights and TEST.HISTORY_MODE are added.
DATA:
  MAX_SAMPLE_INTERVAL: 200
  MEAN: [0.485, 0.456, 0.406]
  STD: [0.229, 0.224, 0.225]
  NEG_RATIO: 0.3            # positive:negative = 7:3
  HISTORY:
    MAX_GAP: 1              # one historical search region
  SEARCH:
    CENTER_JITTER: 3.0
    FACTOR: 6.0
    SCALE_JITTER: 0.25
    SIZE: 256
    NUMBER: 1
  TEMPLATE:
    CENTER_JITTER: 0.0
    FACTOR: 2.0
    SCALE_JITTER: 0.0
    SIZE: 128
  TRAIN:
    DATASETS_NAME: [ANTIUAV410_train]
    DATASETS_RATIO: [1]
    SAMPLE_PER_EPOCH: 60000
  VAL:
    DATASETS_NAME: [ANTIUAV410_val]
    DATASETS_RATIO: [1]
    SAMPLE_PER_EPOCH: 10000
MODEL:
  PRETRAIN_FILE: "dropmae_pretrain_vit_base.pth"   # DropMAE (key "model"), as in the paper
  BACKBONE:
    TYPE: vit_base_patch16_224
    STRIDE: 16
  CMR:
    MOTION_SOURCE: learned
    MOTION_HIDDEN: 16
    MOTION_INPUT_STRIDE: 1     # the paper: Phi at the full 256 x 256 crop resolution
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
    NUM_CHANNELS: 256
TRAIN:
  MOTION_WEIGHT: 1.0
  CF_WEIGHT: 1.0
  CF_BG_WEIGHT: 1.0
  REL_WEIGHT: 1.0
  FUSION_WEIGHT: 1.0
  BACKBONE_MULTIPLIER: 0.1
  DROP_PATH_RATE: 0.1
  BATCH_SIZE: 64
  EPOCH: 30
  GIOU_WEIGHT: 2.0
  L1_WEIGHT: 5.0
  FOCAL_WEIGHT: 1.0
  GRAD_CLIP_NORM: 0.1
  LR: 0.0004
  LR_DROP_EPOCH: 24
  NUM_WORKER: 10
  OPTIMIZER: ADAMW
  PRINT_INTERVAL: 50
  SAVE_INTERVAL: 5
  VAL_EPOCH_INTERVAL: 5
  WEIGHT_DECAY: 0.0001
  AMP: False
  SCHEDULER:
    TYPE: step
    DECAY_RATE: 0.1
TEST:
  HISTORY_MODE: aligned
  EPOCH: 30
  SEARCH_FACTOR: 6.0
  SEARCH_SIZE: 256
  TEMPLATE_FACTOR: 2.0
  TEMPLATE_SIZE: 128
  WINDOW: True
  ABSENT_THRESHOLD: 0.0
