"""``signloc build-map VENUE.toml --out GRAPH.json [--plot DIR] [--summary FILE]``.

Floor plans + OpenStreetMap → one registered, stitched graph (docs/mapping.md). Prints a
summary: nodes/edges by kind per floor, registration IoU per floor, what was dropped and
why. Exit 0 when a graph was written (failed floors are listed), 2 when the manifest is
invalid or nothing could be built.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from signloc.errors import SignlocError


def add_parser(sub) -> None:
    p = sub.add_parser("build-map", help="floor plans + OSM → one navigation graph")
    p.add_argument("venue", help="the venue manifest (TOML, see docs/mapping.md)")
    p.add_argument("--out", required=True, help="graph file to write (.json, .json.gz, .graphml, .geojson)")
    p.add_argument("--plot", metavar="DIR", help="write overlay PNGs (floor graphs on their plans, "
                   "the stitched graph on the OSM footprints) into DIR")
    p.add_argument("--summary", metavar="FILE", help="also write the summary as JSON")
    from signloc.batch.options import add_batch_options

    add_batch_options(p)
    p.set_defaults(func=cmd_build_map)


def _fmt_counts(c: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(c.items())) or "-"


def cmd_build_map(args: argparse.Namespace) -> int:
    from signloc.atomic import check_not_input, check_writable, ensure_dir, write_text
    from signloc.batch.options import batch_from_args
    from signloc.batch.tasks import floor_map
    from signloc.graph.load import output_format, save_graph
    from signloc.mapping.venue import build_venue, load_venue

    out = Path(args.out)
    output_format(out)  # refuse an unknown extension or an unwritable path before building
    check_writable(out, what="graph")
    check_not_input(out, "graph", {"the venue file": args.venue})
    if args.summary:
        check_not_input(args.summary, "summary", {"the venue file": args.venue, "--out": out})
        check_writable(args.summary, what="summary")
    if args.plot:
        ensure_dir(args.plot, what="plot folder")
    venue = load_venue(args.venue)
    progress = not args.no_progress and sys.stderr.isatty()
    with batch_from_args(args) as batch:  # floors one unit each (docs/batch.md)
        result = build_venue(venue, progress=progress, map_fn=floor_map(batch))
    summary = result.summary()
    requested = sum(len(b.floors) for b in venue.buildings)
    built = sum(1 for f in result.floors if f.ok)
    _print_summary(venue, result, summary)
    if result.graph is None or (requested and not built):
        raise SignlocError(f"nothing could be built ({requested} floor(s) requested, none "
                           "built; see the summary above)", path=venue.path)
    save_graph(result.graph, out)
    if args.summary:
        write_text(args.summary, json.dumps(summary, indent=2, default=str) + "\n", what="summary")
    if args.plot:
        from signloc.mapping.plots import plot_build

        written = plot_build(result, Path(args.plot))
        for w in written:
            print(f"plot: {w}")
    s = result.graph.counts()["summary"]
    print(f"wrote {out}: {s['nodes']} nodes, {s['edges']} edges, {s['traversable']} traversable; "
          f"{built}/{requested} floors")
    return 0


def _print_summary(venue, result, summary: dict) -> None:
    print(f"venue: {venue.name} ({venue.path})")
    if result.osm_stats:
        o = result.osm_stats
        print(f"OSM: {o.get('file')} [{o.get('crs')}]: {_fmt_counts(o.get('nodes', {}))}; "
              f"{o.get('buildings', 0)} buildings, {o.get('entrances', 0)} entrances "
              f"({o.get('inferred_entrances', 0)} buildings joined at an inferred entrance)")
        if o.get("dropped_ways"):
            print("OSM ways left out: " + "; ".join(f"{k}: {v}" for k, v in o["dropped_ways"].items()))
    print("floors:")
    for f in result.floors:
        iou = f"IoU {f.iou:.3f}" if f.iou is not None else (
            (f.registration or {}).get("method", "not registered"))
        status = "ok" if f.ok else "FAILED"
        print(f"  {f.building}/{f.floor}: {status}, {iou}; nodes: {_fmt_counts(f.nodes)}; "
              f"edges: {_fmt_counts(f.edges)}")
        if not f.ok:
            print(f"    reason: {f.problem}")
            print(f"    where: {venue.path}: {f.key} ({f.file})")
    st = result.stitch
    if st:
        print(f"vertical links: {len(st.get('vertical', []))}; entrance links: "
              f"{sum(len(e['links']) for e in st.get('entrances', []))}; links between "
              f"buildings: {len(st.get('links', []))}")
    if result.dropped:
        print("dropped:")
        for d in result.dropped:
            print(f"  - {d}")
    if result.warnings:
        print("warnings:")
        for w in result.warnings:
            print(f"  - {w}")
    print("timings: " + ", ".join(f"{k} {v:.2f}s" for k, v in result.timings.items()))
