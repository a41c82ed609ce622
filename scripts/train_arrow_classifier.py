"""Train the arrow classifier of the offline sign parser (`signloc_plugins.parsers.offline.arrow_model`).

    python scripts/train_arrow_classifier.py [--train N] [--test N] [--epochs E] [--seed S] [--out FILE]

Renders glyph crops (`signloc.sim.arrow_crops`), turns each into the classifier's patch
(`arrow_model.glyph_patch`), trains a small MLP with numpy (Adam, cross-entropy, fixed
seed: the same command gives the same model) and writes it as ONNX (opset 13: Gemm, Relu,
Softmax), which OpenCV's dnn module runs. Prints the accuracy on held-out crops (another
seed). The committed model is the output of the defaults.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from signloc_plugins.parsers.offline.arrow_model import MODEL_PATH, NONE, PATCH, glyph_patch

from signloc.sim.arrow_crops import render_crops


def dataset(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(patches flattened (n, 2·PATCH²), labels (n,)) of `n` rendered crops."""
    crops = render_crops(n, seed=seed)
    x = np.stack([glyph_patch(c.grey.astype(np.float32), c.sub, c.x, c.y).ravel() for c in crops])
    return x.astype(np.float32), np.array([c.label for c in crops], np.int64)


def init(sizes: list[int], rng: np.random.Generator) -> list[np.ndarray]:
    params = []
    for a, b in zip(sizes[:-1], sizes[1:], strict=True):
        params += [rng.normal(0, np.sqrt(2.0 / a), (a, b)).astype(np.float32), np.zeros(b, np.float32)]
    return params


def forward(params: list[np.ndarray], x: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """Logits and the activations of each layer's input."""
    acts = [x]
    h = x
    for i in range(0, len(params), 2):
        h = h @ params[i] + params[i + 1]
        if i + 2 < len(params):
            h = np.maximum(h, 0.0)
            acts.append(h)
    return h, acts


def softmax(z: np.ndarray) -> np.ndarray:
    e = np.exp(z - z.max(axis=1, keepdims=True))
    return e / e.sum(axis=1, keepdims=True)


def grads(params: list[np.ndarray], x: np.ndarray, y: np.ndarray, decay: float) -> tuple[float, list[np.ndarray]]:
    logits, acts = forward(params, x)
    p = softmax(logits)
    loss = float(-np.log(p[np.arange(len(y)), y] + 1e-9).mean())
    d = p
    d[np.arange(len(y)), y] -= 1.0
    d /= len(y)
    out: list[np.ndarray] = [np.empty(0)] * len(params)
    for i in range(len(params) - 2, -1, -2):
        a = acts[i // 2]
        out[i] = a.T @ d + decay * params[i]
        out[i + 1] = d.sum(axis=0)
        if i > 0:
            d = (d @ params[i].T) * (a > 0)
    return loss, out


def train(x: np.ndarray, y: np.ndarray, hidden: list[int], epochs: int, seed: int,
          lr: float = 2e-3, batch: int = 128, decay: float = 1e-4) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    params = init([x.shape[1], *hidden, NONE + 1], rng)
    m = [np.zeros_like(p) for p in params]
    v = [np.zeros_like(p) for p in params]
    step = 0
    for ep in range(epochs):
        order = rng.permutation(len(y))
        losses = []
        rate = lr * (0.5 * (1 + np.cos(np.pi * ep / max(epochs, 1))))  # cosine schedule
        for s in range(0, len(y), batch):
            idx = order[s:s + batch]
            loss, g = grads(params, x[idx], y[idx], decay)
            losses.append(loss)
            step += 1
            for k, (p, gk) in enumerate(zip(params, g, strict=True)):
                m[k] = 0.9 * m[k] + 0.1 * gk
                v[k] = 0.999 * v[k] + 0.001 * gk * gk
                p -= rate * (m[k] / (1 - 0.9 ** step)) / (np.sqrt(v[k] / (1 - 0.999 ** step)) + 1e-8)
        print(f"epoch {ep + 1}/{epochs}: loss {np.mean(losses):.4f}", file=sys.stderr)
    return params


def to_onnx(params: list[np.ndarray], path: Path) -> None:
    """Write the MLP as an ONNX graph: x (N, 2·PATCH²) → probabilities (N, 9)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    nodes, inits = [], []
    h = "x"
    for i in range(0, len(params), 2):
        w, b = f"w{i // 2}", f"b{i // 2}"
        inits += [numpy_helper.from_array(params[i].astype(np.float32), w),
                  numpy_helper.from_array(params[i + 1].astype(np.float32), b)]
        out = f"h{i // 2}"
        nodes.append(helper.make_node("Gemm", [h, w, b], [out]))
        h = out
        if i + 2 < len(params):
            nodes.append(helper.make_node("Relu", [h], [h + "r"]))
            h = h + "r"
    nodes.append(helper.make_node("Softmax", [h], ["prob"], axis=1))
    graph = helper.make_graph(nodes, "arrow_classifier", [
        helper.make_tensor_value_info("x", TensorProto.FLOAT, ["n", 2 * PATCH * PATCH])],
        [helper.make_tensor_value_info("prob", TensorProto.FLOAT, ["n", NONE + 1])], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)],
                              producer_name="signloc scripts/train_arrow_classifier.py")
    model.ir_version = 8
    onnx.checker.check_model(model)
    path.write_bytes(model.SerializeToString())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--train", type=int, default=40000, help="rendered training crops")
    ap.add_argument("--test", type=int, default=4000, help="held-out crops (another seed)")
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--hidden", type=int, nargs="+", default=[96, 48])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=MODEL_PATH)
    args = ap.parse_args(argv)
    x, y = dataset(args.train, args.seed)
    params = train(x, y, args.hidden, args.epochs, args.seed)
    xt, yt = dataset(args.test, args.seed + 1000)
    pred = np.argmax(forward(params, xt)[0], axis=1)
    arrow = yt != NONE
    print(f"held-out accuracy {np.mean(pred == yt):.3f}; arrows: direction {np.mean(pred[arrow] == yt[arrow]):.3f}, "
          f"missed {np.mean(pred[arrow] == NONE):.3f}; non-arrows taken as arrows {np.mean(pred[~arrow] != NONE):.3f}")
    to_onnx(params, args.out)
    print(f"wrote {args.out} ({args.out.stat().st_size} bytes)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
