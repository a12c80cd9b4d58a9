"""Plots (matplotlib PNGs) and the offline reviewer report (index.html) of a campaign."""

import html
import json
import os
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402 - the backend must be chosen first.

from scrapsort.atomic_files import SaveFigureAtomically

PLOTS = {
    "failure_causes": "failure_causes.png",
    "calibration": "confidence_calibration.png",
    "forces": "finger_forces.png",
    "actions": "actions_per_episode.png",
}


def _Save(figure, path: pathlib.Path) -> None:
    figure.tight_layout()
    SaveFigureAtomically(figure, path, dpi=110)


def WritePlots(analyses: list[dict], labels: list[str], out: pathlib.Path) -> dict[str, str]:
    """Writes the four plots (campaigns side by side); returns their file names by kind."""
    out.mkdir(parents=True, exist_ok=True)
    width = 0.8 / len(analyses)
    causes = list(analyses[0]["failure_causes"])
    figure, axes = plt.subplots(figsize=(8, 3.6))
    for k, (analysis, label) in enumerate(zip(analyses, labels, strict=True)):
        axes.bar([i + k * width for i in range(len(causes))],
                 [analysis["failure_causes"].get(c, 0) for c in causes], width, label=label)
    axes.set_xticks([i + width * (len(analyses) - 1) / 2 for i in range(len(causes))],
                    [c.replace("_", "\n") for c in causes], fontsize=7)
    axes.set_ylabel("actions")
    axes.set_title("Failure causes")
    axes.legend()
    _Save(figure, out / PLOTS["failure_causes"])

    figure, axes = plt.subplots(figsize=(4.5, 4))
    axes.plot([0, 1], [0, 1], "k:", label="calibrated")
    for analysis, label in zip(analyses, labels, strict=True):
        points = [((b["confidence_low"] + b["confidence_high"]) / 2, b["success_rate"])
                  for b in analysis["confidence_calibration"] if b["grasps"]]
        if points:
            axes.plot(*zip(*points, strict=True), "o-", label=label)
    axes.set_xlabel("grasp confidence")
    axes.set_ylabel("grasp success rate")
    axes.set_xlim(0, 1)
    axes.set_ylim(0, 1.05)
    axes.legend()
    _Save(figure, out / PLOTS["calibration"])

    figure, axes = plt.subplots(figsize=(5, 3.6))
    for analysis, label in zip(analyses, labels, strict=True):
        if analysis["peak_finger_forces"]:
            axes.hist(analysis["peak_finger_forces"], bins=20, alpha=0.6, label=label)
    axes.set_xlabel("peak finger contact force per grasp, N")
    axes.set_ylabel("grasps")
    axes.legend()
    _Save(figure, out / PLOTS["forces"])

    figure, axes = plt.subplots(figsize=(6, 3.6))
    for k, (analysis, label) in enumerate(zip(analyses, labels, strict=True)):
        seeds = list(analysis["actions_per_episode"])
        axes.bar([i + k * width for i in range(len(seeds))],
                 list(analysis["actions_per_episode"].values()), width, label=label)
        axes.set_xticks(range(len(seeds)), seeds, fontsize=7)
    axes.set_xlabel("episode seed")
    axes.set_ylabel("actions")
    axes.legend()
    _Save(figure, out / PLOTS["actions"])
    return dict(PLOTS)


def _Percent(value) -> str:
    return "n/a" if value is None else f"{100 * value:.1f}%"


def _Number(value) -> str:
    if value is None:
        return "n/a"
    return f"{value:.2f}" if isinstance(value, float) else str(value)


HEADLINE = (("episodes_done", "episodes finished", _Number),
            ("pieces", "pieces", _Number),
            ("pieces_sorted_correctly", "pieces sorted correctly", _Number),
            ("actions", "actions", _Number),
            ("actions_per_piece", "actions per piece", _Number),
            ("grasp_success_rate", "grasp success", _Percent),
            ("confidence_auc", "grasp confidence AUC (sorted above not; 0.5 is chance)",
             _Number),
            ("pushes", "pushes", _Number))


