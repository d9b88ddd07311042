"""Files in: the schema loader, robot models, mission files, the behaviour registry, shipped data.

The lowest layer: it imports nothing else of CAMS.
"""
