# Ablation (erasing fill: local_mean) over experiments/cmrtrack/vit_tiny_synth.yaml; only the lines below differ.
_BASE_: ../vit_tiny_synth.yaml
MODEL:
  CMR:
    ERASE_MODE: local_mean
