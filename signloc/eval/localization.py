"""Localization metrics (docs/architecture.md §7), as in the paper's table.

At each sign with ground truth the estimate is correct if its node equals the ground-truth
node and its heading is within π/4. A sequence is localized at sign i of n if the estimates
are correct from sign i through the last; it fails if no such i exists. Reported: the i/n
of every sequence, the share localized by sign 1 and by sign 2, the success rate, and the
false-confidence rate: the share of signs whose estimate is wrong but ``converged: true``.
Sequences without ground truth are listed but left out of the rates; sign events without
a result line and result lines that belong to no sign event are counted and reported.
"""

from __future__ import annotations

import math
import os
from collections.abc import Collection, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from signloc.directions import wrap_angle
from signloc.errors import SignlocError

HEADING_TOL = math.pi / 4


@dataclass
class SequenceScore:
    name: str
    n: int  # signs with ground truth
    first: int | None  # 1-based sign from which every estimate is correct; None: failed
    correct: list[bool] = field(default_factory=list)
    confident: list[bool] = field(default_factory=list)  # the estimate said converged: true
    missing: int = 0  # sign events with ground truth but no result line
    extra: int = 0  # result lines for no sign event of the sequence

    @property
    def false_confident(self) -> int:
        """Signs whose estimate is wrong and converged."""
        return sum(1 for c, k in zip(self.correct, self.confident, strict=True) if k and not c)

    @property
    def label(self) -> str:
        if self.n == 0:
            return "no gt"
        return f"{self.first}/{self.n}" if self.first is not None else f"-/{self.n}"


def _same_node(a: Any, b: Any) -> bool:
    return a == b or str(a) == str(b)


def heading_ok(est: float, gt: float | None, tol: float = HEADING_TOL) -> bool:
    """Is an estimated heading within `tol` of the ground truth (None: not checked)."""
    if gt is None:
        return True
    return bool(abs(wrap_angle(est - gt)) <= tol + 1e-9)


def score_sequence(name: str, gts: Sequence[tuple[Any, float | None]],
                   estimates: Sequence[dict[str, Any] | None]) -> SequenceScore:
    """Score one sequence: ground truth (node, heading) and estimates per sign, in order."""
    correct = []
    confident = [bool(e is not None and e.get("converged")) for e in estimates]
    for (node, heading), est in zip(gts, estimates, strict=True):
        ok = est is not None and _same_node(est.get("node"), node)
        if est is not None and ok and heading is not None:
            h = est.get("heading")
            ok = h is not None and heading_ok(float(h), heading)
        correct.append(bool(ok))
    # the sign after the last wrong one, if that sign exists
    last_wrong = max((i for i, c in enumerate(correct) if not c), default=-1)
    first = last_wrong + 2 if last_wrong + 1 < len(correct) else None
    return SequenceScore(name, len(correct), first, correct, confident,
                         missing=sum(1 for e in estimates if e is None))


def summarize(scores: list[SequenceScore]) -> dict[str, Any]:
    """Share localized by sign 1 and 2, success rate, false-confidence rate and per-sequence
    i/n; sequences without ground truth (n = 0) are left out of the rates."""
    rated = [s for s in scores if s.n > 0]
    m = len(rated)
    by = lambda k: sum(1 for s in rated if s.first is not None and s.first <= k) / m if m else 0.0  # noqa: E731
    signs = sum(s.n for s in rated)
    return {
        "sequences": m,
        "localized_by_sign_1": by(1),
        "localized_by_sign_2": by(2),
        "success_rate": sum(1 for s in rated if s.first is not None) / m if m else 0.0,
        "signs": signs,
        "false_confidence_rate": sum(s.false_confident for s in rated) / signs if signs else 0.0,
        "without_ground_truth": [s.name for s in scores if s.n == 0],
        "missing_results": {s.name: s.missing for s in scores if s.missing},
        "extra_results": {s.name: s.extra for s in scores if s.extra},
        "per_sequence": {s.name: s.label for s in rated},
        "correct": {s.name: s.correct for s in rated},
    }


def evaluate_dirs(sequences: str | os.PathLike[str], results: str | os.PathLike[str],
                  skip: Collection[str] = ()) -> list[SequenceScore]:
    """Score every ``*.jsonl`` sequence in `sequences` against the same-named file in
    `results` (but the file names in `skip`: sequences that could not be localized)."""
    from signloc.batch.sequences import list_sequences
    from signloc.sequence import read_results, read_sequence

    rdir = Path(results)
    files = [f for f in list_sequences(sequences) if f.name not in skip]
    if not files:
        raise SignlocError("no sequence was localized, so none can be scored", path=rdir)
    if not rdir.is_dir():
        raise SignlocError("results folder not found", path=rdir)
    scores = []
    for f in files:
        events = read_sequence(f)
        rpath = rdir / f.name
        if not rpath.exists():
            raise SignlocError(f"no result file for sequence {f.name}", path=rpath)
        by_event = {r["event"]: r for r in read_results(rpath)}
        gts, ests = [], []
        signs = {ev.index for ev in events if ev.type in ("sign", "image")}
        for ev in events:
            if ev.type in ("sign", "image") and ev.gt is not None:
                gts.append((ev.gt.node, ev.gt.heading))
                ests.append(by_event.get(ev.index))
        sc = score_sequence(f.stem, gts, ests)
        sc.extra = sum(1 for k in by_event if k not in signs)
        scores.append(sc)
    return scores


def unmatched_results(sequences: str | os.PathLike[str], results: str | os.PathLike[str]) -> list[str]:
    """Result files (``*.jsonl`` in `results`) with no same-named sequence: not rated."""
    names = {f.name for f in Path(sequences).glob("*.jsonl")}
    return sorted(f.name for f in Path(results).glob("*.jsonl") if f.name not in names)


def format_table(scores: list[SequenceScore], per_row: int = 10) -> str:
    """The paper's table: i/n per sequence (rows of `per_row`), then the summary shares."""
    lines = []
    for k in range(0, len(scores), per_row):
        chunk = scores[k:k + per_row]
        w = max(8, *(len(s.name) for s in chunk)) + 1
        lines.append("".join(s.name.rjust(w) for s in chunk))
        lines.append("".join(s.label.rjust(w) for s in chunk))
        lines.append("")
    s = summarize(scores)
    if not s["sequences"]:  # 0 % would read as a result
        lines.append("sequences: 0 with ground truth: nothing to rate")
    else:
        lines.append(f"sequences: {s['sequences']}   localized by sign 1: {s['localized_by_sign_1']:.0%}   "
                     f"by sign 2: {s['localized_by_sign_2']:.0%}   success: {s['success_rate']:.0%}   "
                     f"false confidence: {s['false_confidence_rate']:.0%} of {s['signs']} signs "
                     "(wrong and converged)")
    if s["without_ground_truth"]:
        lines.append(f"left out (no ground truth): {', '.join(s['without_ground_truth'])}")
    for key, what in (("missing_results", "sign event(s) without a result line"),
                      ("extra_results", "result line(s) for no sign event")):
        if s[key]:
            lines.append(f"warning: {what}: " + ", ".join(f"{k} {v}" for k, v in s[key].items()))
    return "\n".join(lines)


def scores_json(scores: list[SequenceScore]) -> dict[str, Any]:
    out = summarize(scores)
    out["sequences_detail"] = [asdict(s) for s in scores]
    return out
