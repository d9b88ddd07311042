"""Foxglove for CAMS: a live WebSocket view of a running mission and MCAP export of a recording.

Both go through one :class:`~cams.tools.foxglove.channels.SceneWriter`, so the
live server and an exported file carry the same channels, in Foxglove's own
schemas where one fits (``Grid``, ``SceneUpdate``, ``FrameTransform``, ``Log``)
and as JSON with a JSON schema for the plottable series. Every timestamp is
simulated time.
"""
