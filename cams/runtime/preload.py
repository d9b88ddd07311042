"""Loaded once by the forkserver of :mod:`cams.runtime.forkserver`, for every process it forks.

The imports of ``cams control``, ``cams robot``, ``cams host`` and ``cams router`` and the
planner's compiled kernels: what a cold start spends its first seconds on.
Importing this module warms the kernels; only the forkserver imports it.
"""

import cams.runtime.host
import cams.runtime.mission_control
import cams.runtime.robot_process
import cams.runtime.router  # noqa: F401
from cams.planning import warm_up

warm_up()
