"""``scrapsort analyze``: aggregates a campaign's episodes into figures, plots and a report.

Everything is computed from the files the episodes wrote (summary.json, episode.jsonl,
error.json), so a campaign can be analysed offline, long after it ran, and two campaigns can be
compared side by side.
"""

import bisect
import dataclasses
import json
import pathlib

from planning.actions import FAILURE_CAUSES
from planning.bin_check import BACK_TO_TRAY
from scrapsort.campaign import ERROR_FILE_NAME, SUMMARY_FILE_NAME, ReadCampaignDescription
from scrapsort.errors import UserInputError

# Bins of the grasp confidence for the calibration table and plot.
CONFIDENCE_BINS = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0001)
# Bins of a grasp's class score (its record's parameters' ``class_score``: the detector's score
# of the piece the pads close over, its confidence in the class naming the bin), [low, high).
CLASS_SCORE_BINS = (0.0, 0.6, 0.8, 0.9, 0.95, 1.0001)
# Clutter bins: pieces within CLUTTER_RADIUS of the grasp point, [low, high).
CLUTTER_BINS = ((0, 1), (1, 2), (2, 4), (4, 1000))
# Bins of the pads' opening when they closed (a grasp record's width_at_close), mm, [low,
# high): the first is pads closed on nothing; the force they hold a piece with grows with the
# opening below 30 mm (README, Modelling notes, 2F-85), so the thin grasps come next.
WIDTH_AT_CLOSE_BINS_MM = (0.0, 0.5, 6.0, 12.0, 20.0, 1000.0)
# Bins of how far a grasp held its piece off the line through the pads' centres at the top of
# the lift (the largest of a record's offset_across_pads_at_lift), mm, [low, high): the
# lever arm of the piece's weight about the line the pads hold it on.
OFFSET_ACROSS_PADS_BINS_MM = (0.0, 5.0, 10.0, 15.0, 20.0, 1000.0)
# Bins of how far the piece a grasp closed over lay from the nearest detection of another
# class, as the policy saw it (its record's parameters' ``other_class_gap``), mm, [low, high):
# the first is touching (0, or 0.8 mm between diagonal 2 mm cells). A neighbour of the other
# class that goes up with the piece puts one of the two into a wrong bin.
OTHER_CLASS_GAP_BINS_MM = (0.0, 1.0, 5.0, 10.0, 20.0, 1000.0)


def _MillimetreLabels(edges: tuple[float, ...]) -> tuple[str, ...]:
    """"low-high mm" for each bin of ``edges``, the last ">=low mm"."""
    return tuple(f"{low:g}-{high:g} mm" if high < edges[-1] else f">={low:g} mm"
                 for low, high in zip(edges[:-1], edges[1:], strict=True))


WIDTH_AT_CLOSE_LABELS = _MillimetreLabels(WIDTH_AT_CLOSE_BINS_MM)
OFFSET_ACROSS_PADS_LABELS = _MillimetreLabels(OFFSET_ACROSS_PADS_BINS_MM)
OTHER_CLASS_GAP_LABELS = _MillimetreLabels(OTHER_CLASS_GAP_BINS_MM)
SORTED = "sorted_correctly"


@dataclasses.dataclass(frozen=True)
class EpisodeData:
    seed: int
    folder: pathlib.Path
    summary: dict | None  # None if the episode crashed.
    records: list[dict]
    error: str | None


def LoadCampaign(campaign_dir: pathlib.Path) -> tuple[dict, list[EpisodeData]]:
    """The campaign's description and every episode that finished (done or failed)."""
    campaign_dir = pathlib.Path(campaign_dir)
    description = ReadCampaignDescription(campaign_dir)
    episodes = []
    for seed in description["seeds"]:
        folder = campaign_dir / "episodes" / f"seed_{seed:06d}"
        if (folder / SUMMARY_FILE_NAME).exists():
            summary = _ReadJson(folder / SUMMARY_FILE_NAME)
            records = [json.loads(line) for line in
                       (folder / "episode.jsonl").read_text().splitlines() if line.strip()]
            episodes.append(EpisodeData(seed, folder, summary, records, None))
        elif (folder / ERROR_FILE_NAME).exists():
            episodes.append(EpisodeData(seed, folder, None, [],
                                        _ReadJson(folder / ERROR_FILE_NAME)["error"]))
    return description, episodes


