"""Sign-understanding metrics (docs/architecture.md §7, the paper's Table I).

cue precision = correct parsed cues / parsed cues; cue recall = correct parsed cues /
annotated cues; sign accuracy = images whose parsed cue set equals the annotated set.
A parsed cue is correct when its label matches the annotated label (normalized fuzzy
match, ``label_threshold``) and its most probable direction is the annotated direction;
each annotated cue is matched at most once (best label score first). Labels are compared
in the forms of `signloc.signs.text.label_forms` (as written, without distances and times,
Latin-script part), so "Seoul" read from "서울 Seoul ← 56Km" is the annotated cue.

Every error has a kind (`ERROR_KINDS`): an annotated cue whose label was not read, read
with the wrong direction, read as a wrong label but the right direction (a misread), split
over several parsed cues or merged with another into one; a parsed cue with no annotated
match is spurious.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from signloc.directions import top_direction as top_direction  # re-exported
from signloc.labels import normalize, similarity
from signloc.signs.annotations import read_annotations as read_annotations  # re-exported
from signloc.signs.text import label_forms
from signloc.types import Cue

#: Error kinds, in the order tables list them.
ERROR_KINDS: tuple[str, ...] = ("label not read", "direction wrong", "label wrong", "split", "merged",
                                "spurious")
#: A parsed label this similar to an annotated one (but below the match threshold) is a misread.
MISREAD_SIMILARITY = 0.5


@dataclass
class ImageScore:
    image: str
    parsed: int
    annotated: int
    correct: int
    exact: bool
    errors: list[str] = field(default_factory=list)
    kinds: Counter = field(default_factory=Counter)


def label_score(parsed: Cue, truth_label: str) -> float:
    """How well a parsed cue's label (or its raw reading) matches an annotated label."""
    return max(similarity(a, b) for a in label_forms(parsed.label) + label_forms(parsed.raw or parsed.label)
               for b in label_forms(truth_label))


def _contains(outer: str, inner: str) -> bool:
    """Whether `inner`'s words appear in `outer` (normalized, fuzzy)."""
    from rapidfuzz import fuzz

    o, i = normalize(outer), normalize(inner)
    return bool(i) and len(i) < len(o) and fuzz.partial_ratio(o, i) >= 85.0


def score_image(image: str, parsed: list[Cue], truth: list[tuple[str, str]],
                label_threshold: float = 0.8) -> ImageScore:
    """Match parsed cues to annotated ones (one-to-one) and count the correct ones."""
    scores = [[label_score(c, lab) for lab, _d in truth] for c in parsed]
    pairs = sorted(((scores[i][j], i, j) for i in range(len(parsed)) for j in range(len(truth))
                    if scores[i][j] >= label_threshold), reverse=True)
    used_p: set[int] = set()
    used_t: set[int] = set()
    correct = 0
    errors: list[str] = []
    kinds: Counter = Counter()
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
            kinds["direction wrong"] += 1
    _classify_unmatched(parsed, truth, scores, used_p, used_t, errors, kinds)
    exact = correct == len(truth) == len(parsed)
    return ImageScore(image, len(parsed), len(truth), correct, exact, errors, kinds)


def _classify_unmatched(parsed: list[Cue], truth: list[tuple[str, str]], scores: list[list[float]],
                        used_p: set[int], used_t: set[int], errors: list[str], kinds: Counter) -> None:
    """Name the errors of the cues left unmatched: merged, split, misread, missed, spurious."""
    free_p = [i for i in range(len(parsed)) if i not in used_p]
    free_t = [j for j in range(len(truth)) if j not in used_t]
    for i in list(free_p):  # one parsed cue holding two or more annotated labels
        inside = [j for j in free_t if _contains(parsed[i].label, truth[j][0])]
        if len(inside) >= 2:
            errors.append(f"merged {', '.join(repr(truth[j][0]) for j in inside)} into {parsed[i].label!r}")
            kinds["merged"] += len(inside)
            free_p.remove(i)
            free_t = [j for j in free_t if j not in inside]
    for j in list(free_t):  # one annotated label read as several parsed cues
        parts = [i for i in free_p if _contains(truth[j][0], parsed[i].label)]
        if len(parts) >= 2:
            errors.append(f"split {truth[j][0]!r} into {', '.join(repr(parsed[i].label) for i in parts)}")
            kinds["split"] += 1
            free_t.remove(j)
            free_p = [i for i in free_p if i not in parts]
    for j in list(free_t):  # a misread label with the right direction
        cands = sorted(((scores[i][j], i) for i in free_p if scores[i][j] >= MISREAD_SIMILARITY
                        and top_direction(parsed[i]) == truth[j][1]), reverse=True)
        if cands:
            i = cands[0][1]
            errors.append(f"{truth[j][0]!r}: label read as {parsed[i].label!r}")
            kinds["label wrong"] += 1
            free_t.remove(j)
            free_p.remove(i)
    for i in free_p:
        errors.append(f"extra cue {parsed[i].label!r}")
        kinds["spurious"] += 1
    for j in free_t:
        errors.append(f"missed {truth[j][0]!r} ({truth[j][1]})")
        kinds["label not read"] += 1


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
    def error_kinds(self) -> dict[str, int]:
        """Errors over all images by kind (`ERROR_KINDS`, all present)."""
        total: Counter = Counter()
        for s in self.scores:
            total.update(s.kinds)
        return {k: int(total.get(k, 0)) for k in ERROR_KINDS}

    def details(self) -> list[str]:
        """One line per imperfect image: its counts and its errors."""
        return [f"{s.image}: {s.correct}/{s.annotated} correct, {s.parsed} parsed: " + "; ".join(s.errors)
                for s in self.scores if not s.exact and (s.annotated or s.parsed)]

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
                "parsed_cues": self.parsed, "annotated_cues": self.annotated, "correct_cues": self.correct,
                "errors": self.error_kinds}

    def table(self, name: str = "signloc") -> str:
        """A table like the paper's Table I, then why frames failed or were skipped."""
        rows = [("Method", "Cue precision", "Cue recall", "Sign accuracy", "Images"),
                (name, f"{self.cue_precision:.2f}", f"{self.cue_recall:.2f}", f"{self.sign_accuracy:.2f}",
                 str(len(self.scores)))]
        widths = [max(len(r[i]) for r in rows) for i in range(5)]
        lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
        lines.insert(1, "  ".join("-" * w for w in widths))
        lines.append(f"cues: {self.correct} correct of {self.parsed} parsed, {self.annotated} annotated")
        kinds = self.error_kinds
        if any(kinds.values()):
            lines.append("errors: " + ", ".join(f"{k} {n}" for k, n in kinds.items()))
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


def evaluate_folders(pipe: Any, sets: list[tuple[Any, Any]], label_threshold: float = 0.8,
                     progress: bool = False) -> tuple[SignEvaluation, dict[str, Any]]:
    """Run a `signloc.signs.pipeline.SignPipeline` over several annotated folders
    ((image folder, annotation file) pairs; image names must differ across folders) and
    score them together. Returns the evaluation and each image's `SignResult`."""
    from pathlib import Path

    from tqdm import tqdm

    truth: dict[str, list[tuple[str, str]]] = {}
    jobs = []
    for folder, ann_file in sets:
        for name, cues in read_annotations(ann_file).items():
            truth[name] = cues
            jobs.append(Path(folder) / name)
    runs = {}
    for path in tqdm(jobs, desc="signs", unit="image", disable=not progress):
        runs[path.name] = pipe.process(path)
    ev = evaluate({k: (r.cues, r.skipped, r.error) for k, r in runs.items()}, truth, label_threshold)
    return ev, runs
