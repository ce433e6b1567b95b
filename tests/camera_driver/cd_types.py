"""Hand-written Cyclone DDS types for the camera_driver tests beyond tests/interop/ros2_types.py
and tests/sim/sim_types.py: sensor_msgs/PointField and sensor_msgs/PointCloud2, written from
interfaces/ros2/sensor_msgs/msg/*.msg (verbatim Jazzy definitions), not from our generator."""

import sys
from dataclasses import dataclass, field
from pathlib import Path

_TESTS = Path(__file__).resolve().parents[1]
for sub in ("interop", "sim"):
    if str(_TESTS / sub) not in sys.path:
        sys.path.insert(0, str(_TESTS / sub))

from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl.types import sequence, uint8, uint32  # noqa: E402

import ros2_types as T  # noqa: E402,F401  (installs the uint8[] fast path)
from ros2_types import Header  # noqa: E402


@dataclass
class PointField(IdlStruct, typename="sensor_msgs::msg::dds_::PointField_"):
    name: str = ""
    offset: uint32 = 0
    datatype: uint8 = 0
    count: uint32 = 0


@dataclass
class PointCloud2(IdlStruct, typename="sensor_msgs::msg::dds_::PointCloud2_"):
    header: Header = field(default_factory=Header)
    height: uint32 = 0
    width: uint32 = 0
    fields: sequence[PointField] = field(default_factory=list)
    is_bigendian: bool = False
    point_step: uint32 = 0
    row_step: uint32 = 0
    data: sequence[uint8] = field(default_factory=bytes)
    is_dense: bool = False
