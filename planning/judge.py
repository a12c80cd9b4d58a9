"""Judging actions from the plant state: where each piece is, and what an action did.

Outcomes come from the simulator's ground truth (body poses and contacts), never from what the
policy believed.
"""

import dataclasses

import numpy as np
from pydrake.multibody.plant import ContactResults

from planning.actions import Outcome

TRAY = "tray"
OUT = "out"
HELD = "held"
MOVED_DISTANCE = 0.005  # A piece that moved more than this, m, was disturbed.


@dataclasses.dataclass(frozen=True)
class TrackedPiece:
    """A scrap piece as the judge knows it."""

    name: str
    piece_class: str
    body_index: int


@dataclasses.dataclass(frozen=True)
class Region:
    """An axis-aligned box region of the world, m."""

    center: tuple[float, float]
    half_width: float
    z_min: float
    z_max: float

    def Contains(self, p: np.ndarray) -> bool:
        return bool(
            abs(p[0] - self.center[0]) <= self.half_width
            and abs(p[1] - self.center[1]) <= self.half_width
            and self.z_min <= p[2] <= self.z_max
        )


@dataclasses.dataclass(frozen=True)
class WorkspaceRegions:
    tray: Region
    bins: dict[str, Region]
    held_height: float  # Above this, a piece over the tray is in the air (held), m.

    def Locate(self, p_WPiece: np.ndarray) -> str:
        """'tray', 'bin:<class>', 'held' or 'out'."""
        for piece_class, region in self.bins.items():
            if region.Contains(p_WPiece):
                return f"bin:{piece_class}"
        if p_WPiece[2] > self.held_height:
            return HELD
        if self.tray.Contains(p_WPiece):
            return TRAY
        return OUT


def PiecePositions(body_poses, pieces: list[TrackedPiece]) -> np.ndarray:
    """World positions (N x 3) of the pieces' bodies from the plant's body poses."""
    return np.array([body_poses[piece.body_index].translation() for piece in pieces])


def MaximumPieceSpeed(body_velocities, pieces: list[TrackedPiece]) -> float:
    if not pieces:
        return 0.0
    return max(
        float(np.linalg.norm(body_velocities[piece.body_index].translational()))
        for piece in pieces
    )


def _ContactForces(contact_results: ContactResults):
    """(the two geometry ids, the contact force on the first, N, in the world frame) of every
    contact: hydroelastic patches and point pairs alike."""
    for i in range(contact_results.num_hydroelastic_contacts()):
        info = contact_results.hydroelastic_contact_info(i)
        surface = info.contact_surface()
        yield (surface.id_M(), surface.id_N()), info.F_Ac_W().translational()
    for i in range(contact_results.num_point_pair_contacts()):
        info = contact_results.point_pair_contact_info(i)
        pair = info.point_pair()
        yield (pair.id_A, pair.id_B), info.contact_force()


def FingerContactForces(contact_results: ContactResults, finger_geometries,
                        geometry_bodies: dict) -> dict[int, float]:
    """The largest finger contact force on each touched body, N.

    Contacts (hydroelastic patches and point pairs alike) are matched by geometry id: a
    finger geometry (of ``finger_geometries``, a set or a mapping) against one of
    ``geometry_bodies`` (geometry id -> body index), such as the pieces' or the tray walls'.
    """
    forces: dict[int, float] = {}
    for ids, F_W in _ContactForces(contact_results):
        if any(geometry in finger_geometries for geometry in ids):
            force = float(np.linalg.norm(F_W))
            for geometry in ids:
                if geometry in geometry_bodies:
                    body = geometry_bodies[geometry]
                    forces[body] = max(forces.get(body, 0.0), force)
    return forces


def PinchedBodies(contact_results: ContactResults, finger_geometry_bodies: dict,
                  geometry_bodies: dict, closing_axis_W: np.ndarray, minimum_force: float,
                  minimum_cosine: float) -> set[int]:
    """The bodies of ``geometry_bodies`` squeezed between the fingers (SqueezedBodies) in the
    plant's contact results."""
    return SqueezedBodies(_ContactForces(contact_results), finger_geometry_bodies,
                          geometry_bodies, closing_axis_W, minimum_force, minimum_cosine)


