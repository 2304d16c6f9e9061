"""Symbolic proofs of the structure Tomei's theorems rest on: P1-P3 and the identity of (28).

Each property is a set of residuals; a property holds when every residual is exactly zero
(`model.is_zero`: expansion, then trigonometric simplification). A residual that is not
proven zero is reported with its entry and, where a numeric evaluation shows it non-zero,
with that witness, so a failure is a counterexample and not a guess.
"""

from __future__ import annotations

import random
import time
from dataclasses import dataclass, field

import sympy as sp

from .model import ElasticJointModel, is_zero


@dataclass(frozen=True)
class PropertyResult:
    name: str
    statement: str
    holds: bool
    checked: int  # number of residuals proven zero or found non-zero
    failures: tuple[dict, ...] = ()
    details: dict = field(default_factory=dict)
    seconds: float = 0.0

    def to_dict(self) -> dict:
        d = {"holds": self.holds, "statement": self.statement, "residuals": self.checked,
             "seconds": round(self.seconds, 4)}
        if self.failures:
            d["failures"] = list(self.failures)
        d.update(self.details)
        return d


@dataclass(frozen=True)
class PropertyReport:
    robot: str
    variant: str
    results: tuple[PropertyResult, ...]

    @property
    def holds(self) -> bool:
        return all(r.holds for r in self.results)

    def __getitem__(self, key: str) -> PropertyResult:
        for r in self.results:
            if r.name == key:
                return r
        raise KeyError(key)

    def to_dict(self) -> dict:
        d = {"robot": self.robot, "variant": self.variant, "holds": self.holds}
        d.update({r.name: r.to_dict() for r in self.results})
        return d

    def __str__(self) -> str:
        lines = [f"{self.robot} (variant {self.variant}): "
                 + ("every property proven" if self.holds else "SOME PROPERTIES FAIL")]
        for r in self.results:
            mark = "proven " if r.holds else "FAILS  "
            lines.append(f"  {mark} {r.name:<10} {r.statement}  [{r.checked} residuals, "
                         f"{r.seconds:.2f} s]")
            for k, v in r.details.items():
                lines.append(f"           {k}: {v}")
            for f in r.failures[:8]:
                lines.append(f"           {f['entry']}: {f['residual']}"
                             + (f"  (= {f['witness']:.3g} at a random point)" if "witness" in f else ""))
            if len(r.failures) > 8:
                lines.append(f"           ... and {len(r.failures) - 8} more")
        return "\n".join(lines)


class _Residuals:
    """Collects residuals of one property and proves each exactly zero."""

    def __init__(self, model: ElasticJointModel, seed: int = 0):
        self.model = model
        self.checked = 0
        self.failures: list[dict] = []
        self._rng = random.Random(seed)

    def zero(self, entry: str, x: sp.Expr) -> None:
        self.checked += 1
        if is_zero(x):
            return
        fail = {"entry": entry, "residual": str(sp.simplify(x))}
        w = self._witness(x)
        if w is not None:
            fail["witness"] = w
        self.failures.append(fail)

    def _witness(self, x: sp.Expr) -> float | None:
        m = self.model
        subs = m.substitute()
        for s in x.free_symbols - set(subs):
            subs[s] = sp.Float(self._rng.uniform(-2, 2))
        try:
            v = complex(sp.N(x.subs(subs)))
        except (TypeError, ValueError):
            return None
        return abs(v) if abs(v) > 1e-12 else None


def _timed(name: str, statement: str, model, body) -> PropertyResult:
    t0 = time.perf_counter()
    r = _Residuals(model)
    details = body(r) or {}
    return PropertyResult(name, statement, not r.failures, r.checked, tuple(r.failures),
                          details, time.perf_counter() - t0)


def _structure(m: ElasticJointModel, r: _Residuals):
    """(2): B symmetric, B = B(q1), B3 constant and diagonal."""
    n = m.n
    for i in range(2 * n):
        for j in range(i + 1, 2 * n):
            r.zero(f"B[{i + 1},{j + 1}] - B[{j + 1},{i + 1}]", m.B[i, j] - m.B[j, i])
    for k, x in enumerate(m.q2):
        dB = m.B.diff(x)
        for (i, j), v in _nonzero(dB):
            r.zero(f"dB[{i + 1},{j + 1}]/d{x}", v)
    for i in range(n):
        for j in range(n):
            if i != j:
                r.zero(f"B3[{i + 1},{j + 1}]", m.B3[i, j])
        for x in m.q:
            if m.B3[i, i].has(x):
                r.zero(f"dB3[{i + 1},{i + 1}]/d{x}", sp.diff(m.B3[i, i], x))


