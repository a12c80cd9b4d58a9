"""Which of the Grasp Network's (rotation, cell) grasps the policy may take.

The heightmap covers the tray's floor only, so the network cannot see the walls; and a grasp
that failed without moving anything fails again on the unchanged scene (the simulation is
deterministic, the network does not learn during an episode). The masks, True where
allowed:

- WallClearMask: the open fingers' footprint (their outer faces along the closing axis, the
  pads' length across) stays ``oracle.WALL_CLEARANCE`` inside the tray's inner walls
  (``oracle.FingersClearWalls``, which the oracle and the engineered baseline use too). A
  finger that lands on a wall top stops the descent and the closing: a collision.
- FittedWallClearMask: the same at each grasp's fitted opening (FittedOpening), for the grasps
  near a wall that the pre-grasp opening's fingers would land on it.
- ExclusionMask: cells within ``radius`` of a failed grasp at rotations within ``angle`` of
  its direction (modulo pi: the pads are interchangeable).
- SinglePieceMask: the region the pads close over (the opening between them, a pad's length
  across) overlaps exactly one detected piece, and that piece reaches the closing axis.
  Closing on two pieces lifts both, and a multi-pick of mixed classes puts one of them into
  the wrong bin; closing on none is a miss; a piece only in the region's side is pinched by
  the pads' ends.
- FingerLandingMask: the open fingers' own footprints (each finger, pad and link, reaches
  FINGER_OUTER_BEYOND_PAD beyond its gripping face, a pad's length across, and a cell's
  margin around) land on free floor. The fingertips descend to the floor, so a finger over
  any piece, a neighbour or the grasped piece's own end, lands on it: a collision, or a
  piece pressed away before the pads close. (The first grasp of seed 0 in the Sec. VI-D
  run: a finger's link landed on a neighbour 57 mm from the grasp's middle, 17 mm beyond
  the pad's face.)
- SureClassMask: the pads close over no detection the detector scored under a threshold:
  its score is its confidence in the class, which names the bin.
- ApartFromOtherClassMask: the pads close over no detection lying within a clearance of a
  detection of another class, which would go up with it and into the wrong bin.
- WideGripMask: the piece's silhouette is at least a given width across where the pads'
  middles meet, meant to keep them from pinching a wire or an edge, which they hold weakly.
- CentredGripMask: the piece lies on the closing axis near the grasp's middle, so that both
  pads meet it at once instead of one pushing it along the floor to the other.
- InnerGripMask: the grasp's middle lies on a piece, at least a margin inside its
  silhouette's edge, so that the closing axis crosses the piece instead of grazing its edge,
  where the pads' ends meet it and it turns out from between them.
- BalancedGripMask: the closing axis passes near the centroid of the piece's top-down
  silhouette (its centre of mass, for a piece of even thickness), across the axis, so that
  the pads hold it about its weight instead of by one end, which gravity and the carry turn
  about the pads until it slides out sideways.

BestGraspLandingOnFloor is FingerLandingMask as a preference at each grasp's own opening: the
best allowed grasp whose fingers, open as the grasp will descend, land on free floor.

ClassClosedOver names the class of the piece a grasp closes over, the bin it goes to;
InstanceClosedOver names that piece's detection, and TopClosedOver how high its top stands
between the pads (the policy's ``grasp_below_top`` closes the pads below it).
"""

import dataclasses
from collections.abc import Callable, Sequence

import cv2
import numpy as np

from planning.gn.config import GraspNetworkConfig
from planning.gn.heightmap import Heightmap
from planning.gn.network import GraspPrediction, PredictionFromScores, RotationAngles
from planning.policies.base import WorkspaceBounds
from planning.policies.oracle import (
    FINGER_OUTER_BEYOND_PAD,
    PAD_HALF_LENGTH,
    FingersClearWalls,
)

