"""Grasp Network configurations: the paper's ResNet-50-FPN, a light CPU default, a tiny one.

Every size of the network lives here. The heightmap is a square of ``heightmap_size`` cells of
``pixel_size`` metres centred on the tray: 224 cells of 2 mm cover 0.448 m of the 0.45 m tray,
as in Zeng et al.'s visual pushing-grasping. The last (footprint) layer's kernel is not a field:
it follows from the 2F-85's pad geometry at the resolution the layer runs at (network.py).
"""

import dataclasses


@dataclasses.dataclass(frozen=True)
class GraspNetworkConfig:
    name: str
    # Heightmap cells a side (even, so that rotations keep the centre on the grid) and their
    # size, m.
    heightmap_size: int
    pixel_size: float
    # Rotations of the input that are scored, evenly spread over 180 degrees: a parallel
    # gripper's grasp at theta + pi is the grasp at theta with the pads swapped.
    num_rotations: int
    # Residual trunk: block type ("basic" or "bottleneck"), blocks per stage, stage widths.
    block: str
    stage_blocks: tuple[int, int, int, int]
    stage_widths: tuple[int, int, int, int]
    # Channels of every FPN level; groups of the GroupNorm layers that replace batch norm
    # (training is from scratch, one heightmap at a time).
    fpn_channels: int
    norm_groups: int
    # Channels into the footprint layer, and the stride (heightmap cells per feature cell, 1, 2
    # or 4) at which it runs; its scores are upsampled to the heightmap's cells.
    head_channels: int
    footprint_stride: int


CONFIGS = {
    # The paper's Fig. 7: ResNet-50-FPN, the footprint layer at the heightmap's resolution.
    "paper": GraspNetworkConfig(
        name="paper", heightmap_size=224, pixel_size=0.002, num_rotations=16,
        block="bottleneck", stage_blocks=(3, 4, 6, 3), stage_widths=(64, 128, 256, 512),
        fpn_channels=256, norm_groups=32, head_channels=32, footprint_stride=1),
    # A light one for CPU: one basic block a stage, narrow, the footprint layer at 4 mm.
    "default": GraspNetworkConfig(
        name="default", heightmap_size=224, pixel_size=0.002, num_rotations=16,
        block="basic", stage_blocks=(1, 1, 1, 1), stage_widths=(16, 32, 64, 128),
        fpn_channels=32, norm_groups=8, head_channels=8, footprint_stride=2),
    # For tests only: a coarse 7 mm heightmap, runs in a fraction of a second.
    "tiny": GraspNetworkConfig(
        name="tiny", heightmap_size=64, pixel_size=0.007, num_rotations=16,
        block="basic", stage_blocks=(1, 1, 1, 1), stage_widths=(8, 8, 16, 16),
        fpn_channels=8, norm_groups=4, head_channels=4, footprint_stride=1),
}


def ValidateGraspNetworkConfig(config: GraspNetworkConfig) -> None:
    """Raises ValueError naming the first impossible value."""
    if config.heightmap_size < 8 or config.heightmap_size % 2:
        raise ValueError(f"heightmap_size must be even and at least 8, got "
                         f"{config.heightmap_size}")
    if config.pixel_size <= 0:
        raise ValueError(f"pixel_size must be positive, got {config.pixel_size}")
    if config.num_rotations < 1:
        raise ValueError(f"num_rotations must be at least 1, got {config.num_rotations}")
    if config.block not in ("basic", "bottleneck"):
        raise ValueError(f"block must be 'basic' or 'bottleneck', got {config.block!r}")
    if len(config.stage_blocks) != 4 or len(config.stage_widths) != 4:
        raise ValueError("stage_blocks and stage_widths need one value per stage (4)")
    if config.footprint_stride not in (1, 2, 4):
        raise ValueError(f"footprint_stride must be 1, 2 or 4, got {config.footprint_stride}")
