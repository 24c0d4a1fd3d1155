"""Independent expectations for the link's messages, from first principles.

Pure Python (no numpy): the frames of CONVENTIONS.md and the team's mounting
agreement, written out again here so that the Rust code is checked against a
second implementation, not against itself.
"""
import math

R_TL = [[1, 0, 0], [0, -1, 0], [0, 0, -1]]  # also R_TV: the vision frame V


def matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def matvec(a, v):
    return [sum(a[i][k] * v[k] for k in range(3)) for i in range(3)]


def transpose(a):
    return [[a[j][i] for j in range(3)] for i in range(3)]


def rx(t):
    c, s = math.cos(t), math.sin(t)
    return [[1, 0, 0], [0, c, -s], [0, s, c]]


def ry(t):
    c, s = math.cos(t), math.sin(t)
    return [[c, 0, s], [0, 1, 0], [-s, 0, c]]


def rz(t):
    c, s = math.cos(t), math.sin(t)
    return [[c, -s, 0], [s, c, 0], [0, 0, 1]]


def r_tc_from_conventions(roll, pitch, yaw):
    """CONVENTIONS.md: R_TC = R_TL Rz(yaw) Ry(roll) Rx(pitch)."""
    return matmul(R_TL, matmul(rz(yaw), matmul(ry(roll), rx(pitch))))


def r_ned_frd(roll, pitch, yaw):
    """Aerospace ZYX, as MAVLink ATTITUDE defines it."""
    return matmul(rz(yaw), matmul(ry(pitch), rx(roll)))


def zyx_angles(r):
    """(roll, pitch, yaw) of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    return (math.atan2(r[2][1], r[2][2]), math.asin(-r[2][0]), math.atan2(r[1][0], r[0][0]))


def mat_to_quat(r):
    """(w, x, y, z) with w >= 0 (Shepperd's method)."""
    t = r[0][0] + r[1][1] + r[2][2]
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        q = [0.25 * s, (r[2][1] - r[1][2]) / s, (r[0][2] - r[2][0]) / s, (r[1][0] - r[0][1]) / s]
    elif r[0][0] > r[1][1] and r[0][0] > r[2][2]:
        s = math.sqrt(1.0 + r[0][0] - r[1][1] - r[2][2]) * 2
        q = [(r[2][1] - r[1][2]) / s, 0.25 * s, (r[0][1] + r[1][0]) / s, (r[0][2] + r[2][0]) / s]
    elif r[1][1] > r[2][2]:
        s = math.sqrt(1.0 + r[1][1] - r[0][0] - r[2][2]) * 2
        q = [(r[0][2] - r[2][0]) / s, (r[0][1] + r[1][0]) / s, 0.25 * s, (r[1][2] + r[2][1]) / s]
    else:
        s = math.sqrt(1.0 + r[2][2] - r[0][0] - r[1][1]) * 2
        q = [(r[1][0] - r[0][1]) / s, (r[0][2] + r[2][0]) / s, (r[1][2] + r[2][1]) / s, 0.25 * s]
    if q[0] < 0:
        q = [-c for c in q]
    return q


def sub(a, b):
    return [x - y for x, y in zip(a, b)]


def add(a, b):
    return [x + y for x, y in zip(a, b)]


def norm(v):
    return math.sqrt(sum(x * x for x in v))


class Scene:
    """One estimate (CONVENTIONS angles), one vehicle state, the configured geometry."""

    def __init__(self, p_tc, angles_c, land, t_bc, p_ned=None, att=None, size=None):
        self.p_tc, self.angles_c, self.land, self.t_bc = p_tc, angles_c, land, t_bc
        self.r_tc = r_tc_from_conventions(*angles_c)
        self.p_ned, self.att, self.size = p_ned, att, size
        # Camera axes: x = forward, y = right, z = down, so R_FRD,C = I and R_TB = R_TC.
        self.v_c = matvec(transpose(self.r_tc), sub(land, p_tc))
        self.v_b = add(self.v_c, t_bc)
        self.p_tb = sub(p_tc, matvec(self.r_tc, t_bc))

    def landing_target(self, profile):
        e = {
            "angle_x": math.atan2(self.v_c[0], self.v_c[2]),
            "angle_y": math.atan2(self.v_c[1], self.v_c[2]),
            "distance": norm(self.v_b),
            "position_valid": 1,
            "type": 2,  # LANDING_TARGET_TYPE_VISION_FIDUCIAL
        }
        if self.size:
            d = norm(self.v_c)
            e["size_x"] = 2 * math.atan(self.size[0] / 2 / d)
            e["size_y"] = 2 * math.atan(self.size[1] / 2 / d)
        if profile == "ardupilot":
            e["frame"] = 12  # MAV_FRAME_BODY_FRD
            e["xyz"] = self.v_b
            e["q"] = mat_to_quat(transpose(self.r_tc))
        else:
            r_nb = r_ned_frd(*self.att)
            e["frame"] = 1  # MAV_FRAME_LOCAL_NED
            e["xyz"] = add(self.p_ned, matvec(r_nb, self.v_b))
            e["q"] = mat_to_quat(matmul(r_nb, transpose(self.r_tc)))
        return e

    def vision_pose(self):
        p = self.p_tb
        r_vb = matmul(R_TL, self.r_tc)
        return [p[0], -p[1], -p[2]], zyx_angles(r_vb), mat_to_quat(r_vb)

    def vision_covariance(self, sigma):
        """Linear propagation of the diagonal sigmas [x y z roll_c pitch_c yaw_c]
        through the numerical Jacobian of (vision angles) w.r.t. (CONVENTIONS angles)."""
        base = zyx_angles(matmul(R_TL, self.r_tc))
        h = 1e-6
        jac = [[0.0] * 3 for _ in range(3)]
        for j in range(3):
            a = list(self.angles_c)
            a[j] += h
            pert = zyx_angles(matmul(R_TL, r_tc_from_conventions(*a)))
            for i in range(3):
                jac[i][j] = (pert[i] - base[i]) / h
        ang_var = [s * s for s in sigma[3:]]
        cov = [[0.0] * 6 for _ in range(6)]
        for i in range(3):
            cov[i][i] = sigma[i] ** 2
        for i in range(3):
            for k in range(3):
                cov[3 + i][3 + k] = sum(jac[i][j] * jac[k][j] * ang_var[j] for j in range(3))
        return [cov[i][k] for i in range(6) for k in range(i, 6)]

    def setpoint_ned(self, sp_t):
        r_nb = r_ned_frd(*self.att)
        return add(self.p_ned, matvec(matmul(r_nb, transpose(self.r_tc)), sub(sp_t, self.p_tb)))


def close(a, b, tol, what, errors):
    if isinstance(a, (list, tuple)):
        for i, (x, y) in enumerate(zip(a, b)):
            close(x, y, tol, f"{what}[{i}]", errors)
        return
    if not (abs(a - b) <= tol):
        errors.append(f"{what}: got {a!r}, expected {b!r}")
