"""Independent cross-check of chain robots against Pinocchio.

For random chains at random configurations, the link block B1 of flexjoint's inertia matrix
must equal Pinocchio's joint-space inertia (CRBA) of the same chain in which each rotor is a
rigid body fixed to the link it is mounted on, and e1 must equal Pinocchio's generalized
gravity. The Pinocchio model is built here from the raw description (floats, rpy through
pinocchio.rpy), not from flexjoint's parsed data.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from chain_models import numeric, random_case

CASES = [(n, "aligned") for n in range(1, 7)] + [(n, "generic") for n in range(1, 5)] + \
    [(n, "planar") for n in (2, 4, 6)]


def num(x) -> float:
    return float(eval(str(x), {"pi": np.pi}))  # test data: numbers or "pi/2"


def inertia_matrix(spec) -> np.ndarray:
    if isinstance(spec, dict):
        g = lambda k: float(spec.get(k, 0.0))  # noqa: E731
        return np.array([[g("ixx"), g("ixy"), g("ixz")], [g("ixy"), g("iyy"), g("iyz")],
                         [g("ixz"), g("iyz"), g("izz")]])
    return np.array(spec, dtype=float)


def pinocchio_model(data: dict) -> pin.Model:
    model = pin.Model()
    model.gravity.linear = np.array([num(x) for x in data.get("gravity", [0, 0, -9.81])])
    parent = 0
    for i, j in enumerate(data["joints"], start=1):
        o = j.get("origin", {})
        R = pin.rpy.rpyToMatrix(*[num(x) for x in o.get("rpy", [0, 0, 0])])
        t = np.array([num(x) for x in o.get("xyz", [0, 0, 0])])
        axis = np.array([num(x) for x in j["axis"]])
        axis /= np.linalg.norm(axis)
        jid = model.addJoint(parent, pin.JointModelRevoluteUnaligned(axis), pin.SE3(R, t), f"j{i}")
        link = j["link"]
        Rl = pin.rpy.rpyToMatrix(*[num(x) for x in link.get("rpy", [0, 0, 0])])
        Il = Rl @ inertia_matrix(link["inertia"]) @ Rl.T
        model.appendBodyToJoint(jid, pin.Inertia(float(link["mass"]),
                                                 np.array(link["com"], float), Il),
                                pin.SE3.Identity())
        rotor = j["rotor"]
        if parent != 0:  # a rotor on the base does not move with any joint
            g = np.array(rotor["axis"], float) if "axis" in rotor else R @ axis
            g /= np.linalg.norm(g)
            IR = float(rotor["transverse"]) * (np.eye(3) - np.outer(g, g)) + \
                float(rotor["axial"]) * np.outer(g, g)
            pos = np.array(rotor["position"], float) if "position" in rotor else t
            model.appendBodyToJoint(parent, pin.Inertia(float(rotor["mass"]), pos, IR),
                                    pin.SE3.Identity())
        parent = jid
    return model


@pytest.mark.parametrize("n,style", CASES)
def test_B1_and_gravity_match_pinocchio(n, style):
    data, m = random_case(n, style)
    model = pinocchio_model(data)
    pdata = model.createData()
    B1, e1 = numeric(m, m.B1), numeric(m, m.e1)
    rng = np.random.default_rng(n)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, n)
        M = pin.crba(model, pdata, q)
        M = np.triu(M) + np.triu(M, 1).T
        ours = np.array(B1(q), dtype=float)
        assert np.abs(ours - M).max() <= 1e-10 * np.abs(M).max()
        g = pin.computeGeneralizedGravity(model, pdata, q)
        mine = np.array(e1(q), dtype=float).ravel()
        assert np.abs(mine - g).max() <= 1e-10 * max(1.0, np.abs(g).max())
