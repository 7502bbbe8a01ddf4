"""The GRIP-R ObjectNav loop (paper, Algorithm 1) on the Robot seam.

Contract between the loop and its callers (the evaluation harness, `grip sim episode`,
`grip run`, `grip hil --target`):

    episode = NavEpisode(robot, settings, goal="backpack",
                         symbolic=None,      # a SymbolicLayer; built from settings if None
                                             # (the service passes its kept one: goal nodes
                                             # in it start the episode as places to look)
                         grid=None,          # a SemanticGrid in the map frame (oracle-grid
                                             # variant); a fresh one if None
                         trace=None,         # a TraceWriter (JSON lines) or None
                         offload=None)       # async f(fn, *args): where heavy work runs
                                             # (None: inline, as SimRobot's VirtualClock
                                             # needs; the service passes run_in_executor)
    result = await episode.run()             # -> runtime.nav.result.EpisodeResult

The map frame is the robot's pose at start; the loop never sees ground truth. Success is the
robot's declaration; the evaluation judges it afterwards. Variants are settings, never forks:
nav.relay_policy, nav.explore_policy, nav.room_prior, nav.dynamic_replan,
introspection.enabled (see runtime/config.py NavConfig).
"""

from runtime.nav.episode import NavEpisode, warm_up  # noqa: E402
from runtime.nav.result import EpisodeResult  # noqa: E402
from runtime.nav.trace import TraceWriter  # noqa: E402

__all__ = ["NavEpisode", "EpisodeResult", "TraceWriter", "warm_up"]
