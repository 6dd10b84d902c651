# The BGS policy fine-tuned on backend=sim_shifted (the real-cell stand-in), as the paper
# fine-tunes its blackbox policy on the real robot: 40 BGS iterations of 30 throws each, no
# replayed throws, the catch reward, from the shipped sim checkpoint. The command that made the
# checkpoint and its training curve: docs/bgs_training.md (docs/training_logs/finetune_shifted).
defaults:
  - bgs
  - _self_
name: bgs_finetuned
checkpoint: controllers/bgs/checkpoints/bgs_shifted.npz
