"""Hand-written Cyclone DDS types for the row inspection test, beyond tests/interop/ros2_types.py
(which this module imports and extends; that file is not changed): strawberry_interfaces
MappedBerry, BerryMap and the InspectRow action with its rosidl wrapper types, and
nav_msgs/Odometry (Jazzy) with geometry_msgs PoseWithCovariance / TwistWithCovariance.

Written by hand from interfaces/strawberry_interfaces/{msg,action}, never from the Rust
generator's output. Importing this module registers the types in ros2_types' lookup table.
"""

import sys
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from idl_helpers import ls as _ls, msg as _msg, register  # noqa: E402

from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl.types import array, float32, float64, int32, int8, sequence, uint8, uint32  # noqa: E402

from ros2_types import Header, Point, Pose, Time, UUID  # noqa: E402
from sim_types import Twist  # noqa: E402


_SI = "strawberry_interfaces::msg::dds_"
_RA = "strawberry_interfaces::action::dds_::InspectRow"


@dataclass
class MappedBerry(IdlStruct, typename=f"{_SI}::MappedBerry_"):
    STATE_PENDING = 0
    STATE_OUT_OF_REACH = 1
    STATE_INSPECTED = 2
    STATE_FAILED = 3
    STATE_SKIPPED = 4
    id: uint32 = 0
    class_id: uint8 = 0
    position: Point = _msg(Point)
    state: uint8 = 0
    reason: str = ""
    sightings: uint32 = 0
    accuracy: float32 = 0.0
    predicted_accuracy: float32 = 0.0
    brix: float32 = 0.0
    stop: int32 = 0


@dataclass
class BerryMap(IdlStruct, typename=f"{_SI}::BerryMap_"):
    header: Header = _msg(Header)
    berries: sequence[MappedBerry] = _ls()


@dataclass
class InspectRow_Goal(IdlStruct, typename=f"{_RA}_Goal_"):
    frame_id: str = ""
    start: Point = _msg(Point)
    end: Point = _msg(Point)
    method: uint8 = 0
    classes: sequence[uint8] = _ls()
    max_berries: uint32 = 0


@dataclass
class InspectRow_Result(IdlStruct, typename=f"{_RA}_Result_"):
    berries: sequence[MappedBerry] = _ls()
    stops: uint32 = 0
    revisits: uint32 = 0
    inspected: uint32 = 0
    failed: uint32 = 0
    report_path: str = ""
    message: str = ""


@dataclass
class InspectRow_Feedback(IdlStruct, typename=f"{_RA}_Feedback_"):
    stop_index: uint32 = 0
    stop_count: uint32 = 0
    phase: str = ""
    berries_done: uint32 = 0
    berries_found: uint32 = 0


@dataclass
class InspectRow_SendGoal_Request(IdlStruct, typename=f"{_RA}_SendGoal_Request_"):
    goal_id: UUID = _msg(UUID)
    goal: InspectRow_Goal = _msg(InspectRow_Goal)


@dataclass
class InspectRow_SendGoal_Response(IdlStruct, typename=f"{_RA}_SendGoal_Response_"):
    accepted: bool = False
    stamp: Time = _msg(Time)


@dataclass
class InspectRow_GetResult_Request(IdlStruct, typename=f"{_RA}_GetResult_Request_"):
    goal_id: UUID = _msg(UUID)


@dataclass
class InspectRow_GetResult_Response(IdlStruct, typename=f"{_RA}_GetResult_Response_"):
    status: int8 = 0
    result: InspectRow_Result = _msg(InspectRow_Result)


@dataclass
class InspectRow_FeedbackMessage(IdlStruct, typename=f"{_RA}_FeedbackMessage_"):
    goal_id: UUID = _msg(UUID)
    feedback: InspectRow_Feedback = _msg(InspectRow_Feedback)


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose = _msg(Pose)
    covariance: array[float64, 36] = _ls([0.0] * 36)


@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist = _msg(Twist)
    covariance: array[float64, 36] = _ls([0.0] * 36)


@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header = _msg(Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = _msg(PoseWithCovariance)
    twist: TwistWithCovariance = _msg(TwistWithCovariance)


register(globals(), __name__)
