"""Bridges to other tools' formats: a run as a CommonRoad scenario (:mod:`.commonroad`). The
Gymnasium environments are :mod:`trailersim.gym`."""
