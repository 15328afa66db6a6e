"""Every topic and service name of ham_rc, in one place.

Topic names are absolute so that nodes can be started anywhere; service names are relative
to the supervisor node (``/supervisor/start`` for a supervisor named ``supervisor``).
"""

from __future__ import annotations

__all__ = [
    "CLOCK",
    "FEEDFORWARD",
    "JOINT_STATES",
    "LEARNER_NODE",
    "PERIOD_REPORT",
    "PERIOD_RESULT",
    "PLAN",
    "PLANT_EVENTS",
    "PLANT_NODE",
    "PROJECT_TOPICS",
    "ROBOT_DESCRIPTION",
    "SRV_FREEZE",
    "SRV_RESET",
    "SRV_START",
    "SRV_STATUS",
    "SRV_STOP",
    "SUPERVISOR_NODE",
    "SUPERVISOR_STATE",
    "ack_topic",
]

PLANT_NODE = "plant"
LEARNER_NODE = "learner"
SUPERVISOR_NODE = "supervisor"

#: sensor_msgs/JointState, plant → all, one per sample (position q, velocity q̇, effort u).
JOINT_STATES = "/joint_states"
#: rosgraph_msgs/Clock, plant → all, in sim time only.
CLOCK = "/clock"
#: std_msgs/String, plant → all (reliable, transient local, as robot_state_publisher): the
#: URDF of the simulated arm, so that Foxglove or RViz draw it from /joint_states.
ROBOT_DESCRIPTION = "/robot_description"
#: ham_rc_msgs/Feedforward, learner → plant: the feed-forward ū of one period.
FEEDFORWARD = "/ham_rc/feedforward"
#: ham_rc_msgs/PlantEvent, plant → learner, supervisor: period started, rest ended, input
#: rejected or clipped, watchdog.
PLANT_EVENTS = "/ham_rc/plant_events"
#: ham_rc_msgs/PeriodPlan, supervisor → learner: what the next period applies.
PLAN = "/ham_rc/plan"
#: ham_rc_msgs/PeriodResult, learner → supervisor: cost and completeness of a period.
PERIOD_RESULT = "/ham_rc/period_result"
#: ham_rc_msgs/PeriodReport, supervisor → all: one row of periods.csv per period.
PERIOD_REPORT = "/ham_rc/period_report"
#: ham_rc_msgs/SupervisorState, supervisor → all (latched): idle/running/stopped/....
SUPERVISOR_STATE = "/ham_rc/supervisor_state"


def ack_topic(consumer: str) -> str:
    """Return the std_msgs/UInt64 topic on which ``consumer`` acknowledges samples (sim time).

    The value is the number of consecutive samples received so far (the next index expected).
    """
    if not consumer or not consumer.replace("_", "").isalnum():
        raise ValueError(f"consumer name must be alphanumeric (with _), got {consumer!r}")
    return f"/ham_rc/ack/{consumer}"


# Services of the supervisor (std_srvs), relative to the node.
SRV_START = "~/start"  # std_srvs/Trigger: start, or resume after stop
SRV_STOP = "~/stop"  # std_srvs/Trigger: no new period after the current one
SRV_RESET = "~/reset"  # std_srvs/Trigger: back to Step 0 at the next period
SRV_FREEZE = "~/freeze"  # std_srvs/SetBool: true freezes learning, false resumes it
SRV_STATUS = "~/status"  # std_srvs/Trigger: state as JSON in the message

#: Topics a recorder records by default.
PROJECT_TOPICS = (
    JOINT_STATES,
    CLOCK,
    FEEDFORWARD,
    PLANT_EVENTS,
    PLAN,
    PERIOD_RESULT,
    PERIOD_REPORT,
    SUPERVISOR_STATE,
    ROBOT_DESCRIPTION,
    "/parameter_events",
)