def _nonzero(M):
    return [((i, j), M[i, j]) for i in range(M.rows) for j in range(M.cols) if M[i, j] != 0]


def _time_derivative(M: sp.Matrix, m: ElasticJointModel) -> sp.Matrix:
    return sum((M.diff(x) * v for x, v in zip(m.q, m.dq)), sp.zeros(*M.shape))


def _p1(m: ElasticJointModel, r: _Residuals):
    """P1: N = dB/dt - 2C is skew-symmetric, N + N^T = 0."""
    N = _time_derivative(m.B, m) - 2 * m.C
    S = N + N.T
    for i in range(2 * m.n):
        for j in range(i, 2 * m.n):
            r.zero(f"(N+N^T)[{i + 1},{j + 1}]", S[i, j])


def _p2(m: ElasticJointModel, r: _Residuals):
    """P2: C = C_A(q1, q2') + C_B(q1, q1'), zero blocks as in (14), entries as in (15)."""
    n = m.n
    C = m.C
    on_q1 = {x: 0 for x in m.dq1}
    on_q2 = {x: 0 for x in m.dq2}
    CA, CB = C.subs(on_q1), C.subs(on_q2)
    for i in range(2 * n):  # C linear in q': C = C_A + C_B, no q2 dependence
        for j in range(2 * n):
            r.zero(f"(C - C_A - C_B)[{i + 1},{j + 1}]", C[i, j] - CA[i, j] - CB[i, j])
            for x in m.q2:
                if C[i, j].has(x):
                    r.zero(f"dC[{i + 1},{j + 1}]/d{x}", sp.diff(C[i, j], x))
    for i in range(2 * n):  # zero blocks of (14)
        for j in range(2 * n):
            if i >= n or j >= n:
                r.zero(f"C_A[{i + 1},{j + 1}]", CA[i, j])
            if i >= n and j >= n:
                r.zero(f"C_B[{i + 1},{j + 1}]", CB[i, j])
    B1, B2 = m.B1, m.B2
    q1, dq1, dq2 = m.q1, sp.Matrix(m.dq1), sp.Matrix(m.dq2)
    grad = lambda x: sp.Matrix([[sp.diff(x, v) for v in q1]])  # noqa: E731 row vector
    for i in range(n):  # the entries (15)
        for j in range(n):
            ca1 = sp.Rational(1, 2) * ((B2[i, :].diff(q1[j]) - B2[j, :].diff(q1[i])) * dq2)[0, 0]
            cb1 = sp.Rational(1, 2) * ((grad(B1[i, j]) * dq1)[0, 0]
                                       + ((B1[i, :].diff(q1[j]) - B1[j, :].diff(q1[i])) * dq1)[0, 0])
            cb2 = sp.Rational(1, 2) * ((grad(B2[i, j]) * dq1)[0, 0]
                                       - (B2.T[j, :].diff(q1[i]) * dq1)[0, 0])
            cb3 = sp.Rational(1, 2) * ((grad(B2[j, i]) * dq1)[0, 0]
                                       + (B2.T[i, :].diff(q1[j]) * dq1)[0, 0])
            r.zero(f"C_A1[{i + 1},{j + 1}] - (15)", CA[i, j] - ca1)
            r.zero(f"C_B1[{i + 1},{j + 1}] - (15)", CB[i, j] - cb1)
            r.zero(f"C_B2[{i + 1},{j + 1}] - (15)", CB[i, n + j] - cb2)
            r.zero(f"C_B3[{i + 1},{j + 1}] - (15)", CB[n + i, j] - cb3)


def _p3(m: ElasticJointModel, r: _Residuals):
    """P3 (16): B2 strictly upper triangular, b_ij = b_ij(q1_i, ..., q1_{j-1})."""
    n, B2 = m.n, m.B2
    for i in range(n):
        for j in range(n):
            if j <= i:
                r.zero(f"B2[{i + 1},{j + 1}]", B2[i, j])
                continue
            for k in range(n):
                if not (i <= k <= j - 1) and B2[i, j].has(m.q1[k]):
                    r.zero(f"dB2[{i + 1},{j + 1}]/d{m.q1[k]}", sp.diff(B2[i, j], m.q1[k]))
    nz = [f"b{i + 1}{j + 1} = {B2[i, j]}" if n < 10 else f"b[{i + 1},{j + 1}] = {B2[i, j]}"
          for i in range(n) for j in range(n) if not is_zero(B2[i, j])]
    return {"nonzero_B2": nz}


