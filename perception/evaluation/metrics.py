"""Per-class precision and recall with the standard definitions.

For class c:
- precision = right_c / predicted_c: of everything the classifier called c (matched or
  spurious), the fraction that is a real c piece, matched at IoU >= 0.5;
- recall = right_c / true_c: of the real c pieces, the fraction found and called c.

The paper's Sec. VI-A words these the other way round ("precision is the number of correctly
sorted objects over the total number of objects actually in the class"); its Table I columns
should be read with that swap in mind.
"""

import dataclasses

from perception.evaluation.matching import ImageMatches


@dataclasses.dataclass(frozen=True)
class ClassMetrics:
    piece_class: str
    true_count: int  # Ground-truth instances of the class.
    predicted_count: int  # Predictions of the class (matched + spurious).
    right: int  # Matched and classified as the class.
    missed: int  # Ground-truth instances of the class with no matching prediction.
    spurious: int  # Predictions of the class that match nothing.
    precision: float | None
    recall: float | None


@dataclasses.dataclass(frozen=True)
class Metrics:
    per_class: dict[str, ClassMetrics]
    # confusion[true][predicted] over matched pairs.
    confusion: dict[str, dict[str, int]]
    images: int
    instances: int
    missed: int
    spurious: int


def ComputeMetrics(matches: list[ImageMatches], classes: list[str]) -> Metrics:
    """Aggregates matched images into per-class precision/recall and counts."""
    names = list(classes)
    for image in matches:
        for name in [t for t, *_ in image.pairs] + [p for _, p, *_ in image.pairs] + list(
                image.missed) + [p for p, _ in image.spurious]:
            if name not in names:
                names.append(name)
    confusion = {t: {p: 0 for p in names} for t in names}
    missed = {name: 0 for name in names}
    spurious = {name: 0 for name in names}
    for image in matches:
        for true_class, predicted_class, _, _ in image.pairs:
            confusion[true_class][predicted_class] += 1
        for true_class in image.missed:
            missed[true_class] += 1
        for predicted_class, _ in image.spurious:
            spurious[predicted_class] += 1
    per_class = {}
    for name in names:
        right = confusion[name][name]
        true_count = sum(confusion[name].values()) + missed[name]
        predicted_count = sum(confusion[t][name] for t in names) + spurious[name]
        per_class[name] = ClassMetrics(
            piece_class=name, true_count=true_count, predicted_count=predicted_count,
            right=right, missed=missed[name], spurious=spurious[name],
            precision=right / predicted_count if predicted_count else None,
            recall=right / true_count if true_count else None,
        )
    return Metrics(
        per_class=per_class, confusion=confusion, images=len(matches),
        instances=sum(m.true_count for m in per_class.values()),
        missed=sum(missed.values()), spurious=sum(spurious.values()),
    )
