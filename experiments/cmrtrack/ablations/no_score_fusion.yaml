# Ablation (w/o reliability-aware score fusion) over experiments/cmrtrack/vit_tiny_synth.yaml; only the lines below differ.
_BASE_: ../vit_tiny_synth.yaml
MODEL:
  CMR:
    SCORE_FUSION: False        # S_final = S_t; no fusion module, no reliability, no L_fusion / L_rel
TRAIN:
  FUSION_WEIGHT: 0.0
  REL_WEIGHT: 0.0
