"""After the fact and alone: the report and its figures, the motivation figure, ``cams plan``.

Imports every layer below, :mod:`cams.runtime` included (the ledger).
"""
