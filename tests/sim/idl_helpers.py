"""What the hand-written type modules of tests/sim share: the interop types on the path,
dataclass field defaults, and registration in ros2_types' lookup table (ROS_TYPES)."""

import sys
from dataclasses import field
from pathlib import Path

_INTEROP = Path(__file__).resolve().parents[1] / "interop"
if str(_INTEROP) not in sys.path:
    sys.path.insert(0, str(_INTEROP))

from cyclonedds.idl import IdlStruct  # noqa: E402

import ros2_types as T  # noqa: E402  (also installs the one-blob uint8[] fast path)


def ls(default=None):
    """A sequence or array field: empty, or a copy of `default`."""
    if default is None:
        return field(default_factory=list)
    return field(default_factory=lambda: list(default))


def msg(cls):
    """A nested message field, default-constructed."""
    return field(default_factory=cls)


def register(namespace, module_name):
    """Register every IdlStruct defined in module `module_name` (its `globals()`) by ROS name,
    e.g. "sensor_msgs/msg/LaserScan"."""
    for cls in list(namespace.values()):
        if isinstance(cls, type) and issubclass(cls, IdlStruct) and cls is not IdlStruct \
                and cls.__module__ == module_name:
            T.ROS_TYPES.setdefault(T.ros_type_name(cls), cls)
