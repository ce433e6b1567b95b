"""Hand-written Cyclone DDS (cyclonedds-python 11.0.1) types for the sim_node tests, beyond
those in tests/interop/ros2_types.py (which this module imports and extends; that file is
not changed).

Written by hand from the .msg/.action files under interfaces/ros2 (verbatim ROS 2 Jazzy
definitions), never from the Rust generator's output: rosgraph_msgs/Clock, tf2_msgs/TFMessage
(geometry_msgs Vector3/Transform/TransformStamped/Twist), sensor_msgs CompressedImage /
LaserScan / Range, trajectory_msgs (JointTrajectory, MultiDOFJointTrajectory and their points),
control_msgs JointTolerance / JointComponentTolerance and control_msgs/action/FollowJointTrajectory
with its rosidl action wrapper types (Jazzy's definition, multi-DOF fields included).

Importing this module registers the new types in ros2_types' lookup table (ROS_TYPES), so that
rospeer.ActionClient(peer, name, "control_msgs/action/FollowJointTrajectory") finds them.
"""

import sys
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from idl_helpers import ls as _ls, msg as _msg, register  # noqa: E402

from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl.types import float32, float64, int32, int8, sequence, uint8, uint16  # noqa: E402

from ros2_types import Duration, Header, Quaternion, Time, UUID  # noqa: E402


# ---------------------------------------------------------------------------------------------
# rosgraph_msgs


@dataclass
class Clock(IdlStruct, typename="rosgraph_msgs::msg::dds_::Clock_"):
    clock: Time = _msg(Time)


# ---------------------------------------------------------------------------------------------
# geometry_msgs / tf2_msgs


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Transform(IdlStruct, typename="geometry_msgs::msg::dds_::Transform_"):
    translation: Vector3 = _msg(Vector3)
    rotation: Quaternion = _msg(Quaternion)


@dataclass
class TransformStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TransformStamped_"):
    header: Header = _msg(Header)
    child_frame_id: str = ""
    transform: Transform = _msg(Transform)


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3 = _msg(Vector3)
    angular: Vector3 = _msg(Vector3)


@dataclass
class TFMessage(IdlStruct, typename="tf2_msgs::msg::dds_::TFMessage_"):
    transforms: sequence[TransformStamped] = _ls()


# ---------------------------------------------------------------------------------------------
# sensor_msgs


@dataclass
class CompressedImage(IdlStruct, typename="sensor_msgs::msg::dds_::CompressedImage_"):
    header: Header = _msg(Header)
    format: str = ""
    data: sequence[uint8] = field(default_factory=bytes)


@dataclass
class LaserScan(IdlStruct, typename="sensor_msgs::msg::dds_::LaserScan_"):
    header: Header = _msg(Header)
    angle_min: float32 = 0.0
    angle_max: float32 = 0.0
    angle_increment: float32 = 0.0
    time_increment: float32 = 0.0
    scan_time: float32 = 0.0
    range_min: float32 = 0.0
    range_max: float32 = 0.0
    ranges: sequence[float32] = _ls()
    intensities: sequence[float32] = _ls()


@dataclass
class Range(IdlStruct, typename="sensor_msgs::msg::dds_::Range_"):
    ULTRASOUND = 0
    INFRARED = 1
    header: Header = _msg(Header)
    radiation_type: uint8 = 0
    field_of_view: float32 = 0.0
    min_range: float32 = 0.0
    max_range: float32 = 0.0
    range: float32 = 0.0
    variance: float32 = 0.0


# ---------------------------------------------------------------------------------------------
# trajectory_msgs


@dataclass
class JointTrajectoryPoint(IdlStruct, typename="trajectory_msgs::msg::dds_::JointTrajectoryPoint_"):
    positions: sequence[float64] = _ls()
    velocities: sequence[float64] = _ls()
    accelerations: sequence[float64] = _ls()
    effort: sequence[float64] = _ls()
    time_from_start: Duration = _msg(Duration)


@dataclass
class JointTrajectory(IdlStruct, typename="trajectory_msgs::msg::dds_::JointTrajectory_"):
    header: Header = _msg(Header)
    joint_names: sequence[str] = _ls()
    points: sequence[JointTrajectoryPoint] = _ls()


@dataclass
class MultiDOFJointTrajectoryPoint(IdlStruct,
                                   typename="trajectory_msgs::msg::dds_::MultiDOFJointTrajectoryPoint_"):
    transforms: sequence[Transform] = _ls()
    velocities: sequence[Twist] = _ls()
    accelerations: sequence[Twist] = _ls()
    time_from_start: Duration = _msg(Duration)