def WriteReport(analyses: list[dict], labels: list[str], campaign_dirs: list[pathlib.Path],
                out: pathlib.Path) -> pathlib.Path:
    """Writes out/index.html (and the plots beside it); every link is relative."""
    plots = WritePlots(analyses, labels, out)
    e = html.escape
    rows = "".join(
        f"<tr><th>{e(title)}</th>" + "".join(f"<td>{e(fmt(a[key]))}</td>" for a in analyses)
        + "</tr>" for key, title, fmt in HEADLINE)
    rows += ("<tr><th>gripper clears between actions: pieces into a bin / still on the "
             "gripper</th>" + "".join(
                 f"<td>{c['clears']}: {c['pieces_into_bins']} / {c['still_held']}</td>"
                 for c in (a["gripper_clears"] for a in analyses)) + "</tr>")
    rows += ("<tr><th>returned to the tray holding two classes / another class / the "
             "target's only / nothing; multi-picks into bins of one class / of two</th>"
             + "".join(f"<td>{r['mixed']} / {r['other_class']} / {r['target_class_only']} / "
                       f"{r['nothing']}; {m['one_class']} / {m['mixed']}</td>"
                       for r, m in ((a["lifted"]["returned_to_tray"],
                                     a["lifted"]["multi_picks_into_bins"])
                                    for a in analyses)) + "</tr>")
    rows += ("<tr><th>pieces grasped one at a time: the detector named the other class "
             "(the target bin was not the piece's)</th>" + "".join(
                 f"<td>{c['called_other_class']} of {c['grasps']} ({_Percent(c['rate'])})</td>"
                 for c in (a["single_piece_calls"] for a in analyses)) + "</tr>")
    rows += ("<tr><th>AUC of the detector's class score / of a narrower opening (the "
             "records' values before each grasp; 0.5 is chance)</th>" + "".join(
                 f"<td>{_Number(r['class_score'])} / {_Number(r['narrow_opening'])}</td>"
                 for r in (a["ranking_auc"] for a in analyses)) + "</tr>")
    purity_classes = sorted({c for a in analyses for c in a["purity_per_bin"]})
    rows += "".join(
        f"<tr><th>purity of bin {e(c)}</th>"
        + "".join(f"<td>{_Percent(a['purity_per_bin'].get(c))}</td>" for a in analyses)
        + "</tr>" for c in purity_classes)
    recovery_classes = sorted({c for a in analyses for c in a["recovery_per_class"]})
    rows += "".join(
        f"<tr><th>recovery of {e(c)}</th>"
        + "".join(f"<td>{_Percent(a['recovery_per_class'].get(c))}</td>" for a in analyses)
        + "</tr>" for c in recovery_classes)
    causes = "".join(
        f"<tr><th>{e(c)}</th>" + "".join(f"<td>{a['failure_causes'].get(c, 0)}</td>"
                                         for a in analyses) + "</tr>"
        for c in analyses[0]["failure_causes"])
    breakdowns = []
    for analysis, label in zip(analyses, labels, strict=True):
        for key, title in (("grasp_failure_causes_by_target_class", "target class"),
                           ("grasp_failure_causes_by_clutter", "pieces within 5 cm"),
                           ("grasp_failure_causes_by_width_at_close",
                            "pad opening at closing"),
                           ("grasp_failure_causes_by_offset_across_pads_at_lift",
                            "held piece's offset across the pads at the lift's top"),
                           ("grasp_failure_causes_by_other_class_gap",
                            "gap to the nearest piece of another class, as seen"),
                           ("grasp_failure_causes_by_confidence", "grasp confidence"),
                           ("grasp_failure_causes_by_class_score",
                            "detector's score of the piece")):
            table = analysis.get(key, {})
            if not table:
                continue
            causes_seen = [c for c in analysis["failure_causes"]
                           if any(group.get(c) for group in table.values())]
            head = "".join(f"<th>{e(c)}</th>" for c in causes_seen)
            body = "".join(
                f"<tr><th>{e(group)}</th>" + "".join(f"<td>{counts.get(c, 0)}</td>"
                                                     for c in causes_seen) + "</tr>"
                for group, counts in table.items())
            breakdowns.append(f"<h3>{e(label)}: grasp failures by {e(title)}</h3><table><tr>"
                              f"<th>{e(title)}</th>{head}</tr>{body}</table>")
    sections = []
    for analysis, label, campaign_dir in zip(analyses, labels, campaign_dirs, strict=True):
        base = os.path.relpath(campaign_dir, out)
        lines = []
        for episode in analysis["episodes"]:
            folder = f"{base}/{episode['folder']}"
            if episode["status"] == "failed":
                lines.append(f"<tr><td>{episode['seed']}</td><td colspan=6 class=bad>crashed: "
                             f"{e(episode['error'] or '')}</td>"
                             f"<td><a href='{e(folder)}/error.json'>error.json</a></td></tr>")
                continue
            failed = "<br>".join(
                f"action {f['index'] + 1} ({e(f['type'])}, t={f['start_time']:.1f} s): "
                f"{e(f['cause'])}"
                + (f" <a href='{e(folder)}/{e(f['snapshot'])}'><img class=thumb "
                   f"src='{e(folder)}/{e(f['snapshot'])}' alt='snapshot'></a>"
                   if f.get("snapshot") else "")
                for f in episode["failed_actions"]) or "none"
            replay = (f"<a href='{e(folder)}/replay.html'>replay</a>"
                      if (campaign_dir / episode["folder"] / "replay.html").exists() else "—")
            lines.append(
                f"<tr><td>{episode['seed']}</td><td>{episode['actions']}</td>"
                f"<td>{episode['pieces_sorted_correctly']}/{episode['pieces_total']}</td>"
                f"<td>{episode['pieces_in_wrong_bin']}</td><td>{episode['pieces_left']}</td>"
                f"<td>{e(episode['end_reason'])}</td><td>{failed}</td>"
                f"<td>{replay} <a href='{e(folder)}/episode.jsonl'>log</a></td></tr>")
        sections.append(
            f"<h2>Episodes of {e(label)}</h2><table><tr><th>seed</th><th>actions</th>"
            "<th>sorted correctly</th><th>wrong bin</th><th>left</th><th>end</th>"
            "<th>failed actions</th><th>files</th></tr>" + "".join(lines) + "</table>")
    header = "".join(f"<th>{e(label)}</th>" for label in labels)
    images = "".join(f"<img src='{e(name)}' alt='{e(kind)}'>" for kind, name in plots.items())
    page = f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>scrapsort campaign report</title>
