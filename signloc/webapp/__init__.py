"""NavGraphApp: edit navigation graphs and replay localization runs in the browser.

* `session` — the graph being edited: edits as patches with undo/redo, validation,
  atomic save (no lost updates);
* `plans` — floor-plan images under the graph (px/m or a venue's registration);
* `replay` — a localization run (sequence, results, particle summaries) for the viewer;
* `server` — the Starlette app and the uvicorn runner (imported only by `signloc edit/view`);
* `static/` — the single-page app (plain JavaScript, canvas rendering).

The HTTP API is documented in docs/navgraphapp.md.
"""
