"""The live localization service (``signloc serve``): sessions of the particle filter
behind a small versioned HTTP API and a WebSocket stream (docs/robot-integration.md).

Modules: `settings` (the ``[service]`` table), `spec` (a session's creation parameters),
`session` (a session: accept, apply, answer), `ordering` (its events in timestamp order),
`frameslot` (its frames: newest kept, the rest dropped and counted), `frames` (the bounded
image-parsing pool), `pose` (pose and covariance of a filter), `persist` (a session's
snapshot, journal entries and restore), `store` (snapshots and journals on disk), `warm`
(the filter caches all sessions share, warmed at start), `metrics` (Prometheus), `refused`
(the 4xx/5xx answers), `app` (the ASGI app), `server` (uvicorn), `process` (a service as a
child process). Web libraries are imported only here, never by `import signloc`.
"""
