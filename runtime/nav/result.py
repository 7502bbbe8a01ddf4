"""EpisodeResult: what one ObjectNav episode reports about itself (robot-side only)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Optional

from runtime.types import Pose

# Why an episode ended.
END_DECLARED = "declared"          # the robot declared success and stopped
END_STEP_BUDGET = "step_budget"    # nav.max_steps primitives executed
END_TIME_BUDGET = "time_budget"    # nav.max_time_s of robot clock elapsed
END_GAVE_UP = "gave_up"            # nothing left to explore or try
END_CANCELLED = "cancelled"        # stopped from outside (shell, SIGTERM)
END_ERROR = "error"                # a robot / link failure it could not recover from
END_REASONS = (END_DECLARED, END_STEP_BUDGET, END_TIME_BUDGET, END_GAVE_UP, END_CANCELLED,
               END_ERROR)


@dataclass
class EpisodeResult:
    goal: str                              # the resolved label the robot searched for
    declared_success: bool
    end_reason: str                        # one of END_REASONS
    primitives: int                        # every primitive executed (rotations included)
    forward_primitives: int
    rotate_primitives: int
    duration_s: float                      # robot clock from start to end
    final_pose: Pose                       # the robot's own estimate, map frame
    goal_estimate: Optional[Pose] = None   # where it believes the goal is (map frame)
    chain: List[str] = field(default_factory=list)     # relay anchors visited, in order
    detail: str = ""                       # one line: why it ended
    wall_s: Dict[str, float] = field(default_factory=dict)  # CPU time per component
    steps: int = 0                         # loop iterations (decisions)
    # Added by the loop (runtime/nav/episode.py); robot-side figures for the evaluation.
    pose_sigma: float = 0.0                # PoseTracker's final sigma_xy (m)
    slips: int = 0                         # primitives whose gyro disagreed (slip caught)
    bumps: int = 0                         # blocked / stalled primitives
    dstar_repairs: int = 0                 # D* Lite plans repaired (not rebuilt) after a map change
    scan_matches: int = 0                  # accepted scan-match corrections
