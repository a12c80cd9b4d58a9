"""The look at the tray from above the bin: which class a grasp lifted, and where it goes."""

import numpy as np
import pytest
from pydrake.math import RigidTransform

from diagrams.station import CameraIntrinsics, StationLayoutFromScenario
from perception.camera_geometry import CameraModel
from perception.detections import BoundingBox, Detection
from planning.bin_check import (
    BACK_TO_TRAY,
    CheckBin,
    FloorDepth,
    HeightAboveFloor,
    TrayPixels,
    TrayView,
    ViewTray,
)
from planning.motion import TopDownGripperPose
from planning.policies.base import WorkspaceBounds
from planning.primitives import PlanRedirect, PlanReturnToTray, PrimitiveGeometry
from scrapsort.scenario import BinCheckConfig, LoadScenario, MotionConfig

CLASSES = ("Cu", "CuAl")


def _Detection(piece_class: str, rows: slice, columns: slice) -> Detection:
    mask = np.zeros((40, 40), bool)
    mask[rows, columns] = True
    return Detection(mask=mask, piece_class=piece_class, score=1.0, box=BoundingBox(mask))


def test_a_class_area_is_the_union_of_its_masks():
    # Two overlapping Cu masks (100 and 100 px, 50 shared) and one CuAl mask (60 px).
    view = ViewTray([_Detection("Cu", slice(0, 10), slice(0, 10)),
                     _Detection("Cu", slice(5, 15), slice(0, 10)),
                     _Detection("CuAl", slice(20, 26), slice(0, 10))])
    assert view.class_areas == {"Cu": 150, "CuAl": 60}
    assert view.median_area == 100.0
    assert ViewTray([]) == TrayView(class_areas={}, median_area=0.0)


def test_only_the_pixels_over_the_tray_count():
    # Rows 30-39 of the image are beside the tray: a Cu piece lying there (100 px) and the
    # part of a CuAl piece reaching over the tray's wall (20 of its 60 px).
    tray = np.zeros((40, 40), bool)
    tray[:30] = True
    beside = _Detection("Cu", slice(30, 40), slice(0, 10))
    view = ViewTray([_Detection("Cu", slice(0, 10), slice(0, 10)), beside,
                     _Detection("CuAl", slice(26, 32), slice(0, 10))], tray)
    assert view.class_areas == {"Cu": 100, "CuAl": 40}
    assert view.median_area == 70.0  # Of the two detections over the tray.
    # The seed 6 episode of 2026-12-21: a CuAl piece lifted as aimed, and a Cu piece beside
    # the tray hidden by the arm over the bin. Counted, it looked like a mixed multi-pick.
    inside = _Detection("CuAl", slice(0, 10), slice(10, 20))
    config = BinCheckConfig(return_mixed=True)

    def Bin(pixels):
        return CheckBin("CuAl", CLASSES, ViewTray([beside, inside], pixels),
                        ViewTray([], pixels), config).bin

    assert Bin(None) == BACK_TO_TRAY
    assert Bin(tray) == "CuAl"


def _DefaultCameraAndTray() -> tuple[CameraModel, WorkspaceBounds]:
    """The default scenario's overhead camera and the tray's inner square."""
    scenario = LoadScenario(name_or_file="default")
    layout = StationLayoutFromScenario(scenario)
    camera = CameraModel(intrinsics=CameraIntrinsics(scenario), X_WC=layout.X_WCamera)
    return camera, WorkspaceBounds(center=tuple(scenario.tray.center),
                                   half_width=scenario.tray.inner_width / 2,
                                   floor_height=layout.tray_floor_height)


def test_the_tray_pixels_are_the_tray_floor_seen_by_the_camera():
    camera, workspace = _DefaultCameraAndTray()
    pixels = TrayPixels(camera, workspace)
    assert pixels.shape == (camera.intrinsics.height(), camera.intrinsics.width())

    def Seen(x, y):
        u, v = np.round(camera.WorldToPixels(np.array([[x, y, workspace.floor_height]]))[0])
        return bool(pixels[int(v), int(u)])

    x0, y0 = workspace.center
    inner = workspace.half_width
    assert Seen(x0, y0)
    for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        assert Seen(x0 + dx * (inner - 0.005), y0 + dy * (inner - 0.005))
        assert not Seen(x0 + dx * (inner + 0.005), y0 + dy * (inner + 0.005))
    # About the tray's inner square in pixels, at 1.2 mm a pixel.
    pixel = camera.MetersPerPixelAt(camera.X_WC.translation()[2] - workspace.floor_height)
    assert pixels.sum() == pytest.approx((2 * inner / pixel) ** 2, rel=0.02)


