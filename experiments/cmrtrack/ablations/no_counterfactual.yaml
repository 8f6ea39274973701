# Ablation (paper Table: w/o counterfactual learning) over experiments/cmrtrack/vit_tiny_synth.yaml; only the lines below differ.
_BASE_: ../vit_tiny_synth.yaml
MODEL:
  CMR:
    COUNTERFACTUAL: False      # no target-erased history; y_r = sigmoid((s_f - s_b) / tau)
TRAIN:
  CF_WEIGHT: 0.0
  CF_BG_WEIGHT: 0.0