def _ReadJson(path: pathlib.Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise UserInputError(f"{path}: corrupt JSON ({error})") from None


def _Rate(numerator: float, denominator: float) -> float | None:
    return numerator / denominator if denominator else None


def _ClutterLabel(bounds: tuple[int, int]) -> str:
    low, high = bounds
    return f"{low}-{high - 1}" if high < 1000 else f">={low}"


def _ClutterBin(record: dict) -> str:
    """The CLUTTER_BINS label of a record's pieces near the action point."""
    near = record.get("pieces_near_action", 0)
    return next((_ClutterLabel(bounds) for bounds in CLUTTER_BINS
                 if bounds[0] <= near < bounds[1]), "?")


def _MillimetreBin(value: float | None, edges: tuple[float, ...],
                   labels: tuple[str, ...]) -> str:
    """The label of the bin of ``edges`` (mm) that ``value`` (m) falls in; "?" for None."""
    for label, low, high in zip(labels, edges[:-1], edges[1:], strict=True):
        if value is not None and low <= 1000.0 * value < high:
            return label
    return "?"


def _WidthBin(record: dict) -> str:
    """The WIDTH_AT_CLOSE_BINS_MM label of a grasp record's pad opening at closing."""
    return _MillimetreBin(record.get("width_at_close"), WIDTH_AT_CLOSE_BINS_MM,
                          WIDTH_AT_CLOSE_LABELS)


def _OffsetBin(record: dict) -> str:
    """The OFFSET_ACROSS_PADS_BINS_MM label of the held piece farthest off the pads' line at
    the top of the lift; "?" when none was held (or the record is older than the field)."""
    offsets = record.get("offset_across_pads_at_lift")
    return _MillimetreBin(max(offsets.values()) if offsets else None,
                          OFFSET_ACROSS_PADS_BINS_MM, OFFSET_ACROSS_PADS_LABELS)


def _OtherClassGapBin(record: dict) -> str:
    """The OTHER_CLASS_GAP_BINS_MM label of a grasp record's ``other_class_gap``; "?" when the
    policy saw no other class (or the record is older than the field)."""
    return _MillimetreBin(record["parameters"].get("other_class_gap"), OTHER_CLASS_GAP_BINS_MM,
                          OTHER_CLASS_GAP_LABELS)


def _OtherClassGapStats(finished) -> dict:
    """The grasps by _OtherClassGapBin: their _GraspStats, and how many lifted pieces of two
    classes (the records' ``pieces_lifted`` by summary.json's ``piece_classes``)."""
    groups: dict[str, list[dict]] = {label: [] for label in [*OTHER_CLASS_GAP_LABELS, "?"]}
    mixed = dict.fromkeys(groups, 0)
    for episode in finished:
        classes = episode.summary.get("piece_classes") or {}
        for record in episode.records:
            if record["action_type"] != "grasp":
                continue
            label = _OtherClassGapBin(record)
            groups[label].append(record)
            mixed[label] += len({classes.get(name)
                                 for name in record.get("pieces_lifted", [])}) > 1
    return {label: {**_GraspStats(grasps), "mixed_lifts": mixed[label]}
            for label, grasps in groups.items() if grasps}


def _EdgeBin(value: float | None, edges: tuple[float, ...], digits: str = "g") -> str:
    """The label "low-high" of the bin of ``edges`` ([low, high); the last edge shown as at
    most 1) that ``value`` falls in, "?" for None or outside them all."""
    for low, high in zip(edges[:-1], edges[1:], strict=True):
        if value is not None and low <= value < high:
            return f"{low:{digits}}-{min(high, 1.0):{digits}}"
    return "?"


def _ClassScoreBin(record: dict) -> str:
    """The CLASS_SCORE_BINS label of a grasp record's class score ("?": none recorded)."""
    return _EdgeBin(record["parameters"].get("class_score"), CLASS_SCORE_BINS)


def _GraspStats(grasps: list[dict]) -> dict:
    successes = sum(1 for r in grasps if r["outcome"] == SORTED)
    return {"grasps": len(grasps), "successes": successes,
            "success_rate": _Rate(successes, len(grasps))}


def RankingAuc(grasps: list[dict], value) -> float | None:
    """How well ``value(record)`` ranks the grasps: the chance that a grasp that sorted its
    piece has a higher value than one that did not, ties counting half (the area under the
    ROC curve). 0.5 is no better than chance, 1 a perfect ranking, whatever the values'
    scale. Grasps whose value is None are left out; None without both kinds."""
    scored = [(value(r), r["outcome"] == SORTED) for r in grasps]
    hits = [v for v, sorted_ in scored if v is not None and sorted_]
    misses = sorted(v for v, sorted_ in scored if v is not None and not sorted_)
    if not hits or not misses:
        return None
    # Misses below a hit's value, plus those tied with it: twice the pairs it wins.
    doubled = sum(bisect.bisect_left(misses, v) + bisect.bisect_right(misses, v)
                  for v in hits)
    return doubled / (2 * len(hits) * len(misses))


def _Negated(value: float | None) -> float | None:
    return None if value is None else -value


# What else a grasp record knows before the grasp, each as a value that should rank the
# grasps that sort their piece higher: the detector's score of the piece's class, and the
# pads' opening for the descent, narrower first (a narrow one lands the fingers by the piece,
# the full pre-grasp opening is left for a piece that reaches the pads' ends).
GRASP_RANKINGS = {
    "confidence": lambda r: r["confidence"],
    "class_score": lambda r: r["parameters"].get("class_score"),
    "narrow_opening": lambda r: _Negated(r["parameters"].get("opening")),
}


def ConfidenceAuc(grasps: list[dict]) -> float | None:
    """How well the grasps' confidence (Alg. 2's r_hat) ranks them (RankingAuc); the
    calibration table says whether the scale is right."""
    return RankingAuc(grasps, GRASP_RANKINGS["confidence"])


def _BinCheckStats(grasps: list[dict]) -> dict[str, int]:
    """The looks at the tray from above the bin (episode.bin_check): grasps checked, those
    carried on to another bin than their target and of those the ones that sorted, and the
    mixed multi-picks taken back to the tray (return_mixed)."""
    redirected = [r for r in grasps if r.get("checked_bin") not in (None, BACK_TO_TRAY)
                  and r["checked_bin"] != r["parameters"].get("target_bin")]
    return {"checked": sum(1 for r in grasps if r.get("checked_bin")),
            "redirected": len(redirected),
            "redirected_sorted": sum(1 for r in redirected if r["outcome"] == SORTED),
            "returned_to_tray": sum(1 for r in grasps if r.get("checked_bin") == BACK_TO_TRAY)}


def _LiftedStats(finished) -> dict:
    """What the grasps that the bin check sent back to the tray, and the multi-picks that went
    into bins, held (the records' ``pieces_lifted``, by summary.json's ``piece_classes``):
    returns of pieces of two classes or all of another class than the target's (each kept a
    piece out of a wrong bin), and returns of the target's class only or of nothing (an
    action for nothing); multi-picks that put pieces into bins, by whether the pieces lifted
    were of one class or of two (a wrong piece, when both reached the bin).
    Grasps of episodes or records written before those fields count in ``grasps_unread``."""
    returns = {"mixed": 0, "other_class": 0, "target_class_only": 0, "nothing": 0}
    into_bins = {"one_class": 0, "mixed": 0}
    unread = 0
    for episode in finished:
        classes = episode.summary.get("piece_classes")
        for record in episode.records:
            if record["action_type"] != "grasp":
                continue
            if not classes or "pieces_lifted" not in record:
                unread += 1
                continue
            held = {classes[name] for name in record["pieces_lifted"]}
            if record.get("checked_bin") == BACK_TO_TRAY:
                target = record["parameters"].get("target_bin")
                key = ("nothing" if not held else "mixed" if len(held) > 1
                       else "target_class_only" if held == {target} else "other_class")
                returns[key] += 1
            elif len(record["pieces_lifted"]) > 1 and record["pieces_into_bins"]:
                into_bins["mixed" if len(held) > 1 else "one_class"] += 1
    return {"returned_to_tray": returns, "multi_picks_into_bins": into_bins,
            "grasps_unread": unread}


# The outcomes of a grasp whose one lifted piece (its record's ``pieces_lifted``) was the one
# the grasp took from the tray; a stuck_to_gripper or multi_pick grasp may list a piece that
# rode along on a pad from an earlier grasp.
_TOOK_ITS_PIECE = frozenset({SORTED, "wrong_bin", "dropped_in_transit", "lost_at_release",
                             "returned_to_tray"})


def _SinglePieceCalls(finished) -> dict:
    """The detector's calls on the pieces that grasps took from the tray one at a time: of
    the grasps that lifted exactly one piece (outcomes in _TOOK_ITS_PIECE), those whose target
    bin (the class of the masks the pads closed over) was not the piece's class
    (summary.json's ``piece_classes``), per true class and by the detector's class score
    (CLASS_SCORE_BINS). The calls a grasp order cannot change: the purity of the bins is
    bounded by them. Grasps of episodes or records without those fields count in
    ``grasps_unread``."""
    calls = {"grasps": 0, "called_other_class": 0}
    per_class: dict[str, dict[str, int]] = {}
    wrong_by_score: dict[str, int] = {}
    unread = 0
    for episode in finished:
        classes = episode.summary.get("piece_classes")
        for record in episode.records:
            if record["action_type"] != "grasp" or record["outcome"] not in _TOOK_ITS_PIECE:
                continue
            if not classes or "pieces_lifted" not in record:
                unread += 1
                continue
            if len(record["pieces_lifted"]) != 1:
                continue
            true_class = classes[record["pieces_lifted"][0]]
            wrong = record["parameters"].get("target_bin") != true_class
            group = per_class.setdefault(true_class, {"grasps": 0, "called_other_class": 0})
            for counts in (calls, group):
                counts["grasps"] += 1
                counts["called_other_class"] += wrong
            if wrong:
                label = _ClassScoreBin(record)
                wrong_by_score[label] = wrong_by_score.get(label, 0) + 1
    rate = _Rate(calls["called_other_class"], calls["grasps"])
    return {**calls, "rate": rate,
            "per_class": {c: {**n, "rate": _Rate(n["called_other_class"], n["grasps"])}
                          for c, n in sorted(per_class.items())},
            "called_other_class_by_class_score": dict(sorted(wrong_by_score.items())),
            "grasps_unread": unread}


def _ClearStats(finished) -> dict[str, int]:
    """The gripper clears between actions (summary.json's ``gripper_clears``): how many, the
    pieces they took over a bin, those that ended in one and those still on the gripper."""
    clears = [c for e in finished for c in e.summary.get("gripper_clears", [])]
    return {"clears": len(clears), "pieces": sum(len(c["pieces"]) for c in clears),
            "pieces_into_bins": sum(len(c["pieces_into_bins"]) for c in clears),
            "still_held": sum(len(c["still_held"]) for c in clears)}


def Analyze(campaign_dir: pathlib.Path) -> dict:
    """The campaign's figures (all plain JSON values)."""
    description, episodes = LoadCampaign(campaign_dir)
    finished = [e for e in episodes if e.summary is not None]
    records = [r for e in finished for r in e.records]
    grasps = [r for r in records if r["action_type"] == "grasp"]
    pieces = sum(e.summary["pieces_total"] for e in finished)
    sorted_correctly = sum(e.summary["pieces_sorted_correctly"] for e in finished)
    causes = {cause: 0 for cause in FAILURE_CAUSES}
    for record in records:
        cause = record.get("failure_cause")
        if cause:
            causes[cause] = causes.get(cause, 0) + 1
    bins: dict[str, dict[str, int]] = {}
    per_class: dict[str, int] = {}
    for episode in finished:
        for bin_class, held in episode.summary.get("bin_contents", {}).items():
            for piece_class, count in held.items():
                bins.setdefault(bin_class, {})
                bins[bin_class][piece_class] = bins[bin_class].get(piece_class, 0) + count
        for piece_class, count in episode.summary.get("pieces_per_class", {}).items():
            per_class[piece_class] = per_class.get(piece_class, 0) + count
    purity = {bin_class: _Rate(held.get(bin_class, 0), sum(held.values()))
              for bin_class, held in sorted(bins.items())}
    recovery = {piece_class: _Rate(bins.get(piece_class, {}).get(piece_class, 0), total)
                for piece_class, total in sorted(per_class.items())}
    by_class = {}
    for record in grasps:
        by_class.setdefault(record["parameters"].get("target_bin", "?"), []).append(record)
    by_score: dict[str, list[dict]] = {}
    for record in grasps:
        by_score.setdefault(_ClassScoreBin(record), []).append(record)
    by_clutter = {label: _GraspStats([r for r in grasps if _ClutterBin(r) == label])
                  for label in map(_ClutterLabel, CLUTTER_BINS)}
    width_labels = [*WIDTH_AT_CLOSE_LABELS, "?"]
    by_width = {label: [r for r in grasps if _WidthBin(r) == label] for label in width_labels}
    offset_labels = [*OFFSET_ACROSS_PADS_LABELS, "?"]
    by_offset = {label: [r for r in grasps if _OffsetBin(r) == label]
                 for label in offset_labels}
    def CausesBy(key) -> dict[str, dict[str, int]]:
        table: dict[str, dict[str, int]] = {}
        for record in grasps:
            group = table.setdefault(key(record), {cause: 0 for cause in FAILURE_CAUSES})
            if record.get("failure_cause"):
                group[record["failure_cause"]] = group.get(record["failure_cause"], 0) + 1
        return dict(sorted(table.items()))

    def ConfidenceBin(record) -> str:
        return _EdgeBin(record["confidence"], CONFIDENCE_BINS, ".1f")

    causes_by_width = CausesBy(_WidthBin)
    causes_by_offset = CausesBy(_OffsetBin)
    causes_by_gap = CausesBy(_OtherClassGapBin)
    calibration = []
    for low, high in zip(CONFIDENCE_BINS[:-1], CONFIDENCE_BINS[1:], strict=True):
        chosen = [r for r in grasps if low <= r["confidence"] < high]
        calibration.append({"confidence_low": low, "confidence_high": min(high, 1.0),
                            **_GraspStats(chosen)})
    return {
        "campaign": str(campaign_dir),
        "scenario": description["scenario"],
        "policy": description["policy"],
        "episodes_planned": len(description["seeds"]),
        "episodes_done": len(finished),
        "episodes_failed": [{"seed": e.seed, "error": e.error} for e in episodes
                            if e.summary is None],
        "pieces": pieces,
        "pieces_sorted_correctly": sorted_correctly,
        "actions": len(records),
        "actions_per_piece": _Rate(len(records), pieces),
        "pushes": len(records) - len(grasps),
        **{f"grasp_{key}": value for key, value in _GraspStats(grasps).items()},
        "failure_causes": causes,
        "failure_cause_rates_per_action": {c: _Rate(n, len(records)) for c, n in causes.items()},
        "gripper_clears": _ClearStats(finished),
        "bin_checks": _BinCheckStats(grasps),
        "lifted": _LiftedStats(finished),
        "single_piece_calls": _SinglePieceCalls(finished),
        "bin_contents": bins,
        "purity_per_bin": purity,
        "recovery_per_class": recovery,
        "grasps_by_target_class": {k: _GraspStats(v) for k, v in sorted(by_class.items())},
        "grasps_by_clutter": by_clutter,
        "grasps_by_width_at_close": {k: _GraspStats(v) for k, v in by_width.items() if v},
        "grasp_failure_causes_by_target_class": CausesBy(
            lambda r: r["parameters"].get("target_bin", "?")),
        "grasp_failure_causes_by_clutter": CausesBy(_ClutterBin),
        "grasp_failure_causes_by_width_at_close": {
            label: causes_by_width[label] for label in width_labels
            if label in causes_by_width},
        "grasps_by_offset_across_pads_at_lift": {k: _GraspStats(v)
                                                 for k, v in by_offset.items() if v},
        "grasp_failure_causes_by_offset_across_pads_at_lift": {
            label: causes_by_offset[label] for label in offset_labels
            if label in causes_by_offset},
        "grasps_by_other_class_gap": _OtherClassGapStats(finished),
        "grasp_failure_causes_by_other_class_gap": {
            label: causes_by_gap[label] for label in [*OTHER_CLASS_GAP_LABELS, "?"]
            if label in causes_by_gap},
        "grasp_failure_causes_by_confidence": CausesBy(ConfidenceBin),
        "grasps_by_class_score": {label: _GraspStats(by_score[label]) for label in
                                  sorted(by_score, key=lambda b: (b == "?", b))},
        "grasp_failure_causes_by_class_score": CausesBy(_ClassScoreBin),
        "confidence_calibration": calibration,
        "confidence_auc": ConfidenceAuc(grasps),
        "ranking_auc": {name: RankingAuc(grasps, value)
                        for name, value in GRASP_RANKINGS.items()},
        "peak_finger_forces": [r["peak_finger_contact_force"] for r in grasps],
        "actions_per_episode": {str(e.seed): len(e.records) for e in finished},
        "episodes": [
            {"seed": e.seed, "folder": str(e.folder.relative_to(campaign_dir)),
             "status": "done" if e.summary else "failed", "error": e.error,
             **({k: e.summary[k] for k in ("actions", "grasps", "pushes", "pieces_total",
                                            "pieces_sorted_correctly", "pieces_in_wrong_bin",
                                            "pieces_left", "end_reason", "sim_time_s",
                                            "real_time_factor")} if e.summary else {}),
             "failed_actions": [
                 {"index": r["index"], "type": r["action_type"], "outcome": r["outcome"],
                  "cause": r["failure_cause"], "start_time": r["start_time"],
                  "snapshot": r.get("snapshot")}
                 for r in e.records if r.get("failure_cause")]}
            for e in episodes],
    }
