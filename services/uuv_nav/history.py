"""INS pose history: poses at AHRS rate and the covariance of the motion between any two times.

The EKF clones its pose at every keyframe, so within one epoch (keyframe k to k+1) each
sample carries Sigma_e(t), the covariance of T_k^-1 T(t).  For t1 < t2 in one epoch,
with independent increments, Sigma_e(t2) = A Sigma_e(t1) A^T + Sigma(t1->t2),
A = Ad(T_12^-1), which gives Sigma(t1->t2); across epochs the segments compose.
Used for MBES ping poses and for splitting INS edges at USBL fix times.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import numpy as np

from .lie import adjoint_inv, interpolate, inv, sym_psd


@dataclass
class _Epoch:
    t_start: int
    t: list[int] = field(default_factory=list)
    T: list[np.ndarray] = field(default_factory=list)
    S: list = field(default_factory=list)  # np.ndarray, or a zero-argument callable computing it (deferred)
    closed: bool = False
    X: list = field(default_factory=list)  # Unaided or None per sample: the dead reckoning's terms for one interval

    def cov(self, i: int) -> np.ndarray:
        S = self.S[i]
        if callable(S):  # a deferred covariance: computed once, on first use
            S = self.S[i] = S()
        return S


@dataclass(frozen=True)
class Unaided:
    """What the dead reckoning adds to a sample for the motion over one interval (odometry.py): its
    covariance without the persistent velocity term (None: the sample's S, which has none), the start of
    the span without bottom lock it is in (-1: aided), the filter's velocity covariance (map frame) and its
    re-anchor count."""

    S_w: np.ndarray | None
    lock_lost_ns: int
    P_v_map: np.ndarray
    anchors: int


def compose(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(T_a, S_a) then (T_b, S_b): relative pose T_a T_b and its covariance."""
    A = adjoint_inv(b[0])
    return a[0] @ b[0], A @ a[1] @ A.T + b[1]


class PoseHistory:
    def __init__(self, floor_var: np.ndarray | None = None):
        self.epochs: list[_Epoch] = []
        self.floor_var = floor_var if floor_var is not None else np.array([1e-12] * 3 + [1e-10] * 3)
        self._floor = np.diag(self.floor_var)
        self._cache_key: tuple | None = None

    # ------------------------------------------------------------------ writing
    def start_epoch(self, t_ns: int, T: np.ndarray, unaided: Unaided | None = None) -> None:
        """A keyframe at t_ns: the current epoch ends here and a new one starts (unaided: the dead
        reckoning's terms there, its S_w restarted at zero)."""
        if self.epochs:
            self.epochs[-1].closed = True
        e = _Epoch(t_ns)
        e.t.append(t_ns)
        e.T.append(T.copy())
        e.S.append(np.zeros((6, 6)))
        e.X.append(unaided)
        self.epochs.append(e)

    def prepend_bridge(self, t0_ns: int, t1_ns: int, T_01: np.ndarray, S_01: np.ndarray) -> None:
        """A closed epoch t0 -> t1 holding only the motion T_01 (covariance S_01) between them, before the
        epochs there are: a restarted process's history starts at its checkpoint (t1), while the graph it took
        up from its journal ends at an older node (t0), whose edge to the next keyframe spans both."""
        e = _Epoch(t0_ns, [t0_ns, t1_ns], [np.eye(4), T_01.copy()], [np.zeros((6, 6)), S_01.copy()], closed=True,
                   X=[None, None])
        self.epochs.insert(0, e)
        self._cache_key = None

    def record(self, t_ns: int, T: np.ndarray, S_rel, copy: bool = True, unaided: Unaided | None = None) -> None:
        """Append a sample (copy=False: the caller hands over T and S_rel and never modifies them).

        S_rel may be a zero-argument callable returning the covariance (with copy=False): it is only
        evaluated if that sample is ever read. unaided: the dead reckoning's terms for one interval."""
        e = self.epochs[-1]
        if t_ns < e.t[-1]:
            return
        if copy:
            T, S_rel = T.copy(), S_rel.copy()
        if t_ns == e.t[-1]:
            e.T[-1], e.S[-1], e.X[-1] = T, S_rel, unaided
        else:
            e.t.append(t_ns)
            e.T.append(T)
            e.S.append(S_rel)
            e.X.append(unaided)

    def prune(self, t_min_ns: int) -> None:
        """Drop whole epochs that ended before t_min_ns (bounded memory)."""
        while len(self.epochs) > 1 and self.epochs[1].t_start <= t_min_ns:
            self.epochs.pop(0)

    # ------------------------------------------------------------------ reading
    @property
    def t_first(self) -> int:
        return self.epochs[0].t[0] if self.epochs else 0

    @property
    def t_last(self) -> int:
        return self.epochs[-1].t[-1] if self.epochs else 0

    def covers(self, t_ns: int) -> bool:
        return bool(self.epochs) and self.t_first <= t_ns <= self.t_last

    def _epoch_index(self, t_ns: int) -> int:
        """The last epoch starting at or before t_ns (0 if none); queries are mostly in the newest ones."""
        ep = self.epochs
        for i in range(len(ep) - 1, 0, -1):
            if ep[i].t_start <= t_ns:
                return i
        return 0

    def _at(self, ei: int, t_ns: int, with_cov: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        e = self.epochs[ei]
        i = bisect.bisect_left(e.t, t_ns)
        if i <= 0:
            return e.T[0], e.cov(0) if with_cov else None
        if i >= len(e.t):
            return e.T[-1], e.cov(-1) if with_cov else None
        t0, t1 = e.t[i - 1], e.t[i]
        a = (t_ns - t0) / (t1 - t0)
        T = interpolate(e.T[i - 1], e.T[i], a)
        return T, (1 - a) * e.cov(i - 1) + a * e.cov(i) if with_cov else None

    def pose_at(self, t_ns: int) -> np.ndarray:
        return self._at(self._epoch_index(t_ns), t_ns, with_cov=False)[0]

    def _within(self, ei: int, t1: int, t2: int) -> tuple[np.ndarray, np.ndarray]:
        T1, S1 = self._at(ei, t1)
        T2, S2 = self._at(ei, t2)
        T12 = inv(T1) @ T2
        A = adjoint_inv(T12)
        return T12, S2 - A @ S1 @ A.T

    def relative_to_latest(self, t1: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """relative(t1, t_last) as (T12, Ad(T12^-1), covariance), cheap when called repeatedly with the
        same t1 (pose output at AHRS rate); the caller propagates its own covariance with Ad."""
        cur = self.epochs[-1]
        if t1 >= cur.t_start:
            key = (t1, len(self.epochs), id(cur))
            if self._cache_key != key:
                T1, S1 = self._at(len(self.epochs) - 1, t1)
                self._cache_key, self._cache = key, (inv(T1), S1, bool(S1.any()), self._unaided_at(cur, t1))
            T1_inv, S1, moved, x1 = self._cache
            T12 = T1_inv @ cur.T[-1]
            A = adjoint_inv(T12)
            x2 = cur.X[-1]
            if x1 is not None and x2 is not None and x1[0].anchors == x2.anchors:  # one interval, no jump in it
                S2_w = cur.cov(-1) if x2.S_w is None else x2.S_w
                Se = S2_w - A @ x1[1] @ A.T if moved else S2_w.copy()
                Se[3:6, 3:6] += self._persistent(cur, t1, x1[0], x2)
            else:
                Se = cur.cov(-1) - A @ S1 @ A.T if moved else cur.cov(-1)  # t1 at the epoch start: S1 = 0
            return T12, A, 0.5 * (Se + Se.T) + self._floor
        key = (t1, cur.t_start, "base")
        if self._cache_key != key:
            self._cache_key, self._cache = key, self.relative(t1, cur.t_start)
        T, S = compose(self._cache, (inv(cur.T[0]) @ cur.T[-1], cur.cov(-1)))
        return T, adjoint_inv(T), 0.5 * (S + S.T)

    @staticmethod
    def _unaided_at(e: _Epoch, t_ns: int) -> tuple[Unaided, np.ndarray] | None:
        """(the sample at or before t_ns, S_w interpolated to t_ns) if the dead reckoning gave its terms."""
        i = bisect.bisect_right(e.t, t_ns) - 1
        x0 = e.X[max(i, 0)]
        if x0 is None:
            return None

        def s_w(j: int) -> np.ndarray:
            return e.cov(j) if e.X[j].S_w is None else e.X[j].S_w

        if i < 0 or i + 1 >= len(e.t) or e.X[i + 1] is None or e.t[i] == t_ns:
            return x0, s_w(max(i, 0))
        a = (t_ns - e.t[i]) / (e.t[i + 1] - e.t[i])
        return x0, (1 - a) * s_w(i) + a * s_w(i + 1)

    def _persistent(self, e: _Epoch, t1: int, x1: Unaided, x2: Unaided) -> np.ndarray:
        """The velocity error that persists without bottom lock, over t1 -> the latest sample, in the latest
        body frame (odometry.py): P_v(s) h^2 + (P_v(t2) - P_v(s)) h^2 / 3, s = max(t1, lock loss)."""
        if x2.lock_lost_ns < 0:
            return np.zeros((3, 3))
        s = max(t1, x2.lock_lost_ns)
        at_s = self._unaided_at(e, s) if s > t1 else None
        P_s = (at_s[0] if at_s is not None else x1).P_v_map
        h = (e.t[-1] - s) * 1e-9
        U = P_s * h * h + sym_psd(x2.P_v_map - P_s) * (h * h / 3.0)
        R = e.T[-1][:3, :3]
        return R.T @ U @ R

    def relative(self, t1: int, t2: int) -> tuple[np.ndarray, np.ndarray]:
        """INS relative pose T(t1)^-1 T(t2) and the 6x6 covariance ([phi, rho]) of the motion."""
        if t2 < t1:
            raise ValueError("relative() needs t1 <= t2")
        e1, e2 = self._epoch_index(t1), self._epoch_index(t2)
        if e1 == e2:
            T, S = self._within(e1, t1, t2)
        else:
            T, S = self._within(e1, t1, self.epochs[e1].t[-1])
            for ei in range(e1 + 1, e2 + 1):
                end = t2 if ei == e2 else self.epochs[ei].t[-1]
                T_end, S_end = self._at(ei, end)
                T, S = compose((T, S), (inv(self.epochs[ei].T[0]) @ T_end, S_end))
        return T, sym_psd(S, self.floor_var)
