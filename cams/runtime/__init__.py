"""The processes: robot node, mission control and its ledger, the launcher and its live view.

Imports every layer below; nothing below imports it.
"""
