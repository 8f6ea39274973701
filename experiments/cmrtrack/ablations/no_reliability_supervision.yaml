# Ablation (w/o reliability supervision) over experiments/cmrtrack/vit_tiny_synth.yaml; only the lines below differ.
_BASE_: ../vit_tiny_synth.yaml
TRAIN:
  REL_WEIGHT: 0.0              # r_t is still learned, by L_fusion only