def SqueezedBodies(contacts, finger_geometry_bodies: dict, geometry_bodies: dict,
                   closing_axis_W: np.ndarray, minimum_force: float,
                   minimum_cosine: float) -> set[int]:
    """Of ``contacts`` ((geometry id, geometry id), force on the first, world frame), the
    bodies of ``geometry_bodies`` (geometry id -> body index) squeezed between the fingers:
    one that each finger presses on with at least ``minimum_force``, N, within
    acos(``minimum_cosine``) of the pads' closing axis (``closing_axis_W``, unit), or the
    bodies of the shortest chain of them pressed together with at least ``minimum_force``
    whose ends the two fingers press on so (two pieces side by side between the pads; not a
    neighbour that a pinched piece presses on from the side). A pad resting on a piece from
    above, as when the closing pads have pushed it out from between them, presses across
    the axis; a piece lying on a pinched one presses on it with its weight, well under the
    grip. ``finger_geometry_bodies`` maps each finger geometry to its finger's body index."""
    touched_by: dict[int, set[int]] = {}
    pressed_together: dict[int, set[int]] = {}
    for ids, F_W in contacts:
        force = float(np.linalg.norm(F_W))
        if force < minimum_force:
            continue
        fingers = {finger_geometry_bodies[g] for g in ids if g in finger_geometry_bodies}
        bodies = [geometry_bodies[g] for g in ids if g in geometry_bodies]
        if not fingers and len(bodies) == 2:
            a, b = bodies
            pressed_together.setdefault(a, set()).add(b)
            pressed_together.setdefault(b, set()).add(a)
        elif fingers and abs(float(np.dot(F_W, closing_axis_W))) >= minimum_cosine * force:
            for body in bodies:
                touched_by.setdefault(body, set()).update(fingers)
    fingers = sorted(set(finger_geometry_bodies.values()))
    if len(fingers) != 2:
        return set()
    left, right = ({body for body, touching in touched_by.items() if finger in touching}
                   for finger in fingers)
    from_left, from_right = (_Hops(ends, pressed_together) for ends in (left, right))
    chains = {body: from_left[body] + from_right[body]
              for body in from_left.keys() & from_right.keys()}
    shortest = min(chains.values(), default=None)
    return {body for body, hops in chains.items() if hops == shortest}


def _Hops(starts: set[int], neighbours: dict[int, set[int]]) -> dict[int, int]:
    """Each body's fewest steps from one of ``starts`` over ``neighbours`` (breadth first)."""
    hops = dict.fromkeys(starts, 0)
    frontier = list(starts)
    while frontier:
        following = []
        for body in frontier:
            for neighbour in neighbours.get(body, ()):
                if neighbour not in hops:
                    hops[neighbour] = hops[body] + 1
                    following.append(neighbour)
        frontier = following
    return hops


@dataclasses.dataclass(frozen=True)
class Judgement:
    outcome: Outcome
    failure_cause: str | None
    pieces_moved: list[str]
    pieces_into_bins: dict[str, str]
    pieces_out_of_workspace: list[str]


def JudgeAction(*, action_type: str, pieces: list[TrackedPiece], locations_before: list[str],
                locations_after: list[str], positions_before: np.ndarray,
                positions_after: np.ndarray, held_after_lift: list[str],
                approach_contact_force: float, collision_force: float,
                tracking_error: float = 0.0, unreachable_error: float = np.inf,
                timed_out: bool = False, held_after_release: tuple[str, ...] = (),
                held_at_release: tuple[str, ...] = (),
                returned_to_tray: bool = False,
                pinched_at_close: tuple[str, ...] = ()) -> Judgement:
    """Classifies one action's outcome from the pieces' locations before and after it.

    An action cut short by the episode's time budget is a timeout; one during which the tcp
    strayed more than ``unreachable_error`` from its commanded pose while reaching for the
    piece (``tracking_error``) and that achieved nothing, touching nothing on the way, is
    unreachable (differential IK could not follow the motion). A collision stays a
    collision: a finger held up by a wall makes the arm lag too. ``approach_contact_force``
    counts the fingers' contact with pieces and with the tray walls before the pads close.
    ``held_at_release`` are the pieces still in the air when the pads began to open over the
    bin, ``held_after_release`` those still there when they had opened. With
    ``returned_to_tray`` the pads opened over the tray instead (the bin check saw a mixed
    multi-pick): what went into no bin is ``returned_to_tray``, a failed multi-pick.
    ``pinched_at_close`` are the pieces both pads pressed on when they had closed: a grasp
    that held one of them then but none at the top of the lift slipped in the lift, one that
    held none missed.
    """
    judgement = _JudgeAction(action_type, pieces, locations_before, locations_after,
                             positions_before, positions_after, held_after_lift,
                             approach_contact_force, collision_force, held_after_release,
                             held_at_release, returned_to_tray, pinched_at_close)
    if timed_out:
        return dataclasses.replace(judgement, outcome=Outcome.TIMEOUT, failure_cause="timeout")
    failed = judgement.outcome in (Outcome.MISSED, Outcome.NO_EFFECT)
    if tracking_error > unreachable_error and failed:
        return dataclasses.replace(judgement, outcome=Outcome.UNREACHABLE,
                                   failure_cause="unreachable")
    return judgement