# A detection overlaps the pads' closing region when at least this many of its heightmap cells
# lie in it (a neighbour's edge grazing the region is not counted).
OVERLAP_CELLS = 3
# The strip on each side of the closing axis, m, where the pads' middles meet: the piece a
# grasp closes over must reach into it (a third of the pads' half length).
CENTRAL_HALF_WIDTH = 0.004
# The open fingers' footprint is widened by this on every side, m (one heightmap cell: the
# grasp point and the pieces' edges are both known to a cell). Under it, a single cell of a
# piece is a finger on the piece: in the Sec. VI-D run two cells of a neighbour's edge there
# were a collision.
FINGER_LANDING_MARGIN = 0.002
# How many of the best allowed grasps BestGraspLandingOnFloor tries, best first, for one whose
# fingers land on free floor at the grasp's own opening (a search, not a mask: each grasp has
# an opening of its own).
LANDING_CANDIDATES = 4096
# A finger passes over a piece's cell when the cell stands at least this far below the
# fingertips' height at the bottom of the descent, m (the depth image's heights are good to
# about a millimetre, the arm's descent to a few).
FINGER_PASS_CLEARANCE = 0.003


def _CellCenters(heightmap: Heightmap) -> tuple[np.ndarray, np.ndarray]:
    """World x (1 x S) of the columns and y (S x 1) of the rows."""
    cells = np.arange(heightmap.size)
    x = heightmap.PixelsToWorld(np.zeros_like(cells), cells)[:, 0]
    y = heightmap.PixelsToWorld(cells, np.zeros_like(cells))[:, 1]
    return x[None, :], y[:, None]


def WallClearMask(heightmap: Heightmap, angles: np.ndarray, workspace: WorkspaceBounds,
                  opening: float) -> np.ndarray:
    """(R, S, S) bool: the fingers, open by ``opening`` across angles[k], clear the walls."""
    x, y = _CellCenters(heightmap)
    cells = np.stack(np.broadcast_arrays(x, y), axis=-1)
    return np.stack([FingersClearWalls(cells, float(theta), opening, workspace)
                     for theta in angles])


def FittedWallClearMask(heightmap: Heightmap, angles: np.ndarray, workspace: WorkspaceBounds,
                        opening: float, clearance: float, candidates: np.ndarray) -> np.ndarray:
    """(R, S, S) bool: of the ``candidates`` (R, S, S), the grasps whose fingers clear the walls
    open by the grasp's own FittedOpening (``opening`` and ``clearance`` as there), not by
    ``opening``; False elsewhere. A piece near a wall can be reached by fingers opened only as
    wide as it needs where the pre-grasp opening would land a finger on the wall. Each
    candidate is checked on its own, so pass only those that WallClearMask at ``opening``
    refuses and the other masks allow."""
    clear = np.zeros(candidates.shape, bool)
    narrowest = 2.0 * (heightmap.pixel_size / 2 + clearance)  # FittedOpening's least.
    x, y = _CellCenters(heightmap)
    for rotation, theta in enumerate(angles):
        cells = np.argwhere(candidates[rotation]
                            & WallClearMask(heightmap, theta[None], workspace, narrowest)[0])
        if len(cells) == 0:
            continue
        fitter = OpeningFitter(heightmap, float(theta), opening, clearance)
        fitted = np.array([fitter(row, column) for row, column in cells])
        clear[rotation, cells[:, 0], cells[:, 1]] = FingersClearWalls(
            np.stack([x[0, cells[:, 1]], y[cells[:, 0], 0]], axis=-1), float(theta), fitted,
            workspace)
    return clear


def ExclusionMask(heightmap: Heightmap, angles: np.ndarray,
                  grasps: tuple[tuple[float, float, float], ...], radius: float,
                  angle: float) -> np.ndarray:
    """(R, S, S) bool: False near each of ``grasps`` ((x, y, theta) in the world)."""
    allowed = np.ones((len(angles), heightmap.size, heightmap.size), bool)
    x, y = _CellCenters(heightmap)
    for grasp_x, grasp_y, grasp_theta in grasps:
        near = (x - grasp_x) ** 2 + (y - grasp_y) ** 2 <= radius ** 2
        difference = np.abs((np.asarray(angles) - grasp_theta + np.pi / 2) % np.pi - np.pi / 2)
        for rotation in np.flatnonzero(difference <= angle):
            allowed[rotation] &= ~near
    return allowed


