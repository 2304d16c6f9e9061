"""The model (9) and the controller (21)-(22)/(33) as CasADi Functions, and their C code.

`casadi_functions(model)` builds six SX Functions named `<robot>_<kind>`:

| kind          | inputs                               | output                  |
|---------------|--------------------------------------|-------------------------|
| `dyn`         | x, u, p                              | dx = x'   (9)           |
| `pd`          | x, p_hat, KP, KD, q10                | u        (33), (21)     |
| `closed_loop` | x, p, p_hat, KP, KD, q10             | dx  of (9) with (33)    |
| `rk4`         | x, p, p_hat, KP, KD, q10, dt         | x after one RK4 step    |
| `energy`      | x, p                                 | T + U1 + U2  (1)-(4)    |
| `lyapunov`    | x, p, KP, q10                        | V of (27)               |

x = [q1 (n), q2 (n), q1' (n), q2' (n)]; p and p_hat follow `model.params`; KP, KD are n x n
(column-major in C). (21) is (33) with p_hat = p: the estimates e1^(q10) and K^_e are the
model's e1 and Ke evaluated at p_hat.

`generate(model)` turns them into one C source and header (one CasADi CodeGenerator),
plus a batch kernel of the same RK4 step (`flexjoint.lanes`) and a JSON manifest.
"""

from __future__ import annotations

import hashlib
import json
import tempfile
import weakref
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import sympy as sp

from . import lanes
from .compiled import GENERATOR_VERSION, KINDS, artifacts, inputs_hash, load_functions, write_files
from .model import ElasticJointModel
from .sxbridge import count_ops, to_sx

IN_NAMES = {
    "dyn": ("x", "u", "p"),
    "pd": ("x", "p_hat", "KP", "KD", "q10"),
    "closed_loop": ("x", "p", "p_hat", "KP", "KD", "q10"),
    "rk4": ("x", "p", "p_hat", "KP", "KD", "q10", "dt"),
    "energy": ("x", "p"),
    "lyapunov": ("x", "p", "KP", "q10"),
}
OUT_NAMES = {"dyn": ("dx",), "pd": ("u",), "closed_loop": ("dx",), "rk4": ("x_next",),
             "energy": ("E",), "lyapunov": ("V",)}
SUMMARY = {
    "dyn": "x' of (9), B q'' + C q' + K_E q + e + F q' = [0; u], q'' by a Schur complement",
    "pd": "u = -KP (q2 - q20^) - KD q2' + e1^(q10), q20^ = q10 + Ke^-1 e1^(q10)  (33), (22)",
    "closed_loop": "x' of (9) under (33); p_hat = p gives (21)",
    "rk4": "one classical Runge-Kutta step of closed_loop",
    "energy": "T + U1 + U2, (1), (3), (4)",
    "lyapunov": "V = 1/2 q'^T B q' + P1(q) - P1(q0), (27)",
}


# --------------------------------------------------------------------------- symbols


@dataclass(frozen=True)
class Inputs:
    """SX symbols of every argument; `sizes` in the order of IN_NAMES."""

    n: int
    np: int
    x: ca.SX
    u: ca.SX
    p: ca.SX
    p_hat: ca.SX
    KP: ca.SX
    KD: ca.SX
    q10: ca.SX
    dt: ca.SX

    def get(self, name: str) -> ca.SX:
        return getattr(self, name)


def _inputs(model: ElasticJointModel) -> Inputs:
    n, P = model.n, len(model.params)
    return Inputs(n, P, ca.SX.sym("x", 4 * n), ca.SX.sym("u", n), ca.SX.sym("p", P),
                  ca.SX.sym("p_hat", P), ca.SX.sym("KP", n, n), ca.SX.sym("KD", n, n),
                  ca.SX.sym("q10", n), ca.SX.sym("dt"))


