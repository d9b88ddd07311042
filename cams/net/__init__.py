"""The bus: message types and codec, the zenoh session and key expressions, the recording.

Imports only :mod:`cams.config`.
"""