def _KernelAxes(theta: float, reach: float, half_width: float,
                pixel_size: float) -> tuple[np.ndarray, np.ndarray]:
    """(K, K) distances of a square kernel's cells from its middle, along the closing axis
    at ``theta`` and across it; the kernel reaches a rectangle ``reach`` along by
    ``half_width`` across, at any angle."""
    half = int(np.ceil(np.hypot(reach, half_width) / pixel_size))
    offsets = np.arange(-half, half + 1) * pixel_size
    dx, dy = offsets[None, :], offsets[:, None]  # Columns along x, rows along y.
    return (np.abs(dx * np.cos(theta) + dy * np.sin(theta)),
            np.abs(-dx * np.sin(theta) + dy * np.cos(theta)))


def ClosingRegionKernel(theta: float, opening: float, pixel_size: float,
                        half_width: float = PAD_HALF_LENGTH) -> np.ndarray:
    """(K, K) float32, 1 on the cells between pads open by ``opening`` across ``theta``,
    within ``half_width`` of the closing axis (the pads' half length: the whole region)."""
    along, across = _KernelAxes(theta, opening / 2, PAD_HALF_LENGTH, pixel_size)
    return ((along <= opening / 2) & (across <= half_width)).astype(np.float32)


def FingerFootprintKernel(theta: float, opening: float, pixel_size: float) -> np.ndarray:
    """(K, K) float32, 1 on the cells under the two fingers open by ``opening`` across
    ``theta``: from each gripping face FINGER_OUTER_BEYOND_PAD outwards, a pad's length
    across, widened by FINGER_LANDING_MARGIN outwards and across."""
    reach = opening / 2 + FINGER_OUTER_BEYOND_PAD + FINGER_LANDING_MARGIN
    half_width = PAD_HALF_LENGTH + FINGER_LANDING_MARGIN
    along, across = _KernelAxes(theta, reach, half_width, pixel_size)
    return ((along > opening / 2) & (along <= reach)
            & (across <= half_width)).astype(np.float32)


def FingerLandingMask(heightmap: Heightmap, angles: np.ndarray, opening: float) -> np.ndarray:
    """(R, S, S) bool: the fingers, open by ``opening`` across angles[k], land where no cell
    of any detection lies under them (FingerFootprintKernel)."""
    occupied = (heightmap.instances >= 0).astype(np.float32)
    return np.stack([
        cv2.filter2D(occupied, -1, FingerFootprintKernel(float(theta), opening,
                                                         heightmap.pixel_size),
                     borderType=cv2.BORDER_CONSTANT) < 0.5
        for theta in angles])


@dataclasses.dataclass(frozen=True)
class ClosedOver:
    """What pads open by one opening close over, at each rotation and cell, (R, S, S) each."""

    # How many detections have at least OVERLAP_CELLS cells in the region the pads close over.
    counts: np.ndarray
    # Whether one of those reaches the closing axis (a cell within CENTRAL_HALF_WIDTH of it).
    central: np.ndarray
    # The silhouette chord of those pieces along the axis, m: their cells in the central strip
    # over the strip's cells per metre of its length.
    chord: np.ndarray
    # Whether one of those has a cell in the central strip within the centre reach of the
    # grasp's middle along the axis; None where no reach was asked for.
    centred: np.ndarray | None
    # Whether one of those has its silhouette's centroid within the balance reach of the
    # closing axis, across it; None where no reach was asked for.
    balanced: np.ndarray | None

    @property
    def single_piece(self) -> np.ndarray:
        """Exactly one counted detection, and it reaches the closing axis (SinglePieceMask)."""
        return (self.counts == 1) & self.central