<style>body{{font-family:sans-serif;margin:2em;max-width:80em}}
table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #ccc;padding:3px 8px;
text-align:left;vertical-align:top}}img{{max-width:48%;margin:4px}}.bad{{color:#a00}}
img.thumb{{width:160px;display:block}}</style>
</head><body><h1>Campaign report</h1>
<p>{e(", ".join(f"{label}: {a['scenario']}, policy {a['policy']}, "
                f"{a['episodes_done']}/{a['episodes_planned']} episodes"
                for a, label in zip(analyses, labels, strict=True)))}</p>
<table><tr><th></th>{header}</tr>{rows}</table>
<h2>Failure causes (actions)</h2><table><tr><th></th>{header}</tr>{causes}</table>
{images}
{"".join(breakdowns)}
{"".join(sections)}
<p>Precision of figures: grasp success = grasps that put exactly one piece into its own bin
/ grasp attempts; purity = pieces of the bin's class / pieces in the bin; recovery = pieces of
a class in their bin / pieces of the class.</p>
</body></html>
"""
    path = out / "index.html"
    temporary = out / ".index.html.partial"
    temporary.write_text(page)
    os.replace(temporary, path)
    (out / "analysis.json").write_text(json.dumps(
        {label: analysis for label, analysis in zip(labels, analyses, strict=True)}, indent=1))
    return path
