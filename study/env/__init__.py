"""Gymnasium environments for active pose selection, registered on import.

- ``posecal/PoseSelection-v0``: pick the next pose from a discrete candidate pool;
- ``posecal/ActivePose-v0``: command continuous joint angles, measured in MuJoCo;
- ``posecal/PoseSelection-v1``: v0 with per-candidate features, log-scale rewards, pool
  seeding and bring-your-own pools (what an agent can learn across pools);
- ``posecal/ActivePose-v1``: v0 with probe-pose features (the greedy probe as an action),
  log-scale rewards and end-of-episode facts on truncation too.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from study.env.active_pose import ActivePoseEnv
from study.env.active_pose_v1 import ActivePoseV1Env
from study.env.pose_selection import PoseSelectionEnv
from study.env.pose_selection_v1 import PoseSelectionV1Env

__all__ = ["ActivePoseEnv", "ActivePoseV1Env", "PoseSelectionEnv", "PoseSelectionV1Env"]

for _id, _entry in (("posecal/PoseSelection-v0", "study.env.pose_selection:PoseSelectionEnv"),
                    ("posecal/ActivePose-v0", "study.env.active_pose:ActivePoseEnv"),
                    ("posecal/PoseSelection-v1",
                     "study.env.pose_selection_v1:PoseSelectionV1Env"),
                    ("posecal/ActivePose-v1", "study.env.active_pose_v1:ActivePoseV1Env")):
    if _id not in registry:
        register(id=_id, entry_point=_entry)
