# A small one-stream ViT that trains in minutes on 2 CPU cores on the synthetic thermal-IR benchmark
# (python tracking/make_synthetic.py). experiments/cmrtrack/vit_tiny_synth.yaml differs only in the CMR parts.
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
  HEAD:
    TYPE: CENTER
    NUM_CHANNELS: 64
TRAIN:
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
  EPOCH: 10
  SEARCH_FACTOR: 4.0
  SEARCH_SIZE: 128
  TEMPLATE_FACTOR: 2.0
  TEMPLATE_SIZE: 64