BEFORE = TrayView(class_areas={"Cu": 1000, "CuAl": 800}, median_area=400.0)


@pytest.mark.parametrize("after, lifted, bin_", [
    # The aimed-at Cu lost nothing, CuAl lost a piece: the neighbour was lifted.
    ({"Cu": 1000, "CuAl": 400}, ("CuAl",), "CuAl"),
    # Cu lost a piece: as planned.
    ({"Cu": 600, "CuAl": 800}, ("Cu",), "Cu"),
    # Nothing went (a miss or a drop back into the tray): as planned.
    ({"Cu": 1000, "CuAl": 800}, (), "Cu"),
    # Both lost a piece (a mixed multi-pick): the target is kept (without return_mixed).
    ({"Cu": 600, "CuAl": 400}, ("Cu", "CuAl"), "Cu"),
    # CuAl lost a piece but Cu lost more than the kept fraction (0.2 x 400 px): not sure
    # enough, the target is kept.
    ({"Cu": 900, "CuAl": 400}, ("CuAl",), "Cu"),
    # Cu grew (the lifted CuAl piece had covered part of one) and CuAl lost a piece.
    ({"Cu": 1100, "CuAl": 350}, ("CuAl",), "CuAl"),
    # The last CuAl piece went, so CuAl has no mask left at all.
    ({"Cu": 1000}, ("CuAl",), "CuAl"),
])
def test_the_bin_is_the_one_class_that_lost_a_piece_when_the_target_lost_none(after, lifted,
                                                                             bin_):
    check = CheckBin("Cu", CLASSES, BEFORE, TrayView(after, 400.0),
                     BinCheckConfig(return_mixed=False))
    assert check.lifted_classes == lifted
    assert check.bin == bin_
    assert check.area_lost == {c: BEFORE.class_areas[c] - after.get(c, 0) for c in CLASSES}
    assert check.median_area == BEFORE.median_area


def _Heights(*pieces) -> np.ndarray:
    """The height above the floor of a 40 x 40 image, m: each piece given as (rows,
    columns, height) stands that high there (later ones on top)."""
    height = np.zeros((40, 40), np.float32)
    for rows, columns, piece_height in pieces:
        height[rows, columns] = piece_height
    return height


# A detected Cu piece (100 px), touching it a piece the detector missed (80 px), and apart
# a detected CuAl piece (100 px); all 10 mm high.
CU = (slice(0, 10), slice(0, 10), 0.01)
MISSED = (slice(0, 10), slice(10, 18), 0.01)
CUAL = (slice(20, 30), slice(20, 30), 0.01)


def test_a_piece_no_mask_covered_going_with_the_grasp_sends_the_pieces_back():
    cu, cual = _Detection("Cu", *CU[:2]), _Detection("CuAl", *CUAL[:2])
    before = ViewTray([cu, cual], height=_Heights(CU, MISSED, CUAL))
    config = BinCheckConfig(mask_margin=0)
    # Both went: 180 px of floor cleared, 100 of them in Cu's mask. The missed piece's 80 px
    # are at least half the median detection (100 px): back over the tray.
    both = CheckBin("Cu", CLASSES, before, ViewTray([cual], height=_Heights(CUAL)), config)
    assert both.area_lost == {"Cu": 100, "CuAl": 0} and both.unseen_area_lost == 80
    assert both.bin == BACK_TO_TRAY
    # The Cu piece alone went: nothing lost outside the masks, the target's bin.
    after = _Heights(MISSED, CUAL)
    alone = CheckBin("Cu", CLASSES, before, ViewTray([cual], height=after), config)
    assert alone.unseen_area_lost == 0 and alone.bin == "Cu"
    # The second look finds the missed piece and calls it Cu. The class areas then say Cu
    # lost only 20 px, but pixel by pixel the lifted piece's 100 px still count.
    found = _Detection("Cu", *MISSED[:2])
    again = CheckBin("Cu", CLASSES, before, ViewTray([cual, found], height=after), config)
    assert again.area_lost == alone.area_lost and again.bin == "Cu"
    # Switched off, or without a depth image, the target's bin as before.
    off = BinCheckConfig(mask_margin=0, return_unseen=False)
    assert CheckBin("Cu", CLASSES, before, ViewTray([cual], height=_Heights(CUAL)),
                    off).bin == "Cu"
    blind = CheckBin("Cu", CLASSES, ViewTray([cu, cual]), ViewTray([cual]), config)
    assert blind.unseen_area_lost is None and blind.bin == "Cu"
    assert blind.area_lost == {"Cu": 100, "CuAl": 0}  # The class areas' differences.


