"""The web dashboard: a Zenoh client of the fleet that serves a live page.

`view` folds bus messages into a view model (pure), `bridge` feeds it from the bus,
`app` serves it over HTTP and server-sent events, `server` runs it until a stop signal.
"""