def lyapunov_symbols(n: int):
    """Reference q10 and symmetric gains K_P, K_D of (21) as symbols."""
    q10 = sp.Matrix([sp.Symbol(f"q10_{i}") for i in range(1, n + 1)])
    KP = sp.Matrix(n, n, lambda i, j: sp.Symbol(f"kp_{min(i, j) + 1}{max(i, j) + 1}"))
    KD = sp.Matrix(n, n, lambda i, j: sp.Symbol(f"kd_{min(i, j) + 1}{max(i, j) + 1}"))
    return q10, KP, KD


def _lyapunov(m: ElasticJointModel, r: _Residuals):
    """Along (9) with (21)-(22), dV/dt of (27) equals -q2'^T K_D q2' - q'^T f."""
    n = m.n
    q, dq = sp.Matrix(m.q), sp.Matrix(m.dq)
    q2, dq2 = sp.Matrix(m.q2), sp.Matrix(m.dq2)
    q10, KP, KD = lyapunov_symbols(n)
    at_ref = dict(zip(m.q1, q10))
    e1_ref = m.e1.subs(at_ref)  # e1(q10)
    q20 = q10 + sp.Matrix([e1_ref[i] / m.Ke[i, i] for i in range(n)])  # (22) rotor set point
    q0 = sp.Matrix.vstack(q10, q20)
    e_ref = sp.Matrix.vstack(e1_ref, sp.zeros(n, 1))
    K = sp.Matrix(sp.BlockMatrix([[m.Ke, -m.Ke], [-m.Ke, m.Ke + KP]]))
    P1 = (sp.Rational(1, 2) * (q - q0).T * K * (q - q0))[0, 0] + m.U1 - (q.T * e_ref)[0, 0]
    u = -KP * (q2 - q20) - KD * dq2 + e1_ref  # (21)
    mvec = sp.Matrix.vstack(sp.zeros(n, 1), u)
    # B q'' from (9), never q'' itself: dV/dt = dV/dq q' + q'^T B q''
    Bqdd = mvec - m.C * dq - m.KE * q - m.e - m.F * dq
    V_kin = sp.Rational(1, 2) * (dq.T * m.B * dq)[0, 0]
    dVdt = sum(sp.diff(V_kin + P1, x) * v for x, v in zip(m.q, m.dq)) + (dq.T * Bqdd)[0, 0]
    target = -(dq2.T * KD * dq2)[0, 0] - (dq.T * m.F * dq)[0, 0]
    r.zero("dV/dt + q2'^T K_D q2' + q'^T f", dVdt - target)


def _lagrange(m: ElasticJointModel, r: _Residuals):
    """(6) -> (7): d/dt dL/dq' - dL/dq equals B q'' + C q' + K_E q + e, entry by entry."""
    qdd = sp.Matrix([sp.Symbol("dd" + x.name) for x in m.q])
    L = m.T - m.U1 - m.U2
    dq = sp.Matrix(m.dq)
    lhs = m.B * qdd + m.C * dq + m.KE * sp.Matrix(m.q) + m.e
    for i, (x, v) in enumerate(zip(m.q, m.dq)):
        p = sp.diff(L, v)
        ddt = sum(sp.diff(p, y) * w for y, w in zip(m.q, m.dq)) + \
            sum(sp.diff(p, w) * a for w, a in zip(m.dq, qdd))
        r.zero(f"Lagrange[{i + 1}]", ddt - sp.diff(L, x) - lhs[i])


PROPERTIES = (
    ("structure", "B = B^T depends on q1 only; B3 constant diagonal (2)", _structure),
    ("lagrange", "Lagrange's equations (6) are B q'' + C q' + K_E q + e = m (7)", _lagrange),
    ("P1", "dB/dt - 2C is skew-symmetric (13)", _p1),
    ("P2", "C = C_A(q1, q2') + C_B(q1, q1') with the blocks (14) and entries (15)", _p2),
    ("P3", "B2 strictly upper triangular, b_ij depends on q1_i ... q1_j-1 only (16)", _p3),
    ("lyapunov", "along (9), (21)-(22): dV/dt = -q2'^T K_D q2' - q'^T f (27)-(28)", _lyapunov),
)


def check_properties(model: ElasticJointModel, only: tuple[str, ...] | None = None) -> PropertyReport:
    """Prove every structural property of `model`; see `PropertyReport.holds`."""
    results = tuple(
        _timed(name, statement, model, lambda r, f=fn: f(model, r))
        for name, statement, fn in PROPERTIES
        if only is None or name in only
    )
    return PropertyReport(model.name, model.variant, results)