def PiecesClosedOver(heightmap: Heightmap, angles: np.ndarray, opening: float,
                     centre_reach: float | None = None,
                     balance_reach: float | None = None) -> ClosedOver:
    """What pads open by ``opening`` across angles[k] close over at each cell (ClosedOver),
    with ``centred`` filled in when ``centre_reach`` is given and ``balanced`` when
    ``balance_reach`` is. One pass over the detections serves every mask below that counts
    pieces between the pads."""
    size = heightmap.size
    kernels = [ClosingRegionKernel(float(theta), opening, heightmap.pixel_size)
               for theta in angles]
    central_kernels = [ClosingRegionKernel(float(theta), opening, heightmap.pixel_size,
                                           CENTRAL_HALF_WIDTH) for theta in angles]
    half = kernels[0].shape[0] // 2
    counts = np.zeros((len(angles), size, size), np.int32)
    central = np.zeros((len(angles), size, size), bool)
    chord = np.zeros((len(angles), size, size), np.float32)
    centred = None
    if centre_reach is not None:
        centred = np.zeros((len(angles), size, size), bool)
        centre_kernels = [ClosingRegionKernel(float(theta), min(2.0 * centre_reach, opening),
                                              heightmap.pixel_size, CENTRAL_HALF_WIDTH)
                          for theta in angles]
    balanced = None
    if balance_reach is not None:
        balanced = np.zeros((len(angles), size, size), bool)
    for index in np.unique(heightmap.instances):
        if index < 0:
            continue
        rows, columns = np.nonzero(heightmap.instances == index)
        # Only cells within a kernel's reach of the piece can see it.
        r0, r1 = max(rows.min() - half, 0), min(rows.max() + half + 1, size)
        c0, c1 = max(columns.min() - half, 0), min(columns.max() + half + 1, size)
        piece = (heightmap.instances[r0:r1, c0:c1] == index).astype(np.float32)
        if balanced is not None:
            # The piece's centroid less each grasp cell of the window, in cells.
            to_row = rows.mean() - np.arange(r0, r1)[:, None]
            to_column = columns.mean() - np.arange(c0, c1)[None, :]
        for rotation, (kernel, central_kernel) in enumerate(zip(kernels, central_kernels,
                                                                strict=True)):
            cells = cv2.filter2D(piece, -1, kernel, borderType=cv2.BORDER_CONSTANT)
            counted = cells >= OVERLAP_CELLS - 0.5
            counts[rotation, r0:r1, c0:c1] += counted
            # Only a counted piece's cells on the axis count: a neighbour's stray cell there
            # does not put the counted piece between the pads' middles.
            cells = cv2.filter2D(piece, -1, central_kernel, borderType=cv2.BORDER_CONSTANT)
            central[rotation, r0:r1, c0:c1] |= counted & (cells >= 0.5)
            chord[rotation, r0:r1, c0:c1] += np.where(
                counted, cells * opening / float(central_kernel.sum()), 0.0)
            if centred is not None:
                near = cv2.filter2D(piece, -1, centre_kernels[rotation],
                                    borderType=cv2.BORDER_CONSTANT)
                centred[rotation, r0:r1, c0:c1] |= counted & (near >= 0.5)
            if balanced is not None:
                # The centroid's distance from the closing axis, across it (as _KernelAxes
                # measures across).
                theta = float(angles[rotation])
                across = np.abs(-to_column * np.sin(theta) + to_row * np.cos(theta))
                balanced[rotation, r0:r1, c0:c1] |= counted & (
                    across * heightmap.pixel_size <= balance_reach)
    return ClosedOver(counts=counts, central=central, chord=chord, centred=centred,
                      balanced=balanced)


