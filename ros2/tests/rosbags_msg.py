"""Reads a CDR payload (hex) with rosbags (PyPI, not ours), its type gyrolat_msgs/msg/Latitude
as the package's own .msg file defines it, and prints the message as JSON.

    python rosbags_msg.py MSG_FILE HEX
"""
import json
import sys

from rosbags.typesys import Stores, get_typestore, get_types_from_msg


def main():
    path, payload = sys.argv[1], bytes.fromhex(sys.argv[2])
    types = get_typestore(Stores.ROS2_JAZZY)
    with open(path, encoding="utf-8") as f:
        types.register(get_types_from_msg(f.read(), "gyrolat_msgs/msg/Latitude"))
    m = types.deserialize_cdr(payload, "gyrolat_msgs/msg/Latitude")
    out = {
        "header": {
            "stamp": {"sec": m.header.stamp.sec, "nanosec": m.header.stamp.nanosec},
            "frame_id": m.header.frame_id,
        }
    }
    for name in m.__dataclass_fields__:
        if name != "header" and not name.startswith("__"):
            v = getattr(m, name)
            out[name] = v.item() if hasattr(v, "item") else v
    print(json.dumps(out))


if __name__ == "__main__":
    main()
