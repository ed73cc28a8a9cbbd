"""Training encoders: ``mvbench pretrain`` and the default checkpoints the quick preset pretrains."""
