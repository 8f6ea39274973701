# Ablation (motion baseline: raw temporal difference) over experiments/cmrtrack/vit_tiny_synth.yaml; only the lines below differ.
_BASE_: ../vit_tiny_synth.yaml
MODEL:
  CMR:
    MOTION_SOURCE: raw_difference   # M_t = D_t resized (peak-normalised), no Phi
    RELIABILITY: fixed              # no reliability learning: r_t = 1
    COUNTERFACTUAL: False
TRAIN:
  MOTION_WEIGHT: 0.0
  CF_WEIGHT: 0.0
  CF_BG_WEIGHT: 0.0
  REL_WEIGHT: 0.0
