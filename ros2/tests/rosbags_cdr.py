"""Serialises a sensor_msgs/msg/Imu with rosbags (PyPI; ROS 2 CDR in pure Python, not ours) and
prints the bytes in hex.

    python rosbags_cdr.py JSON

JSON is the message as serde writes gyrolat-ros2's `Imu`: its fields by their ROS 2 names.
"""
import json
import sys

import numpy as np
from rosbags.typesys import Stores, get_typestore


def main():
    v = json.loads(sys.argv[1])
    types = get_typestore(Stores.ROS2_JAZZY)
    t = types.types
    time_, header = t["builtin_interfaces/msg/Time"], t["std_msgs/msg/Header"]
    quaternion, vector3 = t["geometry_msgs/msg/Quaternion"], t["geometry_msgs/msg/Vector3"]
    imu = t["sensor_msgs/msg/Imu"]
    h = v["header"]
    msg = imu(
        header=header(stamp=time_(**h["stamp"]), frame_id=h["frame_id"]),
        orientation=quaternion(**v["orientation"]),
        orientation_covariance=np.array(v["orientation_covariance"], dtype=np.float64),
        angular_velocity=vector3(**v["angular_velocity"]),
        angular_velocity_covariance=np.array(v["angular_velocity_covariance"], dtype=np.float64),
        linear_acceleration=vector3(**v["linear_acceleration"]),
        linear_acceleration_covariance=np.array(
            v["linear_acceleration_covariance"], dtype=np.float64
        ),
    )
    print(bytes(types.serialize_cdr(msg, imu.__msgtype__)).hex())


if __name__ == "__main__":
    main()
