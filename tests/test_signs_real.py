"""The offline pipeline on real photos of wayfinding signs (../shared/data/signs)."""

from __future__ import annotations

import json

import pytest

from signloc.config import load_config
from signloc.graph.model import NavGraph
from signloc.signs.evaluation import score_image
from signloc.signs.pipeline import SignPipeline


@pytest.fixture(scope="module")
def real(shared_data):
    folder = shared_data / "signs" / "easyocr_examples"
    ann = json.loads((folder / "annotations.json").read_text(encoding="utf-8"))
    g = NavGraph()
    labels = [lab for k, v in ann.items() if not k.startswith("_") for lab in v["text labels"]]
    labels += ["Gare du Nord", "Opéra", "Musée d'Orsay", "Busan"]  # places not on these signs
    for i, lab in enumerate(labels):
        g.add_node(i, "place", (float(i), 0.0, 0.0), label=lab)
    cfg = load_config(None)
    cfg.set("sign_parser.plugin", "offline")
    return folder, ann, SignPipeline(cfg, g).prepare()


@pytest.mark.parametrize("image", ["french.jpg", "korean.png"])
def test_real_signposts(real, image):
    """Paris finger-post (5 blades, stroked arrows, pedestrian pictograms, a two-row label)
    and a Korean road sign: every destination with its direction."""
    folder, ann, pipe = real
    r = pipe.process(folder / image)
    truth = [(lab, d.upper()) for lab, d in ann[image]["text labels"].items()]
    s = score_image(image, r.cues, truth)
    assert s.exact, (s.errors, [(c.raw, c.directions) for c in r.cues])
    assert all(c.place is not None for c in r.cues)