def SinglePieceMask(heightmap: Heightmap, angles: np.ndarray, opening: float) -> np.ndarray:
    """(R, S, S) bool: the pads, open by ``opening`` across angles[k], close over exactly one
    detection (counting those with at least OVERLAP_CELLS cells in the region), and that one
    reaches the closing axis (a cell within CENTRAL_HALF_WIDTH of it), where the
    pads' middles meet. A piece that only reaches into the region's side is caught by the
    pads' ends and squeezed out of them."""
    return PiecesClosedOver(heightmap, angles, opening).single_piece


def SureClassMask(heightmap: Heightmap, angles: np.ndarray, opening: float,
                  scores: Sequence[float], minimum_score: float) -> np.ndarray:
    """(R, S, S) bool: the pads, open by ``opening`` across angles[k], close over no detection
    (counted as SinglePieceMask counts them) whose score, ``scores[index]`` by the heightmap's
    instance index, is under ``minimum_score``. The detector's score is its confidence in the
    class it names, so the pieces it is unsure of, and the masks it merged over two pieces,
    are left for a later look (score probe: README, Sec. VI-D)."""
    unsure = [index for index, score in enumerate(scores) if score < minimum_score]
    return _ClosesOverNoneOf(heightmap, angles, opening, unsure)


def ApartFromOtherClassMask(heightmap: Heightmap, angles: np.ndarray, opening: float,
                            clearance: float) -> np.ndarray:
    """(R, S, S) bool: the pads, open by ``opening`` across angles[k], close over no detection
    (counted as SinglePieceMask counts them) that lies within ``clearance`` of a detection of
    another class (InstancesNearOtherClass). The single-piece rule keeps other pieces out of
    the region between the pads, but a neighbour touching the piece beside the pads, or
    partly under it, goes up with it; a neighbour of the same class goes to the same bin, one
    of the other class into the wrong one (the mixed multi-picks of the Sec. VI-D runs)."""
    return _ClosesOverNoneOf(heightmap, angles, opening,
                             InstancesNearOtherClass(heightmap, clearance))


def InstancesNearOtherClass(heightmap: Heightmap, clearance: float) -> list[int]:
    """The heightmap instances (detection indices) whose gap to a detection of another class
    (GapsToOtherClass) is at most ``clearance``, m, in increasing order."""
    return sorted(index for index, gap in GapsToOtherClass(heightmap).items()
                  if gap <= clearance + 1e-9)


def GapsToOtherClass(heightmap: Heightmap) -> dict[int, float]:
    """Each heightmap instance's gap to the nearest cell of a detection of another class, m:
    the distance between the centres of its cell and that cell nearest each other, less one
    cell (0 for cells side by side). An instance's class is the class channel holding most of
    its cells; an instance with no other class in view is left out."""
    cells = {int(index): heightmap.instances == index
             for index in np.unique(heightmap.instances) if index >= 0}
    class_of = {index: int(np.argmax(heightmap.class_masks[:, mask].sum(axis=1)))
                for index, mask in cells.items()}
    gaps = {}
    for channel in set(class_of.values()):
        others = np.zeros(heightmap.instances.shape, bool)
        for index, mask in cells.items():
            if class_of[index] != channel:
                others |= mask
        if not others.any():
            continue
        # Each cell's distance in cells to the nearest cell of another class.
        distance = cv2.distanceTransform((~others).astype(np.uint8), cv2.DIST_L2,
                                         cv2.DIST_MASK_PRECISE)
        for index, mask in cells.items():
            if class_of[index] == channel:
                nearest = float(distance[mask].min())
                gaps[index] = max(nearest - 1.0, 0.0) * heightmap.pixel_size
    return gaps


def _ClosesOverNoneOf(heightmap: Heightmap, angles: np.ndarray, opening: float,
                      indices: Sequence[int]) -> np.ndarray:
    """(R, S, S) bool: the pads, open by ``opening`` across angles[k], close over none of the
    detections ``indices`` (counted as SinglePieceMask counts them)."""
    if not len(indices):
        return np.ones((len(angles), heightmap.size, heightmap.size), bool)
    instances = np.where(np.isin(heightmap.instances, indices), heightmap.instances, -1)
    only = dataclasses.replace(heightmap, instances=instances.astype(np.int32))
    return PiecesClosedOver(only, angles, opening).counts == 0


