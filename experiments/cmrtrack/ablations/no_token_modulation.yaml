# Ablation (w/o motion-guided token modulation) over experiments/cmrtrack/vit_tiny_synth.yaml; only the lines below differ.
_BASE_: ../vit_tiny_synth.yaml
MODEL:
  CMR:
    TOKEN_MODULATION: False
