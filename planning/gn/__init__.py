"""The Grasp Network (paper Sec. V-C): heightmaps, the network, its checkpoints and rewards.

The network starts from scratch (no pretrained weights are downloaded anywhere); it is trained
in simulation by self-supervision on the rewards of ``rewards.py``.
"""
