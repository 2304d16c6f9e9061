"""The symbolic model (7)/(9): energies (1)-(5) -> B, C (Christoffel, (13)), K_E, e, f.

`derive(robot)` is a pure function returning a frozen `ElasticJointModel`. For a lumped
robot B is the Hessian of T in q' (a Jacobian, never an inverse); for a chain it is
assembled from link velocities and rotor spins (`flexjoint.chain`). C comes from the
Christoffel symbols of B, e as the gradient of U1, both computed exactly on polynomials in
sin/cos of the angles (`flexjoint.trigpoly`), with SymPy as the fallback for other
expressions; K_E is the Hessian of U2.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from types import MappingProxyType

import sympy as sp

from . import trigpoly
from .errors import RobotFileError
from .robot import Robot, link_angle, natural_key, rotor_angle

_SP_FUNCTIONS = {
    "sin": sp.sin, "cos": sp.cos, "tan": sp.tan, "exp": sp.exp, "log": sp.log,
    "sqrt": sp.sqrt, "Abs": sp.Abs, "atan2": sp.atan2,
}


@dataclass(frozen=True)
class ElasticJointModel:
    """Equations (9): B(q1) q'' + C(q, q') q' + K_E q + e(q1) + f(q') = m, m = [0; u]."""

    name: str
    n: int
    variant: str
    parameter_set: str
    file: str
    q1: tuple[sp.Symbol, ...]
    q2: tuple[sp.Symbol, ...]
    dq1: tuple[sp.Symbol, ...]
    dq2: tuple[sp.Symbol, ...]
    params: tuple[sp.Symbol, ...]  # order of the parameter vector p
    values: MappingProxyType  # parameter name -> value of the chosen set
    T: sp.Expr  # (1) kinetic energy
    U1: sp.Expr  # (3) gravity potential
    U2: sp.Expr  # (4) elastic potential
    B: sp.ImmutableMatrix  # (2) inertia, 2n x 2n
    C: sp.ImmutableMatrix  # (13) Christoffel form
    Ke: sp.ImmutableMatrix  # (4) diag(k_1 .. k_n)
    KE: sp.ImmutableMatrix  # (5)
    e: sp.ImmutableMatrix  # (8) [e1; 0]
    F: sp.ImmutableMatrix  # (9) viscous friction, f = F q'
    robot: Robot | None = None

    @property
    def q(self) -> tuple[sp.Symbol, ...]:
        return self.q1 + self.q2

    @property
    def dq(self) -> tuple[sp.Symbol, ...]:
        return self.dq1 + self.dq2

    @property
    def B1(self) -> sp.ImmutableMatrix:
        return self.B[: self.n, : self.n]

    @property
    def B2(self) -> sp.ImmutableMatrix:
        return self.B[: self.n, self.n :]

    @property
    def B3(self) -> sp.ImmutableMatrix:
        return self.B[self.n :, self.n :]

    @property
    def e1(self) -> sp.ImmutableMatrix:
        return self.e[: self.n, :]

    @property
    def f(self) -> sp.ImmutableMatrix:
        return self.F * sp.Matrix(self.dq)

    def parameter_vector(self, values=None) -> list[float]:
        """Numbers for `params`, in order (the `p` argument of every generated function)."""
        vals = dict(self.values) if values is None else {**self.values, **values}
        return [float(vals[s.name]) for s in self.params]

    def substitute(self, values=None) -> dict[sp.Symbol, sp.Float]:
        """A substitution dict parameter -> value (exact rationals of the stored floats)."""
        vals = dict(self.values) if values is None else {**self.values, **values}
        return {s: sp.nsimplify(vals[s.name], rational=True) for s in self.params}


def symbols(n: int):
    """q1, q2, dq1, dq2 as tuples of plain symbols named like the robot files."""
    q1 = tuple(sp.Symbol(link_angle(i)) for i in range(1, n + 1))
    q2 = tuple(sp.Symbol(rotor_angle(i)) for i in range(1, n + 1))
    return q1, q2, tuple(sp.Symbol("d" + s.name) for s in q1), tuple(sp.Symbol("d" + s.name) for s in q2)


def to_sympy(text: str, names: dict[str, sp.Symbol]) -> sp.Expr:
    """A checked expression string (see flexjoint.expr) -> SymPy, numbers kept exact."""

    def conv(node: ast.AST) -> sp.Expr:
        if isinstance(node, ast.Expression):
            return conv(node.body)
        if isinstance(node, ast.Constant):
            v = node.value
            return sp.Integer(v) if isinstance(v, int) else sp.Rational(repr(v))
        if isinstance(node, ast.Name):
            return sp.pi if node.id == "pi" else names[node.id]
        if isinstance(node, ast.UnaryOp):
            x = conv(node.operand)
            return -x if isinstance(node.op, ast.USub) else x
        if isinstance(node, ast.BinOp):
            a, b = conv(node.left), conv(node.right)
            op = type(node.op)
            if op is ast.Add:
                return a + b
            if op is ast.Sub:
                return a - b
            if op is ast.Mult:
                return a * b
            if op is ast.Div:
                return a / b
            return a**b
        if isinstance(node, ast.Call):
            return _SP_FUNCTIONS[node.func.id](*(conv(a) for a in node.args))  # type: ignore[attr-defined]
        raise TypeError(type(node).__name__)

    return conv(ast.parse(text, mode="eval"))


def is_zero(x: sp.Expr) -> bool:
    """Exact zero test: the polynomial normal form first (term by term, see `trigpoly`),
    expansion and trigonometric simplification only where that cannot decide."""
    x = sp.sympify(x)
    if x == 0:
        return True
    try:
        ring = trigpoly.TrigRing(trigpoly.find_generators([x], _angles(x)), _angles(x))
        if ring.is_zero(ring.from_expr(x)):
            return True
    except trigpoly.NotPolynomial:
        pass
    x = sp.expand(x)
    if x == 0:
        return True
    return sp.simplify(sp.expand_trig(x)) == 0


def _angles(*exprs) -> list[sp.Symbol]:
    """Symbols that occur inside sin/cos: the coordinates of a trigonometric polynomial."""
    out: dict = {}
    for x in exprs:
        for f in sp.sympify(x).atoms(sp.sin, sp.cos):
            out.update(dict.fromkeys(sorted(f.free_symbols, key=lambda s: s.name)))
    return list(out)


def derive(robot: Robot) -> ElasticJointModel:
    """Lagrangian model (7)/(9) of a robot description, with symbolic parameters."""
    q1, q2, dq1, dq2 = symbols(robot.n)
    params = tuple(sp.Symbol(k) for k in sorted(robot.parameters, key=natural_key))
    if robot.kind == "chain":
        from .chain import chain_parts  # B assembled from link Jacobians, not a Hessian of T

        parts = chain_parts(robot, q1, q2, dq1, dq2, params)
        return _assemble(robot, parts.ring, parts.B, parts.U1, parts.Ke, parts.F,
                         q1, q2, dq1, dq2, params, T=parts.T, B_expr=parts.B_expr)
    T, U1, Ke_diag, F = _lumped_energies(robot, q1, q2, dq1, dq2, params)
    return from_energies(robot, T, U1, Ke_diag, F, q1, q2, dq1, dq2, params)


def model_ring(exprs, q1, q2, dq1, dq2, extra=()) -> trigpoly.TrigRing:
    """The polynomial ring of a model: sin/cos of the link angles, velocities, angles, the rest."""
    coords = list(q1) + list(q2) + list(extra)
    found = trigpoly.find_generators(exprs, coords)
    first = [f(x) for x in q1 for f in (sp.sin, sp.cos)] + list(dq1) + list(dq2)
    rest = sorted((g for g in found if g not in first), key=lambda g: (not g.is_Symbol, str(g)))
    return trigpoly.TrigRing(first + list(q1) + list(q2) + rest, coords)


def from_energies(robot, T, U1, Ke_diag, F, q1, q2, dq1, dq2, params) -> ElasticJointModel:
    """The common second half for every kind: energies -> the matrices of (7)/(9)."""
    dq = dq1 + dq2
    B = sp.hessian(T, dq)  # (1): T = 1/2 q'^T B q'
    try:
        ring = model_ring([*B, U1], q1, q2, dq1, dq2)
        Bp = [[ring.from_expr(B[i, j]) for j in range(B.cols)] for i in range(B.rows)]
        U1p = ring.from_expr(U1)
    except trigpoly.NotPolynomial:  # not a trigonometric polynomial: SymPy all the way
        return _assemble_expr(robot, T, B, U1, Ke_diag, F, q1, q2, dq1, dq2, params)
    return _assemble(robot, ring, Bp, U1p, Ke_diag, F, q1, q2, dq1, dq2, params,
                     T=T, B_expr=B, U1_expr=U1)


def _assemble(robot, ring, Bp, U1p, Ke_diag, F, q1, q2, dq1, dq2, params, *, T=None,
              B_expr=None, U1_expr=None) -> ElasticJointModel:
    """B and U1 as ring polynomials -> C (13) and e (8) exactly, then the model."""
    q, dq = q1 + q2, dq1 + dq2
    m = len(q)
    Cp = christoffel_poly(ring, Bp, q, dq)
    conv = ring.to_expr
    B = B_expr if B_expr is not None else sp.Matrix(m, m, lambda i, j: conv(Bp[i][j]))
    C = sp.Matrix(m, m, lambda i, j: conv(Cp[i][j]))
    U1 = U1_expr if U1_expr is not None else conv(U1p)
    if U1_expr is not None:
        e = sp.Matrix([sp.diff(U1, x) for x in q])  # (8)
    else:
        e = sp.Matrix([conv(ring.reduce(ring.diff(U1p, x))) for x in q])  # (8)
    if T is None:
        T = sp.Rational(1, 2) * (sp.Matrix(dq).T * B * sp.Matrix(dq))[0, 0]
    return _model(robot, T, U1, B, C, e, Ke_diag, F, q1, q2, dq1, dq2, params)


def _assemble_expr(robot, T, B, U1, Ke_diag, F, q1, q2, dq1, dq2, params):
    q, dq = q1 + q2, dq1 + dq2
    e = sp.Matrix([sp.diff(U1, x) for x in q])  # (8)
    return _model(robot, T, U1, B, _christoffel_expr(B, q, dq), e, Ke_diag, F,
                  q1, q2, dq1, dq2, params)


def _model(robot, T, U1, B, C, e, Ke_diag, F, q1, q2, dq1, dq2, params) -> ElasticJointModel:
    n = len(q1)
    q = q1 + q2
    Ke = sp.diag(*Ke_diag)
    dq12 = sp.Matrix(q1) - sp.Matrix(q2)
    U2 = sp.Rational(1, 2) * (dq12.T * Ke * dq12)[0, 0]  # (4)
    KE = sp.hessian(U2, q)  # (5)
    return ElasticJointModel(
        name=robot.name, n=n, variant=robot.variant, parameter_set=robot.parameter_set,
        file=robot.file, q1=q1, q2=q2, dq1=dq1, dq2=dq2, params=params,
        values=MappingProxyType(dict(robot.parameters)),
        T=T, U1=U1, U2=U2, B=sp.ImmutableMatrix(B), C=sp.ImmutableMatrix(C),
        Ke=sp.ImmutableMatrix(Ke), KE=sp.ImmutableMatrix(KE), e=sp.ImmutableMatrix(e),
        F=sp.ImmutableMatrix(F if F is not None else sp.zeros(2 * n, 2 * n)), robot=robot,
    )


def christoffel(B: sp.Matrix, q, dq) -> sp.Matrix:
    """(13): C_ij = 1/2 sum_k (dB_ij/dq_k + dB_ik/dq_j - dB_jk/dq_i) q'_k."""
    try:
        ring = trigpoly.TrigRing(trigpoly.find_generators([*B, *q, *dq], q), q)
        Bp = [[ring.from_expr(B[i, j]) for j in range(B.cols)] for i in range(B.rows)]
    except trigpoly.NotPolynomial:
        return _christoffel_expr(B, q, dq)
    Cp = christoffel_poly(ring, Bp, q, dq)
    return sp.Matrix(len(q), len(q), lambda i, j: ring.to_expr(Cp[i][j]))


def christoffel_poly(ring: trigpoly.TrigRing, B, q, dq):
    """(13) on polynomials: one derivative dB/dq_k per coordinate, B symmetric."""
    m = len(q)
    dB = []  # dB[k][i][j] = dB_ij/dq_k for j >= i; None where B does not depend on q_k
    for x in q:
        d = [[ring.diff(B[i][j], x) if j >= i else None for j in range(m)] for i in range(m)]
        dB.append(d if any(d[i][j] for i in range(m) for j in range(i, m)) else None)

    def get(k, i, j):
        if dB[k] is None:
            return {}
        return dB[k][i][j] if j >= i else dB[k][j][i]

    C = [[None] * m for _ in range(m)]
    half = sp.Rational(1, 2)
    for i in range(m):
        for j in range(m):
            acc: dict = {}
            for k in range(m):
                gam = trigpoly.add(get(k, i, j), get(j, i, k), trigpoly.scale(get(i, j, k), -1))
                if gam:
                    trigpoly.add_into(acc, ring.times_gen(gam, dq[k]))
            C[i][j] = ring.reduce(trigpoly.scale(trigpoly.strip(acc), half))
    return C


def _christoffel_expr(B: sp.Matrix, q, dq) -> sp.Matrix:
    """(13) with SymPy expressions, for entries that are not trigonometric polynomials."""
    m = len(q)
    dB = [B.diff(x) for x in q]  # dB[k] = dB/dq_k, one derivative per coordinate
    zero = [all(v == 0 for v in d) for d in dB]
    C = sp.zeros(m, m)
    for i in range(m):
        for j in range(m):
            s = 0
            for k in range(m):
                c = (0 if zero[k] else dB[k][i, j]) + (0 if zero[j] else dB[j][i, k]) \
                    - (0 if zero[i] else dB[i][j, k])
                if c != 0:
                    s += c * dq[k]
            C[i, j] = sp.expand(s / 2)
    return C


def _lumped_energies(robot: Robot, q1, q2, dq1, dq2, params):
    n = robot.n
    names = {s.name: s for s in (*q1, *q2, *params)}
    conv = lambda text: to_sympy(text, names)  # noqa: E731
    B1 = sp.Matrix(n, n, lambda i, j: conv(robot.B1[i][j]))
    B2 = sp.Matrix(n, n, lambda i, j: conv(robot.B2[i][j]))
    B3 = sp.diag(*[conv(v) for v in robot.B3])
    for i in range(n):  # B must be symmetric (2): B1 = B1^T
        for j in range(i + 1, n):
            if not is_zero(B1[i, j] - B1[j, i]):
                raise RobotFileError(
                    robot.file, f"model.B1[{i + 1}][{j + 1}]",
                    f"B is not symmetric: B1[{i + 1}][{j + 1}] = {robot.B1[i][j]} but "
                    f"B1[{j + 1}][{i + 1}] = {robot.B1[j][i]}",
                )
    B = sp.Matrix(sp.BlockMatrix([[B1, B2], [B2.T, B3]]))
    dq = sp.Matrix(dq1 + dq2)
    T = sp.Rational(1, 2) * (dq.T * B * dq)[0, 0]  # (1)
    if robot.U1 is not None:
        U1 = conv(robot.U1)
    else:
        U1 = potential_from_gradient([conv(v) for v in robot.e1], q1, robot.file)
    Ke = [conv(v) for v in robot.Ke]
    F = None if robot.F is None else sp.Matrix([[conv(v) for v in row] for row in robot.F])
    return T, U1, Ke, F


def potential_from_gradient(e1, q1, file: str) -> sp.Expr:
    """U1 with dU1/dq1 = e1, by integrating one coordinate at a time; e1 must be a gradient."""
    n = len(q1)
    for i in range(n):
        for j in range(i + 1, n):
            if not is_zero(sp.diff(e1[i], q1[j]) - sp.diff(e1[j], q1[i])):
                raise RobotFileError(
                    file, f"model.e1[{i + 1}]",
                    f"e1 is not the gradient of a potential: de1_{i + 1}/dq1_{j + 1} != "
                    f"de1_{j + 1}/dq1_{i + 1}; give U1 instead",
                )
    U = sp.Integer(0)
    for i in range(n):
        rest = sp.simplify(e1[i] - sp.diff(U, q1[i]))
        U += sp.integrate(rest, q1[i])
    if not all(is_zero(sp.diff(U, q1[i]) - e1[i]) for i in range(n)):
        raise RobotFileError(file, "model.e1", "could not integrate e1 to a potential; give U1")
    return sp.expand(U)