def WideGripMask(heightmap: Heightmap, angles: np.ndarray, opening: float,
                 minimum_chord: float) -> np.ndarray:
    """(R, S, S) bool: the pieces the pads close over (as SinglePieceMask counts them) are at
    least ``minimum_chord`` across along the closing axis, on average over the central strip
    (a top-down silhouette's width where the pads' middles meet). The pads hold a piece with
    a force that grows with the opening they close at (Modelling notes, 2F-85), so a thin
    pinch across a wire or an edge holds weakly."""
    return PiecesClosedOver(heightmap, angles, opening).chord >= minimum_chord


def CentredGripMask(heightmap: Heightmap, angles: np.ndarray, opening: float,
                    reach: float) -> np.ndarray:
    """(R, S, S) bool: a piece the pads close over (as SinglePieceMask counts them) lies on the
    closing axis within ``reach`` of the grasp's middle. The single-piece rule lets the piece
    lie anywhere along the axis between the open pads, up to half the opening from the
    middle; there one pad meets it long before the other and pushes it along the floor, and
    a bent piece turns out from between them."""
    return PiecesClosedOver(heightmap, angles, opening, reach).centred


def BalancedGripMask(heightmap: Heightmap, angles: np.ndarray, opening: float,
                     reach: float) -> np.ndarray:
    """(R, S, S) bool: a piece the pads close over (as SinglePieceMask counts them) has the
    centroid of its top-down silhouette within ``reach`` of the closing axis, across it. The
    pads hold a piece about the line between them; one whose centre of mass lies off that
    line is turned about it by its weight and by the carry's acceleration, held only by the
    pads' friction against turning, and turned far enough it slides out sideways. (A drop in
    transit traced on a Sec. VI-D pile, 2026-12-24: the centre of mass 14 mm off the axis
    when the pads began to close, pushed out to 19 mm by the time they held it.)"""
    return PiecesClosedOver(heightmap, angles, opening, balance_reach=reach).balanced


def InnerGripMask(heightmap: Heightmap, angles: np.ndarray, margin: float) -> np.ndarray:
    """(R, S, S) bool, the same at every rotation: the cell's centre lies at least ``margin``
    inside a detection's top-down silhouette (its distance to the nearest cell of no or
    another detection, less half a cell)."""
    inner = np.zeros((heightmap.size, heightmap.size), bool)
    for index in np.unique(heightmap.instances):
        if index < 0:
            continue
        rows, columns = np.nonzero(heightmap.instances == index)
        r0, r1, c0, c1 = rows.min(), rows.max() + 1, columns.min(), columns.max() + 1
        # The piece's box, padded by a ring of cells that are not the piece: the nearest such
        # cell is never beyond the ring, and a piece at the map's edge ends there.
        piece = np.pad(heightmap.instances[r0:r1, c0:c1] == index, 1).astype(np.uint8)
        cells = cv2.distanceTransform(piece, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1]
        inner[r0:r1, c0:c1] |= (cells - 0.5) * heightmap.pixel_size >= margin
    return np.broadcast_to(inner, (len(angles), *inner.shape))


def _KernelAt(heightmap: Heightmap, kernel: np.ndarray, row: int,
              column: int) -> tuple[tuple[int, int, int, int], np.ndarray]:
    """The heightmap window (r0, r1, c0, c1) that a square kernel (of any values) centred on
    cell (row, column) covers, clipped to the map, and the kernel's part within it."""
    half = kernel.shape[0] // 2
    size = heightmap.size
    r0, r1 = max(row - half, 0), min(row + half + 1, size)
    c0, c1 = max(column - half, 0), min(column + half + 1, size)
    return (r0, r1, c0, c1), kernel[r0 - row + half:r1 - row + half,
                                    c0 - column + half:c1 - column + half]


