"""examples/collision_ik.py at --small: every reported success reaches its target (FK) and its
primitives clear the shelf's boxes (coal on Pinocchio's placements)."""

from __future__ import annotations

import importlib.metadata
import importlib.util
from pathlib import Path

import numpy as np
import pytest

import jaxkin
from tests.helpers import load_example

coal = pytest.importorskip("coal")
pin = pytest.importorskip("pinocchio")


def test_collision_ik_solutions_reach_and_clear_the_shelf(capsys):
    module = load_example("collision_ik")
    s = module.main(["--small"])
    assert "success" in capsys.readouterr().out
    assert s["targets"] == 4 and s["success"] >= 0.75
    assert s["min_clearance_of_successes"] >= 0 and s["max_pose_error_of_successes"] < 1e-4
    robot, hand = s["robot"], s["hand"]
    if robot.name != "panda" or hand != "panda_hand":
        pytest.skip("example-robot-data is not installed (the example used capsules)")

    root = Path(importlib.metadata.distribution("example-robot-data").locate_file(
        "cmeel.prefix/share/example-robot-data/robots"))
    path = root / "panda_description/urdf/panda_collision.urdf"
    model = pin.buildModelFromUrdf(str(path))
    gm = pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.COLLISION,
                               package_dirs=[str(root.parent)])
    data, gdata = model.createData(), pin.GeometryData(gm)
    T_box, half = module.shelf()
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    req.enable_signed_distance = True
    for q, T in zip(s["q"], s["T_target"], strict=True):
        reached = np.asarray(jaxkin.link_pose(robot, q, hand))
        if np.abs(reached - T).max() > 1e-4:
            continue  # not a success (the summary's rate says how many)
        qp = np.zeros(model.nq)
        for k, name in enumerate(model.names[1:]):
            src = name if name in robot.joint_names else "panda_finger_joint1"
            qp[model.joints[k + 1].idx_q] = q[robot.joint_index(src)]
        pin.updateGeometryPlacements(model, data, gm, gdata, qp)
        for k, obj in enumerate(gm.geometryObjects):
            shape = obj.geometry
            if isinstance(shape, coal.Cylinder):
                shape = coal.Capsule(shape.radius, 2 * shape.halfLength)
            for Tb, h in zip(T_box, half, strict=True):
                box = coal.Box(*(2 * h))
                d = coal.distance(shape, gdata.oMg[k], box,
                                  coal.Transform3s(Tb[:3, :3], Tb[:3, 3]), req, res)
                assert d >= -1e-6, (obj.name, d)
