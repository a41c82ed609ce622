"""Input validation speed: a 5000-event sequence file, the campus graph file and a
street-grid graph file read and validated, and a config file loaded."""

from __future__ import annotations

import tempfile
from pathlib import Path

from benchmarks.common import median_ms
from signloc.graph.io_json import read_json, write_json
from signloc.graph.load import load_graph
from signloc.sequence import read_sequence, write_sequence
from signloc.sim.generate import street_grid

N_EVENTS = 5000


def _events(graph) -> list[dict]:
    node = next(iter(graph.nodes("place")))
    kinds = [
        {"type": "sign", "cues": [{"label": "Central Library", "directions": {"LEFT": 0.8, "straight left": 0.2}},
                                  {"label": "Toilets", "directions": {"RIGHT": 1.0}}],
         "gt": {"node": node, "heading": 0.4}},
        {"type": "action", "moves": ["STRAIGHT", "left", "UP"], "turn": 1.57, "t": 3.0},
        {"type": "odometry", "delta": [1.2, 0.0, 0.0, 0.05], "t": 3.5},
        {"type": "image", "path": "frames/000123.jpg"},
    ]
    return [kinds[i % len(kinds)] for i in range(N_EVENTS)]


def main(out_dir: Path) -> dict:
    campus = load_graph("campus")
    with tempfile.TemporaryDirectory() as tmp:
        seq = Path(tmp) / "s.jsonl"
        write_sequence(seq, _events(campus))
        seq_ms = median_ms(lambda: read_sequence(seq, campus), repeat=7)
        g_path = Path(tmp) / "campus.json"
        write_json(campus, g_path)
        campus_ms = median_ms(lambda: read_json(g_path), repeat=5)
        grid = street_grid(100, 100, places=100, seed=1)
        grid_path = Path(tmp) / "grid.json"
        write_json(grid, grid_path)
        grid_ms = median_ms(lambda: read_json(grid_path), repeat=3)
        cfg = Path(tmp) / "c.toml"
        cfg.write_text("[filter]\nsigma = 0.4\nparticles = 2000\n[signs]\n[graph]\ndefault = 'campus'\n")
        from signloc.config import load_config
        from signloc.localization.config import filter_params

        cfg_ms = median_ms(lambda: filter_params(load_config(cfg).section("filter")), repeat=50)
    res = {"sequence_events": N_EVENTS, "sequence_read_ms_median": seq_ms,
           "sequence_us_per_event": seq_ms * 1e3 / N_EVENTS,
           "campus_graph_nodes": len(campus), "campus_graph_read_ms_median": campus_ms,
           "grid_graph_nodes": len(grid), "grid_graph_read_ms_median": grid_ms,
           "config_load_and_filter_params_ms_median": cfg_ms}
    print(res)
    return res
