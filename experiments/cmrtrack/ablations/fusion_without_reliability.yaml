# Ablation (motion baseline: fusion without reliability) over experiments/cmrtrack/vit_tiny_synth.yaml; only the lines below differ.
_BASE_: ../vit_tiny_synth.yaml
MODEL:
  CMR:
    RELIABILITY: fixed         # r_t = 1; the counterfactual losses still train Phi
TRAIN:
  REL_WEIGHT: 0.0
