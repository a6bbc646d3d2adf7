"""Recovery from a failed iSAM2 update (PoseGraph._update).

GTSAM raises (e.g. an indeterminate system from a NaN or zero-information edge) after it has
already put the update's factors and values into its own graph, so that ISAM2 object would
fail every later update.  PoseGraph keeps every factor that went in (by iSAM factor index) and
the latest estimate read of every variable; from them `rebuild` makes a fresh ISAM2 (batch
Levenberg-Marquardt over the kept factors first, so the rebuilt state is converged), and
`with_weak_priors` makes the failed update's retry well-determined.  Factor indices change on a
rebuild: the caller remaps what holds them with the returned old -> new map.
"""

from __future__ import annotations

import gtsam
import numpy as np

GTSAM_ERRORS = (RuntimeError, IndexError, ValueError, OverflowError)  # what pybind11 makes of GTSAM's C++ exceptions
# Retry prior on a new variable: only removes an underdetermined direction (far weaker than any measurement).
WEAK_PRIOR_ROT_STD_RAD = 10.0
WEAK_PRIOR_TRANS_STD_M = 1e3
WEAK_PRIOR_OFFSET_STD = np.array([10.0, 1.0])  # A = [yaw offset rad, drift rate rad/s]
WEAK_PRIOR_MOUNTING_STD = 100.0  # M = the USBL head's mounting error, 10 mrad units (1 rad)


def is_vector_key(key: int) -> bool:
    """A(k) (the AHRS offset), L(j) (a USV transducer position, Point3), B(i) (an OWTT range bias, a double,
    kept as a 1-vector), C(i) (that bias and its rate), S(i) and R(i) (the USBL's and the OWTT ranges' scale error and its depth
    gradient) and M(j) (the USBL head's mounting error) are vectors; every other variable is a Pose3."""
    return gtsam.Symbol(key).chr() in (ord("a"), ord("l"), ord("b"), ord("c"), ord("s"), ord("r"), ord("m"))


def _is_double_key(key: int) -> bool:
    return gtsam.Symbol(key).chr() == ord("b")


def pose3(T: np.ndarray) -> gtsam.Pose3:
    """A 4x4 homogeneous matrix as a gtsam.Pose3."""
    return gtsam.Pose3(gtsam.Rot3(T[:3, :3]), gtsam.Point3(*T[:3, 3]))


def as_array(values: gtsam.Values, key: int) -> np.ndarray:
    """A variable of `values` as stored by PoseGraph: a vector, or a Pose3 as its 4x4 matrix."""
    if _is_double_key(key):
        return np.array([values.atDouble(key)])
    return values.atVector(key) if is_vector_key(key) else values.atPose3(key).matrix()


def rebuild(factors: dict[int, gtsam.NonlinearFactor], estimate: dict[int, np.ndarray],
            params: gtsam.ISAM2Params, factorization: str) -> tuple[gtsam.ISAM2, dict[int, int], gtsam.Values]:
    """Fresh ISAM2 holding `factors` (iSAM index -> factor), started at their batch optimum from `estimate`:
    (isam, old index -> new index, the optimum).  O(graph), so only after a failure."""
    order = sorted(factors)
    fg = gtsam.NonlinearFactorGraph()
    for i in order:
        fg.add(factors[i])
    start = gtsam.Values()
    for key, x in estimate.items():
        if _is_double_key(key):
            start.insert(key, float(np.asarray(x).ravel()[0]))
        elif is_vector_key(key):
            start.insert(key, np.asarray(x, dtype=float))
        else:
            start.insert(key, pose3(x))
    lm = gtsam.LevenbergMarquardtParams()
    lm.setLinearSolverType("MULTIFRONTAL_QR" if factorization == "QR" else "MULTIFRONTAL_CHOLESKY")
    best = gtsam.LevenbergMarquardtOptimizer(fg, start, lm).optimize()
    isam = gtsam.ISAM2(params)
    new = list(isam.update(fg, best).getNewFactorsIndices())
    return isam, dict(zip(order, new, strict=True)), best


def with_weak_priors(g: gtsam.NonlinearFactorGraph, v: gtsam.Values) -> gtsam.NonlinearFactorGraph:
    """g plus a weak prior at its first guess on every new variable (appended: g's factor order is kept)."""
    out = gtsam.NonlinearFactorGraph()
    for j in range(g.size()):
        out.add(g.at(j))
    pose_model = gtsam.noiseModel.Diagonal.Sigmas(np.array([WEAK_PRIOR_ROT_STD_RAD] * 3 + [WEAK_PRIOR_TRANS_STD_M] * 3))
    for key in v.keys():
        if _is_double_key(key):
            out.add(gtsam.PriorFactorDouble(key, v.atDouble(key), gtsam.noiseModel.Isotropic.Sigma(1, WEAK_PRIOR_TRANS_STD_M)))
        elif gtsam.Symbol(key).chr() == ord("l"):
            out.add(gtsam.PriorFactorPoint3(key, v.atPoint3(key), gtsam.noiseModel.Isotropic.Sigma(3, WEAK_PRIOR_TRANS_STD_M)))
        elif gtsam.Symbol(key).chr() == ord("m"):
            out.add(gtsam.PriorFactorVector(key, v.atVector(key),
                                            gtsam.noiseModel.Isotropic.Sigma(3, WEAK_PRIOR_MOUNTING_STD)))
        elif is_vector_key(key):
            out.add(gtsam.PriorFactorVector(key, v.atVector(key), gtsam.noiseModel.Diagonal.Sigmas(WEAK_PRIOR_OFFSET_STD)))
        else:
            out.add(gtsam.PriorFactorPose3(key, v.atPose3(key), pose_model))
    return out
