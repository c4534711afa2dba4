"""An independent, deliberately plain forward-kinematics oracle: 4x4 homogeneous transforms built straight from the
robot description (fans as separate point masses), used to check the numba model."""
import numpy as np


def _T(R=np.eye(3), p=(0.0, 0.0, 0.0)):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], float)


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], float)


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], float)


def _I(b):
    return np.array(b.inertia_matrix(), float)


def frames(desc, q, phi, theta):
    """Dict of 4x4 root-frame transforms: ('L', i), ('IJ', i), ('G', i), ('F', i)."""
    out = {}
    T = np.eye(4)
    for i, link in enumerate(desc.links):
        out[("L", i)] = T
        g = link.gimbal
        TG = T @ _T(p=g.position) @ _T(_rx(phi[i]))
        out[("G", i)] = TG
        out[("F", i)] = TG @ _T(p=(0, 0, g.pitch_offset)) @ _T(_ry(theta[i]))
        if i < len(desc.joints):
            j = desc.joints[i]
            TJ = T @ _T(p=(link.length, 0, 0)) @ _T(_ry(q[2 * i]))
            out[("IJ", i)] = TJ
            T = TJ @ _T(p=(j.offset, 0, 0)) @ _T(_rz(q[2 * i + 1]))
    return out


def segments(desc, q, phi, theta):
    """List of (mass, com_root, inertia_root_about_com)."""
    fr = frames(desc, q, phi, theta)
    segs = []

    def add(T, body_mass, com, inertia):
        segs.append((body_mass, (T @ np.r_[com, 1.0])[:3], T[:3, :3] @ inertia @ T[:3, :3].T))

    for i, link in enumerate(desc.links):
        add(fr[("L", i)], link.body.mass, link.body.com, _I(link.body))
        g = link.gimbal
        add(fr[("G", i)], g.roll_module.mass, g.roll_module.com, _I(g.roll_module))
        add(fr[("F", i)], g.pitch_module.mass, g.pitch_module.com, _I(g.pitch_module))
        fi = np.array(g.fans.inertia[:3])
        for s in (1, -1)[: g.fans.count]:
            add(fr[("F", i)], g.fans.mass, (0, s * g.fans.offset_y, 0), np.diag(fi))
    for i, j in enumerate(desc.joints):
        add(fr[("IJ", i)], j.inter_joint.mass, j.inter_joint.com, _I(j.inter_joint))
    for e in desc.end_effectors:
        add(fr[("L", e.link)], e.mass, e.position, np.zeros((3, 3)))
    for p in desc.payloads:
        add(fr[("L", p.link)], p.body.mass, p.body.com, _I(p.body))
    return segs


def cog_and_inertia(desc, q, phi, theta):
    segs = segments(desc, q, phi, theta)
    m = sum(s[0] for s in segs)
    c = sum(s[0] * s[1] for s in segs) / m
    inertia = np.zeros((3, 3))
    for mi, ci, Ii in segs:
        d = ci - c
        inertia += Ii + mi * (d @ d * np.eye(3) - np.outer(d, d))
    return m, c, inertia


def wrench(desc, q, phi, theta, lam, R_des=np.eye(3)):
    """Q lambda in {CoG} computed from scratch (eqs 1-3)."""
    fr = frames(desc, q, phi, theta)
    _, c, _ = cog_and_inertia(desc, q, phi, theta)
    f = np.zeros(3)
    tau = np.zeros(3)
    for i in range(desc.n_links):
        T = fr[("F", i)]
        u = R_des @ T[:3, 2]
        p = R_des @ (T[:3, 3] - c)
        f += lam[i] * u
        tau += lam[i] * np.cross(p, u)
    return np.r_[f, tau]
