"""Mask R-CNN, the paper's classifier: configurations, network, checkpoints, training, inference.

Trained from scratch by ``scrapsort train-maskrcnn`` on the project's synthetic datasets; no
pretrained weights are downloaded anywhere.
"""