def test_pixel_by_pixel_a_mask_edge_a_sliding_piece_and_a_heap_count_as_they_should():
    cu, cual = _Detection("Cu", *CU[:2]), _Detection("CuAl", *CUAL[:2])
    # A mask a pixel short of its piece's edge: the margin (2 px, the default) covers it.
    piece = (slice(0, 11), slice(0, 11), 0.01)
    before = ViewTray([cu, cual], height=_Heights(piece, CUAL))
    lifted = CheckBin("Cu", CLASSES, before, ViewTray([cual], height=_Heights(CUAL)),
                      BinCheckConfig())
    assert lifted.area_lost == {"Cu": 121, "CuAl": 0} and lifted.unseen_area_lost == 0
    # The missed piece slid 3 px when the Cu piece went: what it left and what it covered
    # cancel, and nothing was lost where no mask was.
    before = ViewTray([cu, cual], height=_Heights(CU, (slice(0, 10), slice(14, 22), 0.01),
                                                  CUAL))
    slid = _Heights((slice(0, 10), slice(17, 25), 0.01), CUAL)
    check = CheckBin("Cu", CLASSES, before, ViewTray([cual], height=slid), BinCheckConfig())
    assert check.unseen_area_lost == 0 and check.bin == "Cu"
    # A CuAl piece lying half on the Cu one (5 mm more where they overlap), lifted: where it
    # lay on Cu the surface fell to the Cu piece's top, and its whole mask counts as lost.
    on_top = (slice(5, 15), slice(0, 10), 0.015)
    top = _Detection("CuAl", *on_top[:2])
    cu_seen = _Detection("Cu", slice(0, 5), slice(0, 10))
    before = ViewTray([cu_seen, top], height=_Heights(CU, on_top))
    check = CheckBin("Cu", CLASSES, before, ViewTray([cu], height=_Heights(CU)),
                     BinCheckConfig(mask_margin=0))
    assert check.area_lost == {"Cu": 0, "CuAl": 100} and check.bin == "CuAl"
    # The heights from a depth image: 1 mm above a floor 1 m away, and pixels with no return
    # read as the floor.
    floor = np.ones((40, 40))
    depth = floor.copy()
    depth[0, 0], depth[0, 1], depth[0, 2] = 0.999, np.inf, 0.0
    height = HeightAboveFloor(depth, floor)
    assert height[0, 0] == pytest.approx(0.001) and not height[0, 1:].any()


def test_a_neighbour_pushed_out_of_its_mask_is_no_mixed_multi_pick():
    cu, cual = _Detection("Cu", *CU[:2]), _Detection("CuAl", *CUAL[:2])
    before = ViewTray([cu, cual], height=_Heights(CU, CUAL))
    config = BinCheckConfig(mask_margin=0)
    # Both went: each class lost its 100 px, the tray 200 (twice the median): back to the
    # tray.
    both = CheckBin("Cu", CLASSES, before, ViewTray([], height=_Heights()), config)
    assert both.total_area_lost == 200 and both.bin == BACK_TO_TRAY
    # The Cu piece went and the CuAl one was pushed 10 px, off its mask: CuAl lost its 100
    # px as well, but they turned up beside it, and the tray lost one piece in all.
    pushed = _Heights((slice(20, 30), slice(30, 40), 0.01))
    check = CheckBin("Cu", CLASSES, before, ViewTray([], height=pushed), config)
    assert check.area_lost == {"Cu": 100, "CuAl": 100} and check.unseen_area_lost == -100
    assert check.total_area_lost == 100 and check.bin == "Cu"
    # Without the floor on the total it looked mixed.
    assert CheckBin("Cu", CLASSES, before, ViewTray([], height=pushed),
                    BinCheckConfig(mask_margin=0, mixed_total_fraction=0.0)).bin == BACK_TO_TRAY


