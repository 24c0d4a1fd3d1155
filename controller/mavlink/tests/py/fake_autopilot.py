"""A fake autopilot over loopback UDP for tests/fake_autopilot.rs.

Usage: fake_autopilot.py LINK_PORT PROFILE SCENARIO_JSON
Sends HEARTBEAT, LOCAL_POSITION_NED, ATTITUDE at 50 Hz and TIMESYNC requests to the
link at 127.0.0.1:LINK_PORT, answers the link's TIMESYNC requests on a clock that is
CLOCK_MONOTONIC + 7 s, and checks what comes back against expect.py. Exit 0 when all
expected messages arrived and matched, 2 on the first mismatch, 1 on timeout.
"""
import json
import math
import os
import socket
import sys
import time

sys.path.insert(0, os.path.dirname(__file__))
from expect import Scene, close  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

OFFSET_NS = 7_000_000_000
P_NED = [1.5, -0.5, -2.0]
ATT = [0.06, -0.04, 1.1]
CUSTOM_MODE = 4


def fail(code, text):
    print(text)
    sys.exit(code)


def main():
    port, profile, sc = int(sys.argv[1]), sys.argv[2], json.loads(sys.argv[3])
    scene = Scene(sc["p_tc"], sc["angles_c"], sc["land"], sc["t_bc"], P_NED, ATT, sc["size"])
    exp_lt = scene.landing_target(profile)
    p_v, ang_v, _ = scene.vision_pose()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.005)
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    rx = mavlink2.MAVLink(None)
    autopilot = mavlink2.MAV_AUTOPILOT_PX4 if profile == "px4" else mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA
    link = ("127.0.0.1", port)

    def send(msg):
        sock.sendto(msg.pack(mav), link)

    state = {"hb": 0, "ts_reply": 0, "answered": 0, "lt": 0, "vpe": 0}
    my_ts1 = None
    last_state = last_req = 0.0
    first_answer = None
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        now = time.monotonic()
        if now - last_state >= 0.02:
            last_state = now
            boot_ms = int(now * 1000) & 0xFFFFFFFF
            send(mav.heartbeat_encode(mavlink2.MAV_TYPE_QUADROTOR, autopilot,
                                      mavlink2.MAV_MODE_FLAG_SAFETY_ARMED | mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                      CUSTOM_MODE, mavlink2.MAV_STATE_ACTIVE))
            send(mav.local_position_ned_encode(boot_ms, *P_NED, 0.0, 0.0, 0.0))
            send(mav.attitude_encode(boot_ms, *ATT, 0.0, 0.0, 0.0))
        if state["ts_reply"] == 0 and now - last_req >= 0.25:
            last_req = now
            my_ts1 = time.monotonic_ns() + OFFSET_NS
            send(mav.timesync_encode(0, my_ts1))
        try:
            data, _ = sock.recvfrom(2048)
        except socket.timeout:
            data = b""
        for m in rx.parse_buffer(data) or []:
            if m.get_srcSystem() != 1 or m.get_srcComponent() != 197:
                fail(2, f"{m.get_type()} from {m.get_srcSystem()}/{m.get_srcComponent()}")
            t = m.get_type()
            errors = []
            if t == "HEARTBEAT":
                close([m.type, m.autopilot], [mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID],
                      0, "HEARTBEAT", errors)
                state["hb"] += 1
            elif t == "TIMESYNC" and m.tc1 == 0:
                send(mav.timesync_encode(time.monotonic_ns() + OFFSET_NS, m.ts1))
                state["answered"] += 1
                first_answer = first_answer or time.monotonic()
            elif t == "TIMESYNC":
                if m.ts1 != my_ts1:
                    errors.append(f"TIMESYNC reply ts1 {m.ts1} does not echo {my_ts1}")
                # The link's clock is CLOCK_MONOTONIC too: its tc1 is between our send and now.
                if not (my_ts1 - OFFSET_NS <= m.tc1 <= time.monotonic_ns()):
                    errors.append(f"TIMESYNC reply tc1 {m.tc1} is not the link's receive time")
                state["ts_reply"] += 1
            elif t == "LANDING_TARGET":
                close([m.frame, m.position_valid, m.type], [exp_lt["frame"], 1, 2], 0, "LANDING_TARGET enums", errors)
                close([m.x, m.y, m.z], exp_lt["xyz"], 1e-5, "LANDING_TARGET.xyz", errors)
                close(list(m.q), exp_lt["q"], 1e-5, "LANDING_TARGET.q", errors)
                close([m.angle_x, m.angle_y, m.distance], [exp_lt["angle_x"], exp_lt["angle_y"], exp_lt["distance"]],
                      1e-5, "LANDING_TARGET angles", errors)
                now_us = time.monotonic_ns() // 1000
                if not (now_us - 1_000_000 <= m.time_usec <= now_us):
                    errors.append(f"LANDING_TARGET.time_usec {m.time_usec} is not a recent capture (now {now_us})")
                state["lt"] += 1
            elif t == "VISION_POSITION_ESTIMATE":
                close([m.x, m.y, m.z], p_v, 1e-5, "VISION_POSITION_ESTIMATE.xyz", errors)
                close([m.roll, m.pitch, m.yaw], list(ang_v), 1e-5, "VISION_POSITION_ESTIMATE.rpy", errors)
                state["vpe"] += 1
            else:
                errors.append(f"unexpected {t}")
            if errors:
                fail(2, f"{profile}: " + "; ".join(errors))
        done = (state["hb"] and state["ts_reply"] and state["lt"] >= 3 and state["vpe"] >= 3
                and state["answered"] >= 1 and time.monotonic() - first_answer > 0.3)
        if done:
            print(f"{profile}: fake autopilot OK {state}")
            sys.exit(0)
    fail(1, f"{profile}: timed out, got {state}")


if __name__ == "__main__":
    main()