def _state_map(model: ElasticJointModel, x: ca.SX, p: ca.SX) -> dict:
    """SymPy symbol -> SX entry: x = [q1, q2, q1', q2'], p in model.params order."""
    syms = (*model.q1, *model.q2, *model.dq1, *model.dq2)
    out = {s: x[i] for i, s in enumerate(syms)}
    out.update({s: p[i] for i, s in enumerate(model.params)})
    return out


def _vec(items) -> ca.SX:
    return ca.vertcat(*items) if items else ca.SX(0, 1)


# --------------------------------------------------------------------------- (9)


def _ldl_solve(S: list[list[ca.SX]], r: list[ca.SX]) -> list[ca.SX]:
    """S z = r for symmetric positive definite S by S = L D L^T, in SX (no sqrt, no inverse).

    Structural zeros of S stay zeros (SX folds 0*x), so a sparse link block costs little.
    """
    n = len(r)
    L = [[ca.SX(0.0)] * n for _ in range(n)]
    d: list[ca.SX] = [ca.SX(0.0)] * n
    dinv: list[ca.SX] = [ca.SX(0.0)] * n
    for j in range(n):
        s = S[j][j]
        for k in range(j):
            s = s - L[j][k] * L[j][k] * d[k]
        d[j], dinv[j] = s, 1 / s
        for i in range(j + 1, n):
            s = S[i][j]
            for k in range(j):
                s = s - L[i][k] * L[j][k] * d[k]
            L[i][j] = s * dinv[j]
    y = list(r)
    for i in range(n):  # L y = r
        for k in range(i):
            y[i] = y[i] - L[i][k] * y[k]
    z = [y[i] * dinv[i] for i in range(n)]
    for i in reversed(range(n)):  # L^T z = D^-1 y
        for k in range(i + 1, n):
            z[i] = z[i] - L[k][i] * z[k]
    return z


def _b3_constant_diagonal(model: ElasticJointModel) -> bool:
    """(2): B3 constant and diagonal, as Tomei's model has it (checked, not assumed)."""
    n, B3 = model.n, model.B3
    coords = set(model.q) | set(model.dq)
    return all((B3[i, j] == 0) if i != j else not (B3[i, i].free_symbols & coords)
               for i in range(n) for j in range(n))


def forward_dynamics(model: ElasticJointModel, x: ca.SX, u: ca.SX, p: ca.SX) -> ca.SX:
    """x' of (9). B3 is constant diagonal, so q2'' = B3^-1 (rhs2 - B2^T q1'') and
    (B1 - B2 B3^-1 B2^T) q1'' = rhs1 - B2 B3^-1 rhs2: one n x n LDL^T, B never inverted.
    (A model whose B3 is not constant diagonal gets one LDL^T of the whole 2n x 2n B.)"""
    n = model.n
    dq = sp.Matrix(model.dq)
    q = sp.Matrix(model.q)
    h = model.C * dq + model.KE * q + model.e + model.F * dq  # (9) without B q'' and m
    schur = _b3_constant_diagonal(model)
    size = n if schur else 2 * n
    upper = [(i, j) for i in range(size) for j in range(i, size)]
    exprs = [model.B[i, j] for i, j in upper]
    if schur:
        exprs += list(model.B2) + [model.B3[i, i] for i in range(n)]
    vals = to_sx(exprs + list(h), _state_map(model, x, p))
    k = len(upper)
    Bs = [[ca.SX(0.0)] * size for _ in range(size)]
    for (i, j), v in zip(upper, vals[:k]):
        Bs[i][j] = Bs[j][i] = v
    h = vals[-2 * n:]
    rhs1 = [-h[i] for i in range(n)]
    rhs2 = [u[i] - h[n + i] for i in range(n)]  # m = [0; u]
    if not schur:
        return ca.vertcat(x[2 * n:], *_ldl_solve(Bs, rhs1 + rhs2))
    B1 = Bs
    B2 = [vals[k + i * n: k + (i + 1) * n] for i in range(n)]  # row-major, as list(Matrix)
    b3inv = [1 / v for v in vals[k + n * n: k + n * n + n]]
    w = [rhs2[j] * b3inv[j] for j in range(n)]  # B3^-1 rhs2
    S = [[B1[i][j] - sum((B2[i][k] * B2[j][k] * b3inv[k] for k in range(n)), ca.SX(0.0))
          for j in range(n)] for i in range(n)]
    r = [rhs1[i] - sum((B2[i][k] * w[k] for k in range(n)), ca.SX(0.0)) for i in range(n)]
    ddq1 = _ldl_solve(S, r)
    ddq2 = [w[j] - b3inv[j] * sum((B2[i][j] * ddq1[i] for i in range(n)), ca.SX(0.0))
            for j in range(n)]
    return ca.vertcat(x[2 * n:], *ddq1, *ddq2)


