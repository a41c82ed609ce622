"""Overhead of the vlm-http parser around the model: encoding, HTTP, parsing, cache.

Runs against the scripted chat-completions server of the tests on 127.0.0.1, so the
numbers are signloc's own cost per sign (a real VLM adds its inference time, ~2.5 s
per query in the paper). Prints medians; returns them as a dict.
"""

from __future__ import annotations

import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _median_ms(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1000)
    return statistics.median(times)


def main(out_dir: str | Path | None = None) -> dict:
    import cv2
    import numpy as np

    sys.path.insert(0, str(ROOT / "tests"))
    from chat_server import ChatServer, Reply  # noqa: E402
    from signloc_plugins.parsers.vlm_http import VlmHttpParser, parse_answer

    img = cv2.imread(str(ROOT.parent / "shared" / "data" / "signs" / "easyocr_examples" / "french.jpg"))
    crop = img[100:700, 50:650].copy() if img is not None else np.full((600, 600, 3), 127, np.uint8)
    good = json.dumps({"cues": [{"label": "Mairie du Ier", "direction": "LEFT"},
                                {"label": "Musée du LOUVRE", "direction": "RIGHT"}]})
    messy = [good, "Sure:\n```json\n" + good.replace("}]}", "},]}") + "\n```",
             good.replace('"', "'"), "The sign: " + good + " (done)"]
    labels = [f"Room {i}" for i in range(300)] + ["Mairie du Ier", "Musée du LOUVRE"]
    out: dict = {}
    with ChatServer() as server, tempfile.TemporaryDirectory() as tmp:
        server.set_contents(messy)

        def parser(**kw):
            return VlmHttpParser(base_url=server.url, model="bench", samples=5, cache_dir="",
                                 sleep=lambda s: None, **kw)

        p = parser()
        ctx = {"image_name": "french.jpg", "labels": labels}
        out["parse_n_ms"] = _median_ms(lambda: p.parse(crop, [], ctx), 20)

        server.refuse_n = Reply(400, {"error": {"message": "only one completion choice is allowed"}})
        q = parser(concurrency=4)
        out["parse_repeated_ms"] = _median_ms(lambda: q.parse(crop, [], ctx), 20)
        server.refuse_n = None

        c = VlmHttpParser(base_url=server.url, model="bench", samples=5, cache_dir=tmp, sleep=lambda s: None)
        c.parse(crop, [], ctx)
        before = len(server.requests)
        out["parse_cached_ms"] = _median_ms(lambda: c.parse(crop, [], ctx), 20)
        out["cached_requests"] = len(server.requests) - before

    texts = messy * 50
    t0 = time.perf_counter()
    for t in texts:
        parse_answer(t)
    out["parse_answer_us"] = (time.perf_counter() - t0) / len(texts) * 1e6

    print("vlm-http per sign, 5 samples, 600x600 PNG crop, 302 candidate labels (local scripted server):")
    print(f"  n=5 in one request   median {out['parse_n_ms']:.1f} ms")
    print(f"  5 repeated requests  median {out['parse_repeated_ms']:.1f} ms (concurrency 4)")
    print(f"  cache hit            median {out['parse_cached_ms']:.1f} ms, {out['cached_requests']} requests")
    print(f"  tolerant answer parsing      {out['parse_answer_us']:.0f} us per answer")
    if out_dir is not None:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        (Path(out_dir) / "bench_vlm.json").write_text(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
