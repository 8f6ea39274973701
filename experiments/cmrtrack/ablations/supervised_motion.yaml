# Ablation (motion baseline: supervised motion map) over experiments/cmrtrack/vit_tiny_synth.yaml; only the lines below differ.
_BASE_: ../vit_tiny_synth.yaml
MODEL:
  CMR:
    RELIABILITY: fixed         # fused with r_t = 1
    COUNTERFACTUAL: False
TRAIN:
  CF_WEIGHT: 0.0               # Phi trained by L_motion only
  CF_BG_WEIGHT: 0.0
  REL_WEIGHT: 0.0
