"""Decodes every frame the link sent with pymavlink and checks each field we set.

Usage: decode_check.py SCENARIO.json  (written by tests/pymavlink_decode.rs)
Exit 0 when all fields match, 1 with the list of mismatches otherwise.
"""
import json
import math
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
from expect import Scene, close  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

F32 = 2e-6  # relative-ish tolerance for values sent as f32 (metres/radians of order 1)


def timesync_targets(t):
    """TIMESYNC's target_system / target_component extensions (2023) are newer than some
    pymavlink releases' common.xml: read them from the raw payload (bytes 16, 17) then."""
    if hasattr(t, "target_system"):
        return [t.target_system, t.target_component]
    frame = bytes(t.get_msgbuf())
    payload = frame[10:10 + frame[1]]  # MAVLink 2: 10-byte header, then the (truncated) payload
    return [payload[16] if len(payload) > 16 else 0, payload[17] if len(payload) > 17 else 0]


def main():
    sc = json.load(open(sys.argv[1]))
    data = open(sc["frames"], "rb").read()
    mav = mavlink2.MAVLink(None)
    mav.robust_parsing = False
    msgs = mav.parse_buffer(data) or []
    errors = []
    by_type = {}
    for m in msgs:
        if m.get_header().incompat_flags != 0 or not isinstance(m, mavlink2.MAVLink_message):
            errors.append(f"{m.get_type()}: not a plain MAVLink 2 frame")
        if m.get_srcSystem() != sc["sys"] or m.get_srcComponent() != sc["comp"]:
            errors.append(f"{m.get_type()} from {m.get_srcSystem()}/{m.get_srcComponent()}")
        by_type.setdefault(m.get_type(), []).append(m)
    want = {"HEARTBEAT", "TIMESYNC", "LANDING_TARGET"}
    want.add("ODOMETRY" if sc["estimate_message"] == "odometry" else "VISION_POSITION_ESTIMATE")
    if sc.get("setpoint_t"):
        want.add("SET_POSITION_TARGET_LOCAL_NED")
    missing = want - set(by_type)
    if missing:
        errors.append(f"missing {sorted(missing)}; got {sorted(by_type)}")
    extra = set(by_type) - want
    if extra:
        errors.append(f"unexpected {sorted(extra)}")
    if sum(len(v) for v in by_type.values()) != len(msgs) or len(msgs) != sc["frame_count"]:
        errors.append(f"pymavlink decoded {len(msgs)} of {sc['frame_count']} frames")

    scene = Scene(sc["p_tc"], sc["angles_c"], sc["land"], sc["t_bc"], sc["p_ned"], sc["att"], sc["size"])

    for hb in by_type.get("HEARTBEAT", []):
        close([hb.type, hb.autopilot, hb.base_mode, hb.custom_mode, hb.system_status, hb.mavlink_version],
              [18, 8, 0, 0, 4, 3], 0, "HEARTBEAT", errors)

    answers = [t for t in by_type.get("TIMESYNC", []) if t.tc1 != 0]
    requests = [t for t in by_type.get("TIMESYNC", []) if t.tc1 == 0]
    if len(answers) != 1 or len(requests) != 1:
        errors.append(f"TIMESYNC: {len(answers)} answers, {len(requests)} requests")
    for t in answers:
        close([t.tc1, t.ts1] + timesync_targets(t), [sc["answer_tc1"], sc["answer_ts1"], 1, 1], 0,
              "TIMESYNC answer", errors)
    for t in requests:
        close([t.ts1] + timesync_targets(t), [sc["poll_ns"], 1, 1], 0, "TIMESYNC request", errors)

    exp = scene.landing_target(sc["profile"])
    for lt in by_type.get("LANDING_TARGET", []):
        close(lt.time_usec, sc["capture_us"], 0, "LANDING_TARGET.time_usec", errors)
        close([lt.frame, lt.position_valid, lt.type, lt.target_num], [exp["frame"], 1, 2, 0], 0,
              "LANDING_TARGET enums", errors)
        close([lt.x, lt.y, lt.z], exp["xyz"], 1e-5, "LANDING_TARGET.xyz", errors)
        close(list(lt.q), exp["q"], 1e-5, "LANDING_TARGET.q", errors)
        close([lt.angle_x, lt.angle_y, lt.distance], [exp["angle_x"], exp["angle_y"], exp["distance"]], 1e-5,
              "LANDING_TARGET angles/distance", errors)
        close([lt.size_x, lt.size_y], [exp["size_x"], exp["size_y"]], 1e-5, "LANDING_TARGET.size", errors)
        if not lt.distance > 0:
            errors.append("LANDING_TARGET.distance must be > 0")
        # ArduPilot uses xyz / distance as a unit vector: it must be one.
        if sc["profile"] == "ardupilot":
            close(math.sqrt(lt.x ** 2 + lt.y ** 2 + lt.z ** 2) / lt.distance, 1.0, 1e-5, "unit LOS", errors)

    p_v, ang_v, q_v = scene.vision_pose()
    cov = scene.vision_covariance(sc["sigma"])
    for vp in by_type.get("VISION_POSITION_ESTIMATE", []):
        close(vp.usec, sc["capture_us"], 0, "VISION_POSITION_ESTIMATE.usec", errors)
        close([vp.x, vp.y, vp.z], p_v, 1e-5, "VISION_POSITION_ESTIMATE.xyz", errors)
        close([vp.roll, vp.pitch, vp.yaw], list(ang_v), 1e-5, "VISION_POSITION_ESTIMATE.rpy", errors)
        close(list(vp.covariance), cov, 1e-6, "VISION_POSITION_ESTIMATE.covariance", errors)
        close(vp.reset_counter, 0, 0, "reset_counter", errors)
    for od in by_type.get("ODOMETRY", []):
        close(od.time_usec, sc["capture_us"], 0, "ODOMETRY.time_usec", errors)
        close([od.frame_id, od.child_frame_id, od.estimator_type, od.quality], [20, 12, 2, 0], 0, "ODOMETRY enums",
              errors)
        close([od.x, od.y, od.z], p_v, 1e-5, "ODOMETRY.xyz", errors)
        close(list(od.q), q_v, 1e-5, "ODOMETRY.q", errors)
        close(list(od.pose_covariance), cov, 1e-6, "ODOMETRY.pose_covariance", errors)
        if not all(math.isnan(v) for v in [od.vx, od.vy, od.vz, od.velocity_covariance[0]]):
            errors.append("ODOMETRY velocity must be NaN (unknown)")
    for sp in by_type.get("SET_POSITION_TARGET_LOCAL_NED", []):
        close([sp.coordinate_frame, sp.type_mask, sp.target_system, sp.target_component], [1, 3576, 1, 1], 0,
              "SET_POSITION_TARGET_LOCAL_NED enums", errors)
        close([sp.x, sp.y, sp.z], scene.setpoint_ned(sc["setpoint_t"]), 1e-5, "SET_POSITION_TARGET.xyz", errors)
        close(sp.time_boot_ms, sc["poll_ns"] // 1_000_000, 0, "SET_POSITION_TARGET.time_boot_ms", errors)

    if errors:
        print("\n".join(errors))
        sys.exit(1)
    print(f"{sc['profile']}: {len(msgs)} messages decoded, all fields match")


if __name__ == "__main__":
    main()
