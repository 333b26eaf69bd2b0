"""The live view of a run: a web page (canvas top-down map) and a Foxglove WebSocket server fed over zenoh.

A passive consumer: it reads the run's keys, never answers ticks and never declares
a liveliness token, so the world never waits for it. See docs/viewer.md.
"""
