"""The live localization service (``signloc serve``): sessions of the particle filter
behind a small versioned HTTP API and a WebSocket stream (docs/robot-integration.md).

Modules: `settings` (the ``[service]`` table), `pose` (pose and covariance of a filter),
`frames` (the bounded image-parsing pool), `session` (events applied in timestamp order),
`store` (snapshots and journals on disk), `metrics` (Prometheus), `app` (the ASGI app),
`server` (uvicorn). Web libraries are imported only here, never by `import signloc`.
"""