def test_the_floor_depth_is_what_the_camera_reads_on_the_bare_floor():
    camera, workspace = _DefaultCameraAndTray()
    floor_depth = FloorDepth(camera, workspace)
    assert floor_depth.shape == (camera.intrinsics.height(), camera.intrinsics.width())
    # Back through the camera, every pixel's floor depth lands on the floor's plane.
    v, u = np.mgrid[0:camera.intrinsics.height():37, 0:camera.intrinsics.width():41]
    p_W = camera.PixelsToWorld(u.ravel(), v.ravel(), floor_depth[v, u].ravel())
    assert np.allclose(p_W[:, 2], workspace.floor_height, atol=1e-9)


def test_a_redirect_goes_by_way_of_home_to_the_new_bin_with_the_pads_closed_until_it():
    motion = MotionConfig()
    X_WT_home = TopDownGripperPose(0.3, 0.0, 0.4, 0.0)
    bins = {"Cu": (0.05, 0.40, 0.008), "CuAl": (0.05, -0.40, 0.008)}
    geometry = PrimitiveGeometry(floor_height=0.01, X_WT_home=X_WT_home, bin_centers=bins,
                                 motion=motion, gripper_speed=0.1,
                                 X_WBrushHome=RigidTransform())
    X_WT_start = TopDownGripperPose(0.05, -0.40, 0.01 + motion.travel_height, 1.0)
    plan = PlanRedirect(5.0, X_WT_start, 0.0, "Cu", geometry)
    assert plan.start_time == 5.0 and list(plan.phases) == ["redirect", "carry", "lower",
                                                            "release", "return"]
    middle = plan.PoseAt(plan.phases["redirect"][1]).translation()
    np.testing.assert_allclose(middle[:2], [0.3, 0.0], atol=1e-9)  # Not over the UR5's base.
    over_bin = plan.PoseAt(plan.phases["lower"][1]).translation()
    np.testing.assert_allclose(over_bin, [0.05, 0.40, 0.008 + motion.release_height],
                               atol=1e-9)
    release_start = plan.phases["release"][0]
    assert plan.OpeningAt(release_start - 1e-3) == 0.0  # Closed on the piece all the way,
    assert plan.OpeningAt(release_start + 1e-3) == motion.pregrasp_opening  # opened there.
    assert plan.PoseAt(plan.end_time).IsNearlyEqualTo(X_WT_home, 1e-9)


@pytest.mark.parametrize("after, bin_", [
    ({"Cu": 600, "CuAl": 400}, "tray"),  # Both lost 400 px, the median's 0.75 (300) and more.
    ({"Cu": 600, "CuAl": 550}, "Cu"),  # CuAl lost 250 px: not surely a piece.
    ({"Cu": 1000, "CuAl": 400}, "CuAl"),  # A neighbour lifted alone, as before.
])
def test_with_return_mixed_a_pick_that_took_every_class_goes_back_to_the_tray(after, bin_):
    config = BinCheckConfig(return_mixed=True)
    check = CheckBin("Cu", CLASSES, BEFORE, TrayView(after, 400.0), config)
    assert check.bin == bin_
    assert BinCheckConfig().return_mixed  # The default.
    # Off, a mixed multi-pick keeps its target.
    assert CheckBin("Cu", CLASSES, BEFORE, TrayView(after, 400.0),
                    BinCheckConfig(return_mixed=False)).bin == ("CuAl" if bin_ == "CuAl"
                                                                else "Cu")


def test_a_return_to_the_tray_releases_over_the_grasp_point():
    motion = MotionConfig()
    geometry = PrimitiveGeometry(floor_height=0.01, X_WT_home=TopDownGripperPose(0.3, 0.0, 0.4,
                                                                                 0.0),
                                 bin_centers={"Cu": (0.05, 0.40, 0.008)}, motion=motion,
                                 gripper_speed=0.1, X_WBrushHome=RigidTransform())
    X_WT_start = TopDownGripperPose(0.05, 0.40, 0.01 + motion.travel_height, 1.0)
    plan = PlanReturnToTray(5.0, X_WT_start, 0.0, (0.42, -0.03), geometry)
    assert list(plan.phases) == ["carry", "lower", "release", "return"]
    np.testing.assert_allclose(plan.PoseAt(plan.phases["lower"][1]).translation(),
                               [0.42, -0.03, 0.01 + motion.return_release_height], atol=1e-9)
    assert plan.OpeningAt(plan.phases["release"][0] - 1e-3) == 0.0
    assert plan.OpeningAt(plan.phases["release"][0] + 1e-3) == motion.pregrasp_opening


