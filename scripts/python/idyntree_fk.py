#!/usr/bin/env python3
"""Forward kinematics of a robot's URDF with iDynTree, as an independent reference for iolite.

Reads one JSON object from standard input:
  {"urdf": PATH or "robot": NAME (an icub-models robot), "root": LINK, "tip": LINK,
   "joints": [NAME, ...], "postures": [[rad, ...], ...]}
and writes one JSON object: {"urdf": PATH, "poses": [4x4 row-major lists, one per posture]},
the pose of `tip` in `root` with the named joints at each posture (all others at 0).
"""
import json
import sys

import icub_models
import idyntree.bindings as idt
import numpy as np


def main() -> int:
    request = json.load(sys.stdin)
    path = request.get("urdf") or str(icub_models.get_model_file(request["robot"]))
    loader = idt.ModelLoader()
    if not loader.loadModelFromFile(path):
        print(f"iDynTree cannot load {path}", file=sys.stderr)
        return 1
    model = loader.model()
    kin = idt.KinDynComputations()
    kin.loadRobotModel(model)
    indices = []
    for name in request["joints"]:
        index = model.getJointIndex(name)
        if index < 0:
            print(f"{path} has no joint {name}", file=sys.stderr)
            return 1
        indices.append(index)
    poses = []
    for posture in request["postures"]:
        s = np.zeros(model.getNrOfDOFs())
        for index, value in zip(indices, posture):
            s[model.getJoint(index).getDOFsOffset()] = value
        kin.setJointPos(s)
        transform = kin.getRelativeTransform(request["root"], request["tip"])
        poses.append(transform.asHomogeneousTransform().toNumPy().tolist())
    json.dump({"urdf": path, "poses": poses}, sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
