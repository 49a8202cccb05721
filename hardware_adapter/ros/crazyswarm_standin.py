#!/usr/bin/python3
"""A stand-in for crazyswarm_server (ROS1, rospy; run with Debian's /usr/bin/python3).

Simulates Crazyflies with simple dynamics (a first-order lag toward the streamed setpoint or the
high-level takeoff/land target) and speaks Crazyswarm's interface:
  publishes /tf (world -> cfN) at 100 Hz,
  subscribes /cfN/cmd_position (crazyswarm/Position, yaw in degrees),
  serves /cfN/takeoff, /cfN/land (crazyswarm/Takeoff, Land), /cfN/notify_setpoints_stop
  (crazyswarm/NotifySetpointsStop) and /emergency (std_srvs/Empty).
Like the firmware it ignores high-level commands while streaming (until notify_setpoints_stop),
and ignores setpoints after an emergency.

    crazyswarm_standin.py --drones cf1:x:y,cf2:x:y,... --summary out.json [--control FILE]

The control file (tests): a line "freeze" stops publishing /tf, "run" resumes. On SIGINT or
SIGTERM a JSON summary is written: per drone the setpoint count and times, the services called in
order, the final position; the closest pair of flying drones.
"""
import argparse
import io
import json
import math
import os
import struct
import threading
import time

import genpy
import rospy
from geometry_msgs.msg import TransformStamped
from std_srvs.srv import Empty, EmptyResponse
from tf2_msgs.msg import TFMessage


class Position(genpy.Message):
    _md5sum = "fb9bb23ad995963ed72488318d105adf"
    _type = "crazyswarm/Position"
    _has_header = True
    _full_text = ("Header header\nfloat32 x\nfloat32 y\nfloat32 z\nfloat32 yaw\n\n" + "=" * 80 +
                  "\nMSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n")
    __slots__ = ["header", "x", "y", "z", "yaw"]
    _slot_types = ["std_msgs/Header", "float32", "float32", "float32", "float32"]

    def __init__(self, *args, **kwds):
        super().__init__(*args, **kwds)
        from std_msgs.msg import Header
        if getattr(self, "header", None) is None:
            self.header = Header()
        for k in ("x", "y", "z", "yaw"):
            if getattr(self, k, None) is None:
                setattr(self, k, 0.0)

    def serialize(self, buff):
        h = self.header
        fid = h.frame_id.encode()
        buff.write(struct.pack("<3I", h.seq, h.stamp.secs, h.stamp.nsecs))
        buff.write(struct.pack("<I", len(fid)) + fid)
        buff.write(struct.pack("<4f", self.x, self.y, self.z, self.yaw))

    def deserialize(self, data):
        from std_msgs.msg import Header
        self.header = Header()
        seq, secs, nsecs = struct.unpack_from("<3I", data, 0)
        (n,) = struct.unpack_from("<I", data, 12)
        self.header.seq = seq
        self.header.stamp = rospy.Time(secs, nsecs)
        self.header.frame_id = data[16:16 + n].decode()
        self.x, self.y, self.z, self.yaw = struct.unpack_from("<4f", data, 16 + n)
        return self


def _request_class(name, md5, fmt, fields):
    def __init__(self, *args, **kwds):
        genpy.Message.__init__(self, *args, **kwds)
        for f in fields:
            if getattr(self, f, None) is None:
                setattr(self, f, 0)

    def serialize(self, buff):
        vals = []
        for f in fields:
            v = getattr(self, f)
            if isinstance(v, rospy.Duration):
                vals += [v.secs, v.nsecs]
            else:
                vals.append(v)
        buff.write(struct.pack(fmt, *vals))

    def deserialize(self, data):
        vals = list(struct.unpack_from(fmt, data, 0))
        for f in fields:
            if f == "duration":
                setattr(self, f, rospy.Duration(vals.pop(0), vals.pop(0)))
            else:
                setattr(self, f, vals.pop(0))
        return self

    return type(name, (genpy.Message,), {
        "_md5sum": md5, "_type": "crazyswarm/" + name, "_has_header": False, "_full_text": "",
        "__slots__": list(fields), "_slot_types": ["x"] * len(fields), "__init__": __init__,
        "serialize": serialize, "deserialize": deserialize})


class _EmptyResponse(genpy.Message):
    _md5sum = "d41d8cd98f00b204e9800998ecf8427e"
    _type = "crazyswarm/EmptyResponse"
    _has_header = False
    _full_text = ""
    __slots__ = []
    _slot_types = []

    def serialize(self, buff):
        pass

    def deserialize(self, data):
        return self


def _service(name, md5, request):
    return type(name, (object,), {"_type": "crazyswarm/" + name, "_md5sum": md5,
                                  "_request_class": request, "_response_class": _EmptyResponse})


HL_MD5 = "b665b6c83a196e4774268cc26329b159"
STOP_MD5 = "5e1e40fcf516d3883bc228627d3e1e43"
Takeoff = _service("Takeoff", HL_MD5,
                   _request_class("TakeoffRequest", HL_MD5, "<Bf2i", ["groupMask", "height", "duration"]))
Land = _service("Land", HL_MD5,
                _request_class("LandRequest", HL_MD5, "<Bf2i", ["groupMask", "height", "duration"]))