def _ClosingRegionAt(heightmap: Heightmap, theta: float, row: int, column: int,
                     opening: float) -> tuple[tuple[int, int, int, int], np.ndarray]:
    """The heightmap window around cell (row, column) that pads open by ``opening`` across
    ``theta`` reach, and the bool region they close over within it (ClosingRegionKernel)."""
    return _KernelAt(heightmap, ClosingRegionKernel(theta, opening, heightmap.pixel_size) > 0,
                     row, column)


class OpeningFitter:
    """FittedOpening for many cells at one angle: the closing region's kernel and its cells'
    distances along the closing axis are computed once."""

    def __init__(self, heightmap: Heightmap, theta: float, opening: float, clearance: float):
        self._heightmap, self._opening, self._clearance = heightmap, opening, clearance
        self._kernel = ClosingRegionKernel(theta, opening, heightmap.pixel_size) > 0
        half = self._kernel.shape[0] // 2
        offsets = (np.arange(self._kernel.shape[0]) - half) * heightmap.pixel_size
        # The same arithmetic as cell by cell: dx cos + dy sin, columns along x.
        self._along = np.abs(offsets[None, :] * np.cos(theta) + offsets[:, None] * np.sin(theta))

    def __call__(self, row: int, column: int) -> float:
        heightmap = self._heightmap
        (r0, r1, c0, c1), region = _KernelAt(heightmap, self._kernel, row, column)
        _, along = _KernelAt(heightmap, self._along, row, column)
        cells = region & (heightmap.instances[r0:r1, c0:c1] >= 0)
        if not cells.any():
            return self._opening
        reach = float(np.max(along[cells]))
        return min(self._opening, 2.0 * (reach + heightmap.pixel_size / 2 + self._clearance))


def FittedOpening(heightmap: Heightmap, theta: float, row: int, column: int, opening: float,
                  clearance: float) -> float:
    """The pads' opening for a grasp at cell (row, column) across ``theta``: wide enough to
    pass ``clearance`` beyond each end of the detections' cells between pads open by
    ``opening`` (the region SinglePieceMask checks holds one piece), at most ``opening``.

    Narrower fingers land nearer the piece, inside that region, instead of at its ends, where
    a neighbour may lie (the Sec. VI-D collisions: a finger on a piece of the pile).
    """
    return OpeningFitter(heightmap, theta, opening, clearance)(row, column)


def FingersLandOnFloor(heightmap: Heightmap, theta: float, row: int, column: int,
                       opening: float, fingertip_height: float = 0.0) -> bool:
    """Whether the fingers of a grasp at cell (row, column) across ``theta``, open by
    ``opening``, land where no cell of any detection lies under them (FingerFootprintKernel):
    FingerLandingMask at one grasp, at an opening of its own. With the fingertips stopping
    ``fingertip_height`` above the floor (a grasp closed above it), a cell that stands
    FINGER_PASS_CLEARANCE or more below them is passed over, not landed on."""
    (r0, r1, c0, c1), footprint = _KernelAt(
        heightmap, FingerFootprintKernel(theta, opening, heightmap.pixel_size) > 0, row, column)
    under = footprint & (heightmap.instances[r0:r1, c0:c1] >= 0)
    if fingertip_height > 0.0:
        under &= heightmap.heights[r0:r1, c0:c1] > fingertip_height - FINGER_PASS_CLEARANCE
    return not under.any()


