"""Sign-understanding metrics (DESIGN.md §7, the paper's Table I).

cue precision = correct parsed cues / parsed cues; cue recall = correct parsed cues /
annotated cues; sign accuracy = images whose parsed cue set equals the annotated set.
A parsed cue is correct when its label matches the annotated label (normalized fuzzy
match, ``label_threshold``) and its most probable direction is the annotated direction;
each annotated cue is matched at most once (best label score first).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from signloc.directions import ALL, distribution_vector
from signloc.labels import similarity
from signloc.signs.annotations import read_annotations as read_annotations  # re-exported
from signloc.types import Cue


def top_direction(cue: Cue) -> str:
    """The most probable direction of a parsed cue."""
    return ALL[int(np.argmax(distribution_vector(cue.directions)))]


@dataclass
class ImageScore:
    image: str
    parsed: int
    annotated: int
    correct: int
    exact: bool
    errors: list[str] = field(default_factory=list)


def score_image(image: str, parsed: list[Cue], truth: list[tuple[str, str]],
                label_threshold: float = 0.8) -> ImageScore:
    """Match parsed cues to annotated ones (one-to-one) and count the correct ones."""
    pairs = []
    for i, c in enumerate(parsed):
        for j, (lab, _d) in enumerate(truth):
            s = max(similarity(c.label, lab), similarity(c.raw or c.label, lab))
            if s >= label_threshold:
                pairs.append((s, i, j))
    pairs.sort(reverse=True)
    used_p: set[int] = set()
    used_t: set[int] = set()
    correct = 0
    errors: list[str] = []
    for _s, i, j in pairs:
        if i in used_p or j in used_t:
            continue
        used_p.add(i)
        used_t.add(j)
        got = top_direction(parsed[i])
        if got == truth[j][1]:
            correct += 1
        else:
            errors.append(f"{truth[j][0]!r}: direction {got} instead of {truth[j][1]}")
    errors += [f"extra cue {parsed[i].label!r}" for i in range(len(parsed)) if i not in used_p]
    errors += [f"missed {truth[j][0]!r} ({truth[j][1]})" for j in range(len(truth)) if j not in used_t]
    exact = correct == len(truth) == len(parsed)
    return ImageScore(image, len(parsed), len(truth), correct, exact, errors)


@dataclass
class SignEvaluation:
    """Totals over an image set plus per-image scores and the failed frames."""

    scores: list[ImageScore]
    failed: dict[str, str]
    skipped: dict[str, str]

    @property
    def parsed(self) -> int:
        return sum(s.parsed for s in self.scores)

    @property
    def annotated(self) -> int:
        return sum(s.annotated for s in self.scores)

    @property
    def correct(self) -> int:
        return sum(s.correct for s in self.scores)

    @property
    def cue_precision(self) -> float:
        return self.correct / self.parsed if self.parsed else 0.0

    @property
    def cue_recall(self) -> float:
        return self.correct / self.annotated if self.annotated else 0.0

    @property
    def sign_accuracy(self) -> float:
        signs = [s for s in self.scores if s.annotated > 0]  # frames without a sign are no sign
        return sum(s.exact for s in signs) / len(signs) if signs else 0.0

    def summary(self) -> dict[str, Any]:
        """The §6b ``--json`` object (plus counts)."""
        return {"cue_precision": round(self.cue_precision, 4), "cue_recall": round(self.cue_recall, 4),
                "sign_accuracy": round(self.sign_accuracy, 4), "images": len(self.scores),
                "failed": len(self.failed), "skipped": len(self.skipped),
                "parsed_cues": self.parsed, "annotated_cues": self.annotated, "correct_cues": self.correct}

    def table(self, name: str = "signloc") -> str:
        """A table like the paper's Table I, then why frames failed or were skipped."""
        rows = [("Method", "Cue precision", "Cue recall", "Sign accuracy", "Images"),
                (name, f"{self.cue_precision:.2f}", f"{self.cue_recall:.2f}", f"{self.sign_accuracy:.2f}",
                 str(len(self.scores)))]
        widths = [max(len(r[i]) for r in rows) for i in range(5)]
        lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
        lines.insert(1, "  ".join("-" * w for w in widths))
        lines.append(f"cues: {self.correct} correct of {self.parsed} parsed, {self.annotated} annotated")
        if self.failed:
            lines.append(f"failed frames: {len(self.failed)}")
            for reason, n in Counter(_reason_kind(r) for r in self.failed.values()).most_common():
                lines.append(f"  {n} × {reason}")
        if self.skipped:
            lines.append(f"frames with no cue: {len(self.skipped)}")
            for reason, n in Counter(_reason_kind(r) for r in self.skipped.values()).most_common():
                lines.append(f"  {n} × {reason}")
        return "\n".join(lines)


def _reason_kind(reason: str) -> str:
    """A reason without its frame-specific details (for counting)."""
    r = reason.split(" (read:")[0]
    for key in (": image", ": not an image", ": cannot", ": image file"):
        if key in r:
            return r[r.index(key) + 2:]
    return r


def evaluate(results: dict[str, tuple[list[Cue], str | None, str | None]],
             truth: dict[str, list[tuple[str, str]]], label_threshold: float = 0.8) -> SignEvaluation:
    """Score parse results (image → (cues, skipped, error)) against annotations.

    Every annotated image counts; an image with no result counts as failed with no cues."""
    scores, failed, skipped = [], {}, {}
    for image, cues_truth in truth.items():
        cues, skip, err = results.get(image, ([], None, "no result"))
        if err:
            failed[image] = err
        elif skip:
            skipped[image] = skip
        scores.append(score_image(image, cues, cues_truth, label_threshold))
    return SignEvaluation(scores, failed, skipped)
