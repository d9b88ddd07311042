"""The site and the body in it: terrain, site maps, energy, kinematics, sensing, feasibility.

Imports only :mod:`cams.config`.
"""