def BestGraspLandingOnFloor(prediction: GraspPrediction, allowed: np.ndarray,
                            heightmap: Heightmap, config: GraspNetworkConfig,
                            opening_at: Callable[[float, int, int], float],
                            fingertip_at: Callable[[float, int, int], float] | None = None,
                            candidates: int = LANDING_CANDIDATES) -> GraspPrediction | None:
    """The prediction's best allowed grasp whose fingers, open by ``opening_at(theta, row,
    column)`` (the opening the grasp will descend with) and stopping ``fingertip_at(theta,
    row, column)`` above the floor (default: at it), land on free floor or pass over what
    lies there (FingersLandOnFloor), searched over the ``candidates`` best allowed grasps;
    with none of them, the best allowed grasp (BestAllowedGrasp): a preference, not a
    mask."""
    scores = np.where(allowed, prediction.scores, -np.inf).ravel()
    count = min(candidates, int(np.count_nonzero(allowed)))
    if count == 0:
        return None
    best = np.argpartition(-scores, count - 1)[:count]
    best = best[np.lexsort((best, -scores[best]))]  # By score, ties as np.argmax takes them.
    angles = RotationAngles(config)
    for index in best:
        rotation, row, column = np.unravel_index(int(index), allowed.shape)
        theta = float(angles[rotation])
        row, column = int(row), int(column)
        opening = opening_at(theta, row, column)
        # Fingers clear of every piece clear them at any height: the fingertips' height
        # (a search of its own) is needed only where a finger is over a piece.
        if FingersLandOnFloor(heightmap, theta, row, column, opening) or (
                fingertip_at is not None and FingersLandOnFloor(
                    heightmap, theta, row, column, opening, fingertip_at(theta, row, column))):
            only = np.zeros_like(allowed)
            only[rotation, row, column] = True
            return BestAllowedGrasp(prediction, only, heightmap, config)
    return BestAllowedGrasp(prediction, allowed, heightmap, config)


def ClassClosedOver(heightmap: Heightmap, theta: float, row: int, column: int,
                    opening: float) -> str | None:
    """The class with the most cells in the region that pads open by ``opening`` across
    ``theta`` close over at cell (row, column); None if no detection shows there.

    The cell itself may be empty floor (the network can aim beside a piece); the pads still
    close over the piece beside it, and that piece's class names the bin.
    """
    (r0, r1, c0, c1), region = _ClosingRegionAt(heightmap, theta, row, column, opening)
    counts = heightmap.class_masks[:, r0:r1, c0:c1][:, region].sum(axis=1)
    if not counts.any():
        return None
    return heightmap.classes[int(np.argmax(counts))]


def InstanceClosedOver(heightmap: Heightmap, theta: float, row: int, column: int,
                       opening: float) -> int | None:
    """The heightmap instance (detection index) with the most cells in the region that pads
    open by ``opening`` across ``theta`` close over at cell (row, column); None if none shows
    there."""
    (r0, r1, c0, c1), region = _ClosingRegionAt(heightmap, theta, row, column, opening)
    inside = heightmap.instances[r0:r1, c0:c1][region]
    inside = inside[inside >= 0]
    if inside.size == 0:
        return None
    return int(np.bincount(inside).argmax())


def TopClosedOver(heightmap: Heightmap, theta: float, row: int, column: int, opening: float,
                  instance: int) -> float | None:
    """The height above the floor of the highest cell of detection ``instance`` in the
    region that pads open by ``opening`` across ``theta`` close over at cell (row, column),
    m: the top of that piece between the pads, as the camera sees it; None if none of its
    cells shows there."""
    (r0, r1, c0, c1), region = _ClosingRegionAt(heightmap, theta, row, column, opening)
    cells = region & (heightmap.instances[r0:r1, c0:c1] == instance)
    if not cells.any():
        return None
    return float(heightmap.heights[r0:r1, c0:c1][cells].max())


def BestAllowedGrasp(prediction: GraspPrediction, allowed: np.ndarray,
                     heightmap: Heightmap, config: GraspNetworkConfig) -> GraspPrediction | None:
    """The prediction's best grasp among the allowed ones (its scores kept whole), or None.

    The prediction itself when its own (rotation, cell) is allowed.
    """
    if allowed[prediction.rotation_index, prediction.row, prediction.column]:
        return prediction
    if not allowed.any():
        return None
    best = PredictionFromScores(np.where(allowed, prediction.scores, -np.inf), heightmap, config)
    return dataclasses.replace(best, scores=prediction.scores)