# --------------------------------------------------------------------------- (21)-(22), (33)


def _gravity_at_reference(model: ElasticJointModel, q10: ca.SX, p: ca.SX):
    """e1(q10) and diag(Ke) with the parameters p (the plant's, or the controller's p_hat)."""
    n = model.n
    symbols = {s: q10[i] for i, s in enumerate(model.q1)}
    symbols.update({s: p[i] for i, s in enumerate(model.params)})
    vals = to_sx(list(model.e1) + [model.Ke[i, i] for i in range(n)], symbols)
    return vals[:n], vals[n:]


def pd_law(model: ElasticJointModel, x, p_hat, KP, KD, q10) -> ca.SX:
    """(33): u = -KP (q2 - q20^) - KD q2' + e1^(q10), with (22) q20^ = q10 + Ke^-1 e1^(q10)."""
    n = model.n
    e1_ref, ke = _gravity_at_reference(model, q10, p_hat)
    q20 = ca.vertcat(*[q10[i] + e1_ref[i] / ke[i] for i in range(n)])  # (22) rotor set point
    q2, dq2 = x[n:2 * n], x[3 * n:]
    return -ca.mtimes(KP, q2 - q20) - ca.mtimes(KD, dq2) + ca.vertcat(*e1_ref)


def energy(model: ElasticJointModel, x, p) -> ca.SX:
    """T + U1 + U2 of (1), (3), (4)."""
    return to_sx([model.T + model.U1 + model.U2], _state_map(model, x, p))[0]


def lyapunov(model: ElasticJointModel, x, p, KP, q10) -> ca.SX:
    """(27): V = 1/2 q'^T B q' + P1(q) - P1(q0), P1 = 1/2 (q-q0)^T K (q-q0) + U1 - q^T e(q10).

    With d1 = q1 - q10, d2 = q2 - q20: (q-q0)^T K (q-q0) = (d1-d2)^T Ke (d1-d2) + d2^T KP d2,
    and P1(q) - P1(q0) = 1/2 (q-q0)^T K (q-q0) + U1(q1) - U1(q10) - d1^T e1(q10).
    """
    n = model.n
    sym = _state_map(model, x, p)
    ref = dict(sym)
    ref.update({s: q10[i] for i, s in enumerate(model.q1)})
    kin_U1, = to_sx([model.T + model.U1], sym)
    U1_ref, *rest = to_sx([model.U1] + list(model.e1) + [model.Ke[i, i] for i in range(n)], ref)
    e1_ref, ke = rest[:n], rest[n:]
    d1 = x[:n] - q10
    d2 = ca.vertcat(*[x[n + i] - q10[i] - e1_ref[i] / ke[i] for i in range(n)])  # (22)
    spring = sum(((d1[i] - d2[i]) ** 2 * ke[i] for i in range(n)), ca.SX(0.0))
    quad = spring + ca.dot(d2, ca.mtimes(KP, d2))
    return kin_U1 + quad / 2 - U1_ref - ca.dot(d1, ca.vertcat(*e1_ref))


# --------------------------------------------------------------------------- Functions


