"""PP's motion: pieces, path shape, velocity profile, the table, tracking, the Navigator.

Imports :mod:`cams.config`, :mod:`cams.world` and :mod:`cams.planning`.
"""