@dataclass
class MultiDOFJointTrajectory(IdlStruct, typename="trajectory_msgs::msg::dds_::MultiDOFJointTrajectory_"):
    header: Header = _msg(Header)
    joint_names: sequence[str] = _ls()
    points: sequence[MultiDOFJointTrajectoryPoint] = _ls()


# ---------------------------------------------------------------------------------------------
# control_msgs


@dataclass
class JointTolerance(IdlStruct, typename="control_msgs::msg::dds_::JointTolerance_"):
    name: str = ""
    position: float64 = 0.0
    velocity: float64 = 0.0
    acceleration: float64 = 0.0


@dataclass
class JointComponentTolerance(IdlStruct, typename="control_msgs::msg::dds_::JointComponentTolerance_"):
    X_AXIS = 1
    Y_AXIS = 2
    Z_AXIS = 3
    TRANSLATION = 4
    ROTATION = 5
    joint_name: str = ""
    component: uint16 = 0
    position: float64 = 0.0
    velocity: float64 = 0.0
    acceleration: float64 = 0.0


_FJT = "control_msgs::action::dds_::FollowJointTrajectory"


@dataclass
class FollowJointTrajectory_Goal(IdlStruct, typename=f"{_FJT}_Goal_"):
    trajectory: JointTrajectory = _msg(JointTrajectory)
    multi_dof_trajectory: MultiDOFJointTrajectory = _msg(MultiDOFJointTrajectory)
    path_tolerance: sequence[JointTolerance] = _ls()
    component_path_tolerance: sequence[JointComponentTolerance] = _ls()
    goal_tolerance: sequence[JointTolerance] = _ls()
    component_goal_tolerance: sequence[JointComponentTolerance] = _ls()
    goal_time_tolerance: Duration = _msg(Duration)


@dataclass
class FollowJointTrajectory_Result(IdlStruct, typename=f"{_FJT}_Result_"):
    SUCCESSFUL = 0
    INVALID_GOAL = -1
    INVALID_JOINTS = -2
    OLD_HEADER_TIMESTAMP = -3
    PATH_TOLERANCE_VIOLATED = -4
    GOAL_TOLERANCE_VIOLATED = -5
    error_code: int32 = 0
    error_string: str = ""


@dataclass
class FollowJointTrajectory_Feedback(IdlStruct, typename=f"{_FJT}_Feedback_"):
    header: Header = _msg(Header)
    joint_names: sequence[str] = _ls()
    desired: JointTrajectoryPoint = _msg(JointTrajectoryPoint)
    actual: JointTrajectoryPoint = _msg(JointTrajectoryPoint)
    error: JointTrajectoryPoint = _msg(JointTrajectoryPoint)
    multi_dof_joint_names: sequence[str] = _ls()
    multi_dof_desired: MultiDOFJointTrajectoryPoint = _msg(MultiDOFJointTrajectoryPoint)
    multi_dof_actual: MultiDOFJointTrajectoryPoint = _msg(MultiDOFJointTrajectoryPoint)
    multi_dof_error: MultiDOFJointTrajectoryPoint = _msg(MultiDOFJointTrajectoryPoint)


@dataclass
class FollowJointTrajectory_SendGoal_Request(IdlStruct, typename=f"{_FJT}_SendGoal_Request_"):
    goal_id: UUID = _msg(UUID)
    goal: FollowJointTrajectory_Goal = _msg(FollowJointTrajectory_Goal)


@dataclass
class FollowJointTrajectory_SendGoal_Response(IdlStruct, typename=f"{_FJT}_SendGoal_Response_"):
    accepted: bool = False
    stamp: Time = _msg(Time)


@dataclass
class FollowJointTrajectory_GetResult_Request(IdlStruct, typename=f"{_FJT}_GetResult_Request_"):
    goal_id: UUID = _msg(UUID)


@dataclass
class FollowJointTrajectory_GetResult_Response(IdlStruct, typename=f"{_FJT}_GetResult_Response_"):
    status: int8 = 0
    result: FollowJointTrajectory_Result = _msg(FollowJointTrajectory_Result)


@dataclass
class FollowJointTrajectory_FeedbackMessage(IdlStruct, typename=f"{_FJT}_FeedbackMessage_"):
    goal_id: UUID = _msg(UUID)
    feedback: FollowJointTrajectory_Feedback = _msg(FollowJointTrajectory_Feedback)


# ---------------------------------------------------------------------------------------------
# Register in ros2_types' lookup table (by ROS name, e.g. "sensor_msgs/msg/LaserScan").

register(globals(), __name__)