def build_functions(model: ElasticJointModel) -> dict[str, ca.Function]:
    """The six Functions of the table above, keyed by kind, named `<robot>_<kind>`.

    dyn, pd, energy, lyapunov are SX; closed_loop and rk4 are MX that call dyn and pd (and
    closed_loop four times), so that their C calls the same code instead of repeating it.
    `expanded(fn["closed_loop"])` is the SX form (for AD, the dt check and the lanes kernel).
    """
    s = _inputs(model)
    name = model.name
    fn: dict[str, ca.Function] = {}

    def make(kind, ins, out):
        fn[kind] = ca.Function(f"{name}_{kind}", ins, [out], list(IN_NAMES[kind]),
                               list(OUT_NAMES[kind]))

    def sx(kind):
        return [s.get(k) for k in IN_NAMES[kind]]

    make("dyn", sx("dyn"), forward_dynamics(model, s.x, s.u, s.p))
    make("pd", sx("pd"), pd_law(model, s.x, s.p_hat, s.KP, s.KD, s.q10))
    make("energy", sx("energy"), energy(model, s.x, s.p))
    make("lyapunov", sx("lyapunov"), lyapunov(model, s.x, s.p, s.KP, s.q10))
    m = {k: ca.MX.sym(k, *s.get(k).shape) for k in IN_NAMES["rk4"]}
    x, consts, dt = m["x"], [m[k] for k in IN_NAMES["closed_loop"][1:]], m["dt"]
    u = fn["pd"](x, m["p_hat"], m["KP"], m["KD"], m["q10"])
    make("closed_loop", [x, *consts], fn["dyn"](x, u, m["p"]))
    f = fn["closed_loop"]
    k1 = f(x, *consts)
    k2 = f(x + dt / 2 * k1, *consts)
    k3 = f(x + dt / 2 * k2, *consts)
    k4 = f(x + dt * k3, *consts)
    make("rk4", [x, *consts, dt], x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
    return fn


def expanded(f: ca.Function) -> ca.Function:
    """The SX form of a Function (an MX one expanded, common subexpressions merged)."""
    if f.is_a("SXFunction"):
        return f
    g = f.expand()
    ins = [g.sx_in(i) for i in range(g.n_in())]
    return ca.Function(f.name(), ins, [ca.cse(o) for o in g.call(ins)], f.name_in(),
                       f.name_out())


_built: dict[int, tuple[weakref.ref, dict]] = {}


def functions_of(model: ElasticJointModel) -> dict[str, ca.Function]:
    """build_functions, memoized per model object."""
    hit = _built.get(id(model))
    if hit is not None and hit[0]() is model:
        return hit[1]
    fn = build_functions(model)
    _built[id(model)] = (weakref.ref(model), fn)
    return fn


def casadi_functions(model_or_robot) -> dict[str, ca.Function]:
    """The CasADi Functions of a model, a Robot, a shipped name or a robot file, keyed by
    kind (see the module table), for your own optimal control or integrators:
    `f = casadi_functions("tomei1991")["dyn"]; f(x, u, p)`. For a Robot or a name they are
    loaded from its generated `.casadi` files (no SymPy); for a model, built from it."""
    if isinstance(model_or_robot, ElasticJointModel):
        return dict(functions_of(model_or_robot))
    from .simulate import as_robot

    robot = as_robot(model_or_robot)
    return load_functions(artifacts(robot), robot.name)


def save_functions(functions: dict[str, ca.Function], folder: str | Path) -> list[Path]:
    """Each Function as `<name>.casadi` (CasADi's own serialization; `casadi.Function.load`)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for kind in sorted(functions):
        path = folder / f"{functions[kind].name()}.casadi"
        functions[kind].save(str(path))
        paths.append(path)
    return paths


# --------------------------------------------------------------------------- C source


def _symbol_doc(model: ElasticJointModel) -> list[str]:
    n = model.n
    x = [s.name for s in (*model.q1, *model.q2, *model.dq1, *model.dq2)]
    return [
        f"robot {model.name}, variant {model.variant}: n = {n}, x has {4 * n}, p has "
        f"{len(model.params)} entries",
        "x     = [" + ", ".join(x) + "]",
        "        (q1 link angles, q2 rotor angles, then their velocities)",
        "p     = [" + ", ".join(s.name for s in model.params) + "]  (model.params order)",
        "p_hat = the controller's estimates, same order as p; (21) is p_hat = p",
        f"u     = [{', '.join(f'u_{i + 1}' for i in range(n))}]  (rotor torques, m = [0; u])",
        f"KP, KD: {n} x {n} gains, column-major; q10: {n} link set points; dt: step (s)",
    ]


def header_comment(model: ElasticJointModel, functions: dict[str, ca.Function]) -> str:
    lines = ["flexjoint generated code: edit nothing here, run `python derive/build.py`.",
             "Tomei, A Simple PD Controller for Robots with Elastic Joints, IEEE TAC 36(10), 1991.",
             ""]
    lines += _symbol_doc(model)
    lines.append("")
    lines.append("Functions (CasADi calling convention: arg[], res[], iw, w, mem):")
    for kind in KINDS:
        f = functions[kind]
        sig = ", ".join(f"{f.name_in(i)}[{f.size1_in(i)}x{f.size2_in(i)}]" if f.size2_in(i) > 1
                        else f"{f.name_in(i)}[{f.size1_in(i)}]" for i in range(f.n_in()))
        lines.append(f"  {f.name()}({sig}) -> {f.name_out(0)}[{f.size1_out(0)}]")
        lines.append(f"      {SUMMARY[kind]}")
    lines.append(f"  {model.name}_lanes_*: closed_loop for {lanes.WIDTH} trajectories at once, "
                 "for the batch driver's RK4 (see the section below)")
    return "/*\n" + "\n".join((" * " + s).rstrip() for s in lines) + "\n */\n"


@dataclass(frozen=True)
class Generated:
    """The files of generated/<robot>/, name -> bytes, and the manifest as a dict."""

    name: str
    files: dict[str, bytes]
    manifest: dict


def _casadi_source(name: str, functions: dict[str, ca.Function], tmp: Path) -> tuple[str, str]:
    opts = {"with_header": True, "static_aux": True, "inline_aux": True, "verbose": False}
    cg = ca.CodeGenerator(f"{name}.c", opts)
    for kind in KINDS:  # collect every function first, generate once
        cg.add(functions[kind])
    cg.generate(str(tmp) + "/")
    return (tmp / f"{name}.c").read_text(), (tmp / f"{name}.h").read_text()


def operation_counts(model: ElasticJointModel, functions: dict[str, ca.Function]) -> dict:
    n = model.n
    sym = [model.B[i, j] for i in range(2 * n) for j in range(i, 2 * n)]
    h = list(model.C * sp.Matrix(model.dq) + model.KE * sp.Matrix(model.q) + model.e)
    counts = {
        "sympy_B_C_e_before_cse": count_ops(sym + h),
        "sympy_B_C_e_after_cse": _cse_ops(sym + h),
    }
    for kind in KINDS:  # SX instructions, of the expanded form for the MX ones
        counts[f"{kind}_sx_instructions"] = int(expanded(functions[kind]).n_instructions())
    return counts


def _cse_ops(exprs) -> int:
    repl, red = sp.cse(exprs, order="canonical")
    return count_ops([r for _, r in repl] + list(red))


def generate(model: ElasticJointModel, *, inputs_hash: str, properties: dict | None) -> Generated:
    """Everything build.py writes for one robot; deterministic for the same inputs."""
    functions = functions_of(model)
    name = model.name
    with tempfile.TemporaryDirectory(prefix="flexjoint-") as tmp:
        c_src, h_src = _casadi_source(name, functions, Path(tmp))
        serialized = {}
        for kind in KINDS:
            path = Path(tmp) / f"{name}_{kind}.casadi"
            functions[kind].save(str(path))
            serialized[path.name] = path.read_bytes()
    kernel = lanes.emit(expanded(functions["closed_loop"]), name, state_input=0)
    banner = header_comment(model, functions)
    c_text = banner + "\n" + c_src + "\n" + kernel.source
    guard = f"FLEXJOINT_{name.upper()}_H"
    h_text = "\n".join([banner, f"#ifndef {guard}", f"#define {guard}", "", h_src,
                        "#ifdef __cplusplus", 'extern "C" {', "#endif", kernel.header,
                        "#ifdef __cplusplus", "}", "#endif", f"#endif /* {guard} */", ""])
    files = {f"{name}.c": c_text.encode(), f"{name}.h": h_text.encode(), **serialized}

    manifest = {
        "robot": name,
        "variant": model.variant,
        "n": model.n,
        "inputs_sha256": inputs_hash,
        "generator_version": GENERATOR_VERSION,
        "sympy": sp.__version__,
        "casadi": ca.__version__,
        "state": [s.name for s in (*model.q1, *model.q2, *model.dq1, *model.dq2)],
        "params": [s.name for s in model.params],
        "functions": {
            f.name(): {"in": [f.name_in(i) for i in range(f.n_in())],
                       "in_shapes": [[f.size1_in(i), f.size2_in(i)] for i in range(f.n_in())],
                       "out": [f.name_out(i) for i in range(f.n_out())],
                       "summary": SUMMARY[kind]}
            for kind, f in sorted(functions.items())
        },
        "lanes": kernel.info,
        "operation_counts": operation_counts(model, functions),
        "properties": stable_properties(properties) if properties else None,
        "files_sha256": {k: hashlib.sha256(v).hexdigest() for k, v in sorted(files.items())},
    }
    files["manifest.json"] = (json.dumps(manifest, indent=2, sort_keys=True) + "\n").encode()
    return Generated(name, files, manifest)


# --------------------------------------------------------------------------- inputs, files

def stable_properties(report: dict) -> dict:
    """The property report without its timings, so that a rebuild gives the same bytes."""
    if isinstance(report, dict):
        return {k: stable_properties(v) for k, v in sorted(report.items()) if k != "seconds"}
    if isinstance(report, list):
        return [stable_properties(v) for v in report]
    return report


def write_artifacts(model: ElasticJointModel, folder: Path, *, inputs_hash: str,
                    properties: dict | None) -> Generated:
    g = generate(model, inputs_hash=inputs_hash, properties=properties)
    write_files(g.files, folder)
    return g


# --------------------------------------------------------------------------- generated/

README_NAME = "README.md"


def build_robot(robot, *, properties: bool = True) -> Generated:
    """The files of generated/<robot>/ for a robot in its file's own variant."""
    from .model import derive
    from .properties import check_properties

    model = derive(robot)
    report = check_properties(model).to_dict() if properties else None
    return generate(model, inputs_hash=inputs_hash(robot), properties=report)


def readme(manifests: list[dict]) -> bytes:
    """generated/README.md: what is here and how it is made (no dates: same inputs, same bytes)."""
    lines = [
        "# generated/ (do not edit: written by `python derive/build.py`)",
        "",
        "One folder per robot file in `derive/robots/`, in that file's own variant. Each holds",
        "",
        "- `<robot>.c`, `<robot>.h`: one CasADi CodeGenerator over the six functions below, then",
        f"  the closed loop for {lanes.WIDTH} trajectories at once (`<robot>_lanes_*`, SIMD across",
        "  a batch, emitted by `flexjoint.lanes` from CasADi's instruction list, stepped by the",
        "  RK4 of the batch driver);",
        "- `<robot>_<kind>.casadi`: the same functions serialized (`casadi.Function.load`);",
        "- `manifest.json`: the hash of the inputs (robot file, variant, generator source), the",
        "  SymPy and CasADi versions, operation counts, the property report, file hashes.",
        "",
        "`python derive/build.py --check` fails when a folder is stale. flexjoint compiles a",
        "folder once, with its batch driver, into a cache (`flexjoint.compiled`).",
        "",
        "| function | inputs | output | what |",
        "|---|---|---|---|",
    ]
    for kind in KINDS:
        lines.append(f"| `<robot>_{kind}` | {', '.join(IN_NAMES[kind])} | {OUT_NAMES[kind][0]} "
                     f"| {SUMMARY[kind].replace('|', '/')} |")
    lines += [
        "",
        "x = [q1, q2, q1', q2'] (4n), p = the robot's parameters in `model.params` order (see",
        "each manifest's `params`), p_hat the controller's estimates in the same order, KP and",
        "KD n x n column-major, q10 the link set point, dt the step.",
        "",
        "| robot | n | variant | inputs sha256 | rk4 SX instructions | lanes closed-loop "
        "instructions |",
        "|---|---|---|---|---|---|",
    ]
    for m in sorted(manifests, key=lambda m: m["robot"]):
        lines.append(f"| {m['robot']} | {m['n']} | {m['variant']} | `{m['inputs_sha256'][:16]}` "
                     f"| {m['operation_counts']['rk4_sx_instructions']} "
                     f"| {m['lanes']['rhs_instructions']} |")
    return ("\n".join(lines) + "\n").encode()


def shipped_robots(robot_dir: Path) -> list:
    from .robot import load_robot

    return [load_robot(p) for p in sorted(Path(robot_dir).glob("*.toml"))]


def check_generated(root: Path, robots: list, *, full: bool = False) -> list[str]:
    """What is stale in generated/ (empty when up to date). The fast check compares the
    manifests' input hashes and file hashes; `full` also regenerates and compares bytes."""
    problems: list[str] = []
    manifests = []
    names = {r.name for r in robots}
    for r in robots:
        folder = root / r.name
        m = _manifest(folder)
        if m is None:
            problems.append(f"{r.name}: no {folder.name}/manifest.json")
            continue
        manifests.append(m)
        if m.get("inputs_sha256") != inputs_hash(r):
            problems.append(f"{r.name}: the robot file or the generator changed since "
                            "generated/ was written")
        want = m.get("files_sha256", {})
        have = {p.name for p in folder.iterdir() if p.is_file()} - {"manifest.json"}
        for extra in sorted(have - set(want)):
            problems.append(f"{r.name}: {extra} is not in the manifest")
        for fname, digest in sorted(want.items()):
            p = folder / fname
            if not p.is_file():
                problems.append(f"{r.name}: {fname} is missing")
            elif hashlib.sha256(p.read_bytes()).hexdigest() != digest:
                problems.append(f"{r.name}: {fname} was edited (its hash is not the manifest's)")
        if full and not problems:
            g = build_robot(r)
            for fname, data in sorted(g.files.items()):
                p = folder / fname
                if not p.is_file() or p.read_bytes() != data:
                    problems.append(f"{r.name}: {fname} differs from a fresh build")
    for p in sorted(root.iterdir()) if root.is_dir() else ():
        if p.is_dir() and p.name not in names:
            problems.append(f"{p.name}/: no robot file derive/robots/{p.name}.toml")
    if len(manifests) == len(robots):
        rd = root / README_NAME
        if not rd.is_file() or rd.read_bytes() != readme(manifests):
            problems.append(f"{README_NAME} is not the one build.py writes")
    return problems


def _manifest(folder: Path) -> dict | None:
    try:
        return json.loads((folder / "manifest.json").read_text())
    except (OSError, ValueError):
        return None


def write_generated(root: Path, robots: list, *, log=None) -> list[Generated]:
    """Regenerate generated/: every robot's folder, the README; folders of removed robots go."""
    import shutil

    root.mkdir(parents=True, exist_ok=True)
    out = []
    for r in robots:
        g = build_robot(r)
        write_files(g.files, root / r.name)
        out.append(g)
        if log:
            log(f"{r.name}: {len(g.files)} files, rk4 "
                f"{g.manifest['operation_counts']['rk4_sx_instructions']} SX instructions, "
                f"properties {'hold' if g.manifest['properties']['holds'] else 'FAIL'}")
    names = {r.name for r in robots}
    for p in sorted(root.iterdir()):
        if p.is_dir() and p.name not in names:
            shutil.rmtree(p)
    (root / README_NAME).write_bytes(readme([g.manifest for g in out]))
    return out
