"""Reads a gyrolat-ros2 topic with Eclipse Cyclone DDS (PyPI's cyclonedds, not ours), by the
ROS 2 type names, and prints each message as a JSON line on stdout.

    python cyclone_read.py TOPIC SECONDS [reliable|best_effort|stalled] [DEPTH]

TOPIC is the DDS name (rt/imu/data_raw; rt/diagnostics is read as a DiagnosticArray, each
status a JSON object with its key/values as one). The reader ends SECONDS after it starts. A `stalled`
reader is a reliable one that never takes a sample: its history fills and stays full. On
rt/gyrolat/latitude the type is gyrolat_msgs' Latitude and the reader is transient local, so
that it is given the last message published before it started.
"""
import json
import sys
import time
from dataclasses import dataclass

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int32, sequence, uint8, uint32
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Imu(IdlStruct, typename="sensor_msgs::msg::dds_::Imu_"):
    header: Header
    orientation: Quaternion
    orientation_covariance: array[float64, 9]
    angular_velocity: Vector3
    angular_velocity_covariance: array[float64, 9]
    linear_acceleration: Vector3
    linear_acceleration_covariance: array[float64, 9]


@dataclass
class Latitude(IdlStruct, typename="gyrolat_msgs::msg::dds_::Latitude_"):
    header: Header
    status: str
    latitude_deg: float64
    sigma_deg: float64
    sigma_floor_deg: float64
    converged_by: str
    heading_deg: float64
    heading_sigma_deg: float64
    positions: uint8
    advice: str


@dataclass
class KeyValue(IdlStruct, typename="diagnostic_msgs::msg::dds_::KeyValue_"):
    key: str
    value: str


@dataclass
class DiagnosticStatus(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticStatus_"):
    level: uint8
    name: str
    message: str
    hardware_id: str
    values: sequence[KeyValue]


@dataclass
class DiagnosticArray(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticArray_"):
    header: Header
    status: sequence[DiagnosticStatus]


def vec(v):
    return [v.x, v.y, v.z]


def main():
    name, seconds = sys.argv[1], float(sys.argv[2])
    kind = sys.argv[3] if len(sys.argv) > 3 else "reliable"
    latitude = name.endswith("gyrolat/latitude")
    diagnostics = name.endswith("/diagnostics")
    # A latched topic's reader keeps the last one, as a ROS 2 transient-local subscriber does.
    depth = int(sys.argv[4]) if len(sys.argv) > 4 else 1 if latitude else 1000
    reliability = (
        Policy.Reliability.BestEffort
        if kind == "best_effort"
        else Policy.Reliability.Reliable(duration(seconds=1))
    )
    policies = [reliability, Policy.History.KeepLast(depth)]
    if latitude:
        policies.append(Policy.Durability.TransientLocal)
    dp = DomainParticipant(0)
    kind_of = Latitude if latitude else DiagnosticArray if diagnostics else Imu
    reader = DataReader(dp, Topic(dp, name, kind_of), qos=Qos(*policies))
    print(json.dumps({"started": time.time()}), flush=True)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if kind == "stalled":
            time.sleep(0.1)
            continue
        for m in reader.take(N=depth):
            if diagnostics:
                stamp = m.header.stamp
                statuses = [
                    {
                        "level": s.level,
                        "name": s.name,
                        "message": s.message,
                        "hardware_id": s.hardware_id,
                        "values": {kv.key: kv.value for kv in s.values},
                    }
                    for s in m.status
                ]
                print(
                    json.dumps(
                        {"received": time.time(), "sec": stamp.sec, "nanosec": stamp.nanosec}
                        | {"status": statuses}
                    ),
                    flush=True,
                )
                continue
            if latitude:
                fields = {k: getattr(m, k) for k in Latitude.__annotations__ if k != "header"}
                # JSON has no NaN: a null value is null.
                fields = {k: None if v != v else v for k, v in fields.items()}
                stamp = m.header.stamp
                print(
                    json.dumps(
                        {"received": time.time(), "sec": stamp.sec, "nanosec": stamp.nanosec}
                        | {"frame_id": m.header.frame_id}
                        | fields
                    ),
                    flush=True,
                )
                continue
            q = m.orientation
            print(
                json.dumps(
                    {
                        "received": time.time(),
                        "sec": m.header.stamp.sec,
                        "nanosec": m.header.stamp.nanosec,
                        "frame_id": m.header.frame_id,
                        "orientation": [q.x, q.y, q.z, q.w],
                        "orientation_covariance": list(m.orientation_covariance),
                        "gyro": vec(m.angular_velocity),
                        "gyro_covariance": list(m.angular_velocity_covariance),
                        "accel": vec(m.linear_acceleration),
                        "accel_covariance": list(m.linear_acceleration_covariance),
                    }
                ),
                flush=True,
            )
        time.sleep(0.01)


if __name__ == "__main__":
    main()