class _GreyMeansCuAl:
    """A lifted look stand-in: CuAl where a silhouette covers any grey pixel of the frame,
    else Cu; it keeps the silhouettes it was shown."""

    def __init__(self):
        self.shown: list[np.ndarray] = []

    def __call__(self, rgb, depth, masks):
        self.shown += masks
        grey = (rgb == 128).all(axis=2)
        return ["CuAl" if (grey & mask).any() else "Cu" for mask in masks]


def test_the_lifted_look_names_the_bin_from_the_silhouette_that_fell():
    # A Cu piece (rows 0-9) lies on a CuAl one (rows 5-14, grey at rows 12-14); the detector
    # merged both into one CuAl mask. The grasp lifts the Cu piece: its mask's class lost a
    # piece's area, so the masks say CuAl; the look at what fell says Cu.
    cu_on_top = (slice(0, 10), slice(0, 10), 0.015)
    cual_below = (slice(5, 15), slice(0, 10), 0.01)
    merged = _Detection("CuAl", slice(0, 15), slice(0, 10))
    apart = _Detection("Cu", *CUAL[:2])
    rgb = np.full((40, 40, 3), 60, np.uint8)
    rgb[12:15, 0:10] = 128
    depth = np.ones((40, 40), np.float32)
    before = ViewTray([merged, apart], height=_Heights(cual_below, cu_on_top, CUAL), rgb=rgb,
                      depth=depth)
    after = ViewTray([_Detection("CuAl", *cual_below[:2]), apart],
                     height=_Heights(cual_below, CUAL))
    config = BinCheckConfig(mask_margin=0)
    assert CheckBin("CuAl", CLASSES, before, after, config).bin == "CuAl"
    look = _GreyMeansCuAl()
    check = CheckBin("CuAl", CLASSES, before, after, config, look)
    assert check.bin == "Cu" and check.looked_classes == ("Cu",)
    # It saw the Cu piece's silhouette where the CuAl piece's top no longer hides it: rows
    # 0-4 (floor below now), rows 5-9 (the CuAl piece's top, 5 mm lower, below now).
    assert len(look.shown) == 1 and look.shown[0].sum() == 100
    assert look.shown[0][0:10, 0:10].all()
    # Both lifted together fell as one silhouette, grey in it: CuAl. (The look does not part
    # touching pieces; the masks' mixed-pick test is all that can.)
    both_gone = ViewTray([apart], height=_Heights(CUAL))
    assert CheckBin("CuAl", CLASSES, before, both_gone, config, look).bin == "CuAl"
    # Two silhouettes of two classes (the piece apart went too, and the look calls it CuAl):
    # a mixed multi-pick, back over the tray; kept in the bin with return_mixed off.
    rgb[20:30, 20:30] = 128
    nothing_left = ViewTray([], height=_Heights(cual_below))
    mixed = CheckBin("CuAl", CLASSES, before, nothing_left, config, look)
    assert sorted(mixed.looked_classes) == ["Cu", "CuAl"] and mixed.bin == BACK_TO_TRAY
    kept = CheckBin("CuAl", CLASSES, before, nothing_left,
                    BinCheckConfig(mask_margin=0, return_mixed=False), look)
    assert kept.bin != BACK_TO_TRAY
    # The piece apart nudged 7 px aside instead: 70 px fell where it was (over half the
    # median detection, 125 px) and 70 rose beside, 3 px apart; it moved, it did not go, and
    # the lifted Cu piece alone is looked at.
    look.shown.clear()
    nudged = ViewTray([], height=_Heights(cual_below, (slice(20, 30), slice(27, 37), 0.01)))
    assert CheckBin("CuAl", CLASSES, before, nudged, config, look).looked_classes == ("Cu",)
    assert len(look.shown) == 1
    # Nothing fell (a miss): no silhouette, no look, the masks' bin.
    look.shown.clear()
    same = ViewTray([merged, apart], height=_Heights(cual_below, cu_on_top, CUAL))
    assert CheckBin("CuAl", CLASSES, before, same, config, look).bin == "CuAl"
    assert not look.shown
    # Without the frame kept before the grasp, no look either.
    plain = ViewTray([merged, apart], height=_Heights(cual_below, cu_on_top, CUAL))
    assert CheckBin("CuAl", CLASSES, plain, after, config, look).looked_classes == ()