NotifySetpointsStop = _service(
    "NotifySetpointsStop", STOP_MD5,
    _request_class("NotifySetpointsStopRequest", STOP_MD5, "<BI", ["groupMask", "remainValidMillisecs"]))


class Drone:
    def __init__(self, name, x, y):
        self.name = name
        self.p = [x, y, 0.0]
        self.target = [x, y, 0.0]
        self.yaw = 0.0
        self.streaming = False
        self.motors = True
        self.setpoint_times = []
        self.events = []  # services in order, with time


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--drones", required=True)
    ap.add_argument("--summary", required=True)
    ap.add_argument("--control", default="")
    ap.add_argument("--tau", type=float, default=0.15)
    args = ap.parse_args(rospy.myargv()[1:])

    drones = {}
    for spec in args.drones.split(","):
        name, x, y = spec.split(":")
        drones[name] = Drone(name, float(x), float(y))
    lock = threading.Lock()
    state = {"min_pair": 1e9, "emergency": False, "frozen": False, "tf_published": 0}

    rospy.init_node("crazyswarm_server", disable_signals=False)
    tf_pub = rospy.Publisher("/tf", TFMessage, queue_size=10, tcp_nodelay=True)

    def on_cmd(d):
        def cb(msg):
            with lock:
                if not d.motors:
                    return
                d.streaming = True
                d.target = [msg.x, msg.y, msg.z]
                d.yaw = math.radians(msg.yaw)
                d.setpoint_times.append(time.monotonic())
        return cb

    def high_level(d, kind):
        def handler(req):
            with lock:
                d.events.append([kind, time.monotonic()])
                if kind == "notify_setpoints_stop":
                    d.streaming = False
                elif not d.streaming and d.motors:  # the firmware's rule
                    d.target = [d.p[0], d.p[1], req.height if kind == "takeoff" else 0.0]
                else:
                    d.events.append(["ignored_" + kind, time.monotonic()])
            return _EmptyResponse()
        return handler

    subs, srvs = [], []
    for d in drones.values():
        subs.append(rospy.Subscriber("/%s/cmd_position" % d.name, Position, on_cmd(d), tcp_nodelay=True))
        srvs.append(rospy.Service("/%s/takeoff" % d.name, Takeoff, high_level(d, "takeoff")))
        srvs.append(rospy.Service("/%s/land" % d.name, Land, high_level(d, "land")))
        srvs.append(rospy.Service("/%s/notify_setpoints_stop" % d.name, NotifySetpointsStop,
                                  high_level(d, "notify_setpoints_stop")))

    def on_emergency(_req):
        with lock:
            state["emergency"] = True
            for d in drones.values():
                d.motors = False
                d.p[2] = 0.0
                d.events.append(["emergency", time.monotonic()])
        return EmptyResponse()

    srvs.append(rospy.Service("/emergency", Empty, on_emergency))

    def write_summary():
        with lock:
            out = {"min_pair_flying": state["min_pair"],
                   "min_pair_at": state.get("min_pair_at"), "emergency": state["emergency"],
                   "tf_published": state["tf_published"], "drones": {}}
            for d in drones.values():
                out["drones"][d.name] = {
                    "setpoints": len(d.setpoint_times),
                    "setpoint_times": d.setpoint_times,
                    "events": d.events,
                    "final": d.p,
                    "streaming": d.streaming,
                }
        tmp = args.summary + ".tmp"
        with open(tmp, "w") as f:
            json.dump(out, f)
        os.replace(tmp, args.summary)

    rospy.on_shutdown(write_summary)
    dt = 0.01
    rate = rospy.Rate(100)
    last_summary = time.monotonic()
    while not rospy.is_shutdown():
        if args.control and os.path.exists(args.control):
            with open(args.control) as f:
                cmd = f.read().strip()
            state["frozen"] = cmd == "freeze"
        msg = TFMessage()
        now = rospy.Time.now()
        with lock:
            a = 1.0 - math.exp(-dt / args.tau)
            for d in drones.values():
                if d.motors:
                    for k in range(3):
                        d.p[k] += a * (d.target[k] - d.p[k])
                t = TransformStamped()
                t.header.stamp = now
                t.header.frame_id = "world"
                t.child_frame_id = d.name
                t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = d.p
                t.transform.rotation.z = math.sin(d.yaw / 2)
                t.transform.rotation.w = math.cos(d.yaw / 2)
                msg.transforms.append(t)
            flying = [d for d in drones.values() if d.p[2] > 0.1]
            for i in range(len(flying)):
                for j in range(i + 1, len(flying)):
                    dist = math.hypot(flying[i].p[0] - flying[j].p[0], flying[i].p[1] - flying[j].p[1])
                    if dist < state["min_pair"]:
                        # Where and when: what a failed separation check needs to be understood.
                        state["min_pair"] = dist
                        state["min_pair_at"] = {
                            "t": time.monotonic(), flying[i].name: list(flying[i].p),
                            flying[j].name: list(flying[j].p)}
        if not state["frozen"]:
            tf_pub.publish(msg)
            state["tf_published"] += 1
        if time.monotonic() - last_summary > 0.5:
            write_summary()
            last_summary = time.monotonic()
        try:
            rate.sleep()
        except rospy.ROSInterruptException:
            break
    write_summary()


if __name__ == "__main__":
    main()