def _JudgeAction(action_type, pieces, locations_before, locations_after, positions_before,
                 positions_after, held_after_lift, approach_contact_force,
                 collision_force, held_after_release, held_at_release,
                 returned_to_tray=False, pinched_at_close=()) -> Judgement:
    moved = [piece.name for piece, before, after in
             zip(pieces, positions_before, positions_after, strict=True)
             if np.linalg.norm(after - before) > MOVED_DISTANCE]
    into_bins = {piece.name: after.removeprefix("bin:") for piece, before, after in
                 zip(pieces, locations_before, locations_after, strict=True)
                 if after.startswith("bin:") and not before.startswith("bin:")}
    out = [piece.name for piece, before, after in
           zip(pieces, locations_before, locations_after, strict=True)
           if after == OUT and before != OUT]
    classes = {piece.name: piece.piece_class for piece in pieces}
    if action_type == "push":
        if out:
            return Judgement(Outcome.PUSHED_OUT, "pushed_out_of_workspace", moved, into_bins, out)
        outcome = Outcome.PUSHED if moved else Outcome.NO_EFFECT
        return Judgement(outcome, None, moved, into_bins, out)
    if len(into_bins) >= 2:
        outcome, cause = Outcome.MULTI_PICK, "multi_pick"
    elif len(into_bins) == 1:
        ((name, bin_class),) = into_bins.items()
        if classes[name] == bin_class:
            outcome, cause = Outcome.SORTED_CORRECTLY, None
        else:
            outcome, cause = Outcome.WRONG_BIN, "wrong_bin"
    elif held_after_release or any(after == HELD for after in locations_after):
        # Still on the pads when they had opened over the bin (it may fall off later, on the
        # way back): the release failed, not the transport.
        outcome, cause = Outcome.STUCK_TO_GRIPPER, "stuck_to_gripper"
    elif returned_to_tray:
        outcome, cause = Outcome.RETURNED_TO_TRAY, "multi_pick"
    elif held_at_release:
        # Carried all the way, then not caught by the bin.
        outcome, cause = Outcome.LOST_AT_RELEASE, "lost_at_release"
    elif held_after_lift:
        outcome, cause = Outcome.DROPPED_IN_TRANSIT, "dropped_in_transit"
    elif approach_contact_force > collision_force:
        outcome, cause = Outcome.COLLISION, "collision"
    elif pinched_at_close:
        outcome, cause = Outcome.SLIPPED_IN_LIFT, "slipped_in_lift"
    else:
        outcome, cause = Outcome.MISSED, "missed"
    if out and cause is None:
        cause = "pushed_out_of_workspace"
    return Judgement(outcome, cause, moved, into_bins, out)


def ContactBodyPairs(contact_results: ContactResults,
                     geometry_bodies: dict) -> set[frozenset[int]]:
    """The pairs of bodies in contact, of those whose geometries are in ``geometry_bodies``
    (hydroelastic patches by geometry) or any (point contacts by body)."""
    pairs = set()
    for i in range(contact_results.num_hydroelastic_contacts()):
        surface = contact_results.hydroelastic_contact_info(i).contact_surface()
        a, b = geometry_bodies.get(surface.id_M()), geometry_bodies.get(surface.id_N())
        if a is not None and b is not None:
            pairs.add(frozenset((a, b)))
    for i in range(contact_results.num_point_pair_contacts()):
        info = contact_results.point_pair_contact_info(i)
        pairs.add(frozenset((int(info.bodyA_index()), int(info.bodyB_index()))))
    return pairs


def HeldPieces(*, lifted: dict[str, bool], contacts: set[frozenset[int]],
               finger_bodies: set[int], body_names: dict[int, str]) -> list[str]:
    """The lifted pieces connected to a finger by contacts through lifted pieces.

    Args:
        lifted: Whether each piece (by name) is above the held height.
        contacts: Pairs of body indices in contact.
        finger_bodies: The fingers' body indices.
        body_names: Body index -> piece name, for the pieces.
    """
    held: set[int] = set()
    frontier = set(finger_bodies)
    while frontier:
        touched = {body for pair in contacts if pair & frontier for body in pair}
        new = {body for body in touched - held - set(finger_bodies)
               if body in body_names and lifted[body_names[body]]}
        held |= new
        frontier = new
    return [body_names[body] for body in sorted(held)]
