"""Decisions: Parker's ALLIANCE engine, the behaviour base class and the in-process team simulation.

Imports :mod:`cams.config` (and, for types only, the layers below it).
"""
