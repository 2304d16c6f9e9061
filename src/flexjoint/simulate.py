"""Closed-loop simulation of (9) under the PD law (33) by RK4, compiled, one run or a batch.

    sim = simulate("tomei1991")                     # Sec. V run 1, the experiment table
    p0 = parameter_vector("tomei1991", "payload_0kg", stiffness_scale=1.1)
    sim = simulate("tomei1991", params=p0, estimates=parameter_vector("tomei1991"))  # run 2

The time loop and the batch loop run in C (csrc/fj_batch.c) on all cores; each block of
lanes.WIDTH trajectories is stepped by SIMD code. Inputs broadcast: each of x0, params,
estimates, KP, KD, q10 is either one value for every trajectory or a batch of B.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from .errors import UsageError
from .robot import Robot, load_robot, natural_key, parse_robot

ENGINES = ("auto", "lanes", "casadi")


# --------------------------------------------------------------------------- what to simulate


def _is_model(obj) -> bool:
    """isinstance(obj, ElasticJointModel) without importing SymPy: no model before model.py."""
    mod = sys.modules.get("flexjoint.model")
    return mod is not None and isinstance(obj, mod.ElasticJointModel)


def as_robot(obj) -> Robot:
    """A shipped name, a path to a robot file, a Robot, or a model derived from a robot."""
    if isinstance(obj, Robot):
        return obj
    if isinstance(obj, (str, Path)):
        return load_robot(obj)
    robot = getattr(obj, "robot", None)
    if isinstance(robot, Robot):
        return robot
    raise UsageError(f"expected a robot name, a robot file, a Robot or a model, got "
                     f"{type(obj).__name__}")


@lru_cache(maxsize=16)
def _derive_cached(key: str, robot: Robot):
    from .model import derive

    return derive(robot)


def as_model(obj):
    """An ElasticJointModel for obj (derived once per robot description and variant)."""
    if _is_model(obj):
        return obj
    from .compiled import inputs_hash

    robot = as_robot(obj)
    return _derive_cached(inputs_hash(robot), robot)


def parameter_vector(robot_or_model, parameter_set: str | None = None,
                     stiffness_scale: float = 1.0) -> np.ndarray:
    """The plant's parameter vector p (model.params order) of a parameter set of the robot
    file (default: the robot's chosen set), with the stiffnesses of Ke scaled by
    `stiffness_scale` (the paper's run 2: the 0 kg set, Ke 10 % above nominal)."""
    robot = _robot_with_set(robot_or_model, parameter_set)
    values = dict(robot.parameters)
    names = sorted(values, key=natural_key)
    if stiffness_scale != 1.0:
        for k in set(stiffness_parameters(robot, robot_or_model)):
            values[k] *= float(stiffness_scale)
    return np.array([values[k] for k in names], dtype=float)


def _robot_with_set(obj, parameter_set: str | None) -> Robot:
    if _is_model(obj) and obj.robot is None:
        if parameter_set not in (None, obj.parameter_set):
            raise UsageError(f"model {obj.name} has no robot file to take set "
                             f"{parameter_set!r} from")
        return Robot(name=obj.name, kind="lumped", n=obj.n, file=obj.file, title=obj.name,
                     source="", variant=obj.variant, variants=(obj.variant,),
                     parameter_set=obj.parameter_set, parameter_sets=(obj.parameter_set,),
                     payloads={}, parameters=obj.values)
    robot = as_robot(obj)
    if parameter_set is None or parameter_set == robot.parameter_set:
        return robot
    return parse_robot(dict(robot.raw), robot.file, parameter_set=parameter_set,
                       variant=robot.variant)


def stiffness_parameters(robot: Robot, obj=None) -> list[str]:
    """The parameter of each k_i of Ke, joint by joint; a Ke entry that is not a plain
    parameter, or a parameter that also enters B, e or F, makes scaling ambiguous."""
    obj = robot if obj is None else obj
    if _is_model(obj) or robot.kind != "lumped":
        m = obj if _is_model(obj) else as_model(robot)
        ke = [m.Ke[i, i] for i in range(m.n)]
        names = [s.name if s.is_Symbol else None for s in ke]
        text = [str(s) for s in ke]
        elsewhere = {s.name for x in (m.B, m.e, m.F) for s in x.free_symbols}
    else:
        names = [k if k in robot.parameters else None for k in robot.Ke]
        text = list(robot.Ke)
        elsewhere = _names_in(robot)
    for i, (k, t) in enumerate(zip(names, text)):
        if k is None:
            raise UsageError(f"{robot.file}: Ke[{i + 1}] = {t} is not a plain parameter, so "
                             "scaling the stiffness is ambiguous; pass params yourself")
        if k in elsewhere:
            raise UsageError(f"{robot.file}: stiffness parameter {k} also enters B, e or F, so "
                             "scaling it is ambiguous; pass params yourself")
    return names


def _names_in(robot: Robot) -> set[str]:
    """Symbols of B, e and F in a lumped robot file (flexjoint.expr does the reading)."""
    from . import expr

    texts = [v for row in (robot.B1 or ()) for v in row] + [v for row in (robot.B2 or ())
                                                            for v in row]
    texts += list(robot.B3 or ()) + [robot.U1 or "0"] + list(robot.e1 or ())
    texts += [v for row in (robot.F or ()) for v in row]
    return set().union(*(expr.names(expr.parse(t)) for t in texts))


# --------------------------------------------------------------------------- results


@dataclass
class Trajectory:
    """One trajectory of a Simulation: arrays (T, n), final_state (4n,)."""

    t: np.ndarray
    q1: np.ndarray
    q2: np.ndarray
    dq1: np.ndarray
    dq2: np.ndarray
    u: np.ndarray
    final_state: np.ndarray
    failed: bool
    failed_at: float


@dataclass
class Simulation:
    """A batch of B closed-loop runs sampled at T times t = 0, every dt, ..., <= t_end.

    q1, q2, dq1, dq2, u: (B, T, n); final_state: (B, 4n) = [q1, q2, q1', q2'] at t_end;
    failed: (B,) True where the state turned non-finite, failed_at: the time of that step
    (nan otherwise); a failed trajectory's samples from then on and its final_state are nan.
    The arrays are always batched; `sim[i]` (or `sim.trajectory(i)`) gives trajectory i with
    (T, n) arrays, and for a run whose inputs were all single (`sim.single`), `sim[0]` is it.
    """

    t: np.ndarray
    q1: np.ndarray
    q2: np.ndarray
    dq1: np.ndarray
    dq2: np.ndarray
    u: np.ndarray
    final_state: np.ndarray
    failed: np.ndarray
    failed_at: np.ndarray
    robot: str
    dt: float
    t_end: float
    x0: np.ndarray  # (B, 4n)
    params: np.ndarray  # (B, P)
    estimates: np.ndarray  # (B, P)
    KP: np.ndarray  # (B, n, n)
    KD: np.ndarray  # (B, n, n)
    q10: np.ndarray  # (B, n)
    single: bool
    seconds: float  # wall time of the C loop
    engine: str

    @property
    def batch(self) -> int:
        return self.final_state.shape[0]

    @property
    def n(self) -> int:
        return self.q10.shape[1]

    @property
    def final_link_error(self) -> np.ndarray:
        """q1(t_end) - q10, (B, n)."""
        return self.final_state[:, : self.n] - self.q10

    def trajectory(self, i: int = 0) -> Trajectory:
        return Trajectory(self.t, self.q1[i], self.q2[i], self.dq1[i], self.dq2[i], self.u[i],
                          self.final_state[i], bool(self.failed[i]), float(self.failed_at[i]))

    def __getitem__(self, i: int) -> Trajectory:
        return self.trajectory(i)

    def __len__(self) -> int:
        return self.batch

    def x(self) -> np.ndarray:
        """The sampled state [q1, q2, q1', q2'] as one array (B, T, 4n)."""
        return np.concatenate([self.q1, self.q2, self.dq1, self.dq2], axis=2)

    @property
    def steps_per_second(self) -> float:
        steps = self.batch * round(self.t_end / self.dt)
        return steps / self.seconds if self.seconds > 0 else float("nan")


# --------------------------------------------------------------------------- inputs


def _batched(value, shape: tuple[int, ...], name: str) -> np.ndarray:
    """value of `shape` or a batch (B, *shape) -> (B or 1, *shape), finite."""
    a = np.asarray(value, dtype=float)
    if a.shape == shape:
        a = a[None]
    elif a.ndim != len(shape) + 1 or a.shape[1:] != shape or a.shape[0] < 1:
        want = "x".join(map(str, shape))
        raise UsageError(f"{name} must have shape ({want}) or (B, {want}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise UsageError(f"{name} has entries that are not finite")
    return a


def _gain(value, n: int, name: str) -> np.ndarray:
    """(n,) diagonal, (n, n) matrix, (B, n) diagonals, (B, n, n) matrices, or a scalar."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = a * np.eye(n)
    if a.shape == (n,):
        a = np.diag(a)
    if a.shape == (n, n):
        a = a[None]
    elif a.ndim == 2 and a.shape[1] == n:
        a = np.einsum("bi,ij->bij", a, np.eye(n))
    if a.ndim != 3 or a.shape[1:] != (n, n):
        raise UsageError(f"{name} must be (n,), (n, n), (B, n) or (B, n, n) with n = {n}, "
                         f"got {np.shape(value)}")
    if not np.all(np.isfinite(a)):
        raise UsageError(f"{name} has entries that are not finite")
    return a


def _batch_size(arrays: dict[str, np.ndarray]) -> int:
    sizes = {k: a.shape[0] for k, a in arrays.items() if a.shape[0] != 1}
    if len(set(sizes.values())) > 1:
        raise UsageError("batch sizes differ: " + ", ".join(f"{k} has {v}"
                                                            for k, v in sorted(sizes.items())))
    return next(iter(sizes.values()), 1)


def _steps(dt: float, t_end: float) -> int:
    if not (dt > 0 and t_end > 0 and np.isfinite(dt) and np.isfinite(t_end)):
        raise UsageError(f"dt and t_end must be positive, got dt = {dt}, t_end = {t_end}")
    n = round(t_end / dt)
    if n < 1 or abs(n * dt - t_end) > 1e-9 * t_end:
        raise UsageError(f"t_end = {t_end} is not a whole number of steps dt = {dt}")
    return n


# --------------------------------------------------------------------------- the dt check


def check_step(functions, x0, c_inputs: dict[str, np.ndarray], dt: float) -> float:
    """Refuse dt when RK4 is unstable for the fastest mode of the closed loop linearized at
    the start of any trajectory; returns the largest stable dt. Trajectories whose
    linearization is not finite are left to the run (which reports them)."""
    from .stability import stable_dt

    f = functions["closed_loop"]
    args = [x0] + [c_inputs[f.name_in(i)] for i in range(1, f.n_in())]
    nx = x0.shape[1]
    J = evaluate_rows(_linearization(f), args).reshape(-1, nx, nx).transpose(0, 2, 1)
    ok = np.all(np.isfinite(J), axis=(1, 2))
    if not ok.any():
        return np.inf
    lam = np.linalg.eigvals(J[ok])
    limits = stable_dt(lam)
    worst = np.unravel_index(np.argmin(limits), limits.shape)
    dt_max = float(limits[worst])
    if dt > dt_max * (1 + 1e-12):
        which = int(np.flatnonzero(ok)[worst[0]])
        mode = lam[worst]
        raise UsageError(
            f"dt = {dt:g} s is outside RK4's stability region for the closed loop linearized "
            f"at the start (trajectory {which}: fastest mode lambda = {mode.real:.4g}"
            f"{mode.imag:+.4g}j 1/s, |lambda| dt = {abs(mode) * dt:.3g}); the largest stable "
            f"dt is {dt_max:.4g} s")
    return dt_max


_jacobians: dict[int, tuple] = {}


def _linearization(f):
    """d closed_loop / dx as an SX Function of the same inputs (one per Function object)."""
    import casadi as ca

    hit = _jacobians.get(id(f))
    if hit is None or hit[0] is not f:
        g = f if f.is_a("SXFunction") else f.expand()
        x = ca.SX.sym("x", g.size1_in(0))
        ins = [x] + [ca.SX.sym(g.name_in(i), g.sparsity_in(i)) for i in range(1, g.n_in())]
        hit = (f, ca.Function("linearized", ins, [ca.jacobian(g(*ins), x)]))
        _jacobians[id(f)] = hit
    return hit[1]


_CHUNK = 1024
_maps: dict[tuple, tuple] = {}


def evaluate_rows(f, args: list[np.ndarray]) -> np.ndarray:
    """f at every row b of its inputs args[i] (B or 1, ...) -> (B, nnz of the output), in
    column-major order. A batch whose rows are all equal (one controller for every plant) is
    evaluated once; others in chunks through one cached f.map."""
    B = max(a.shape[0] for a in args)
    flat = [np.broadcast_to(a.reshape(a.shape[0], -1, order="C") if a.ndim == 2 else
                            a.transpose(0, 2, 1).reshape(a.shape[0], -1), (B, a[0].size))
            for a in args]
    rows = np.concatenate(flat, axis=1)
    same = bool(np.all(rows == rows[:1]))
    uniq = rows[:1] if same else rows
    out = np.empty((uniq.shape[0], f.numel_out(0)))
    sizes = np.cumsum([0] + [a[0].size for a in args])
    for start in range(0, uniq.shape[0], _CHUNK):
        part = uniq[start:start + _CHUNK]
        k = part.shape[0]
        key = (id(f), min(_CHUNK, k))
        hit = _maps.get(key)
        if hit is None or hit[0] is not f:
            hit = (f, f.map(key[1], "serial"))
            _maps[key] = hit
        m = hit[1]
        if k < key[1]:  # a short last chunk: pad with its first row
            part = np.vstack([part, np.repeat(part[:1], key[1] - k, axis=0)])
        ins = []
        for i in range(f.n_in()):
            block = part[:, sizes[i]:sizes[i + 1]]
            r, c = f.size1_in(i), f.size2_in(i)
            ins.append(block.reshape(-1, c, r).transpose(2, 0, 1).reshape(r, -1) if c > 1
                       else block.T)
        res = np.asarray(m(*ins)).reshape(f.size1_out(0), -1, f.size2_out(0))
        out[start:start + k] = res.transpose(1, 2, 0).reshape(key[1], -1)[:k]
    return np.broadcast_to(out, (B, out.shape[1])) if same else out


# --------------------------------------------------------------------------- simulate


def _source(robot):
    """(folder of generated code, name, the CasADi Functions, Robot or None)."""
    from .compiled import artifacts, load_functions

    if _is_model(robot) and robot.robot is None:
        from .functions import functions_of

        return _model_artifacts(robot), robot.name, functions_of(robot), None
    r = as_robot(robot)
    folder = artifacts(r)
    return folder, r.name, load_functions(folder, r.name), r


_model_folders: dict[int, tuple] = {}


def _model_artifacts(model) -> Path:
    """Generated code of a model that has no robot file, cached by its C source."""
    import hashlib
    import weakref

    from .codegen import generate, write_files
    from .compiled import cache_dir, read_manifest

    hit = _model_folders.get(id(model))
    if hit is not None and hit[0]() is model:
        return hit[1]
    g = generate(model, inputs_hash="model-without-robot-file", properties=None)
    h = hashlib.sha256(g.files[f"{model.name}.c"]).hexdigest()[:16]
    folder = cache_dir() / "src" / f"{model.name}-model-{h}"
    if read_manifest(folder) is None:
        write_files(g.files, folder)
    _model_folders[id(model)] = (weakref.ref(model), folder)
    return folder


def _check_order(folder: Path, robot: Robot) -> None:
    """parameter_vector's order is the generated code's p (model.params), or it is a bug."""
    from .compiled import read_manifest

    names = (read_manifest(folder) or {}).get("params")
    if names is not None and names != sorted(robot.parameters, key=natural_key):
        raise UsageError(f"{folder}: the generated code's parameters {names} are not "
                         f"{robot.file}'s; rebuild it (flexjoint build)")


def _threads(threads: int | None) -> int:
    if threads is None:
        try:
            return len(os.sched_getaffinity(0))
        except AttributeError:
            return os.cpu_count() or 1
    if int(threads) < 1:
        raise UsageError(f"threads must be >= 1, got {threads}")
    return int(threads)


def simulate(robot, *, x0=None, params=None, estimates=None, KP=None, KD=None, q10=None,
             dt=None, t_end=None, every: int = 1, threads: int | None = None,
             progress: bool | Callable[[float], None] | None = None, engine: str = "auto",
             check_dt: bool = True) -> Simulation:
    """RK4 runs of the closed loop (9) + (33); see the module doc and `Simulation`.

    robot: a shipped name, a robot file, a Robot or an ElasticJointModel. x0: (4n,) or
    (B, 4n), default the experiment's start. params: (P,) or (B, P) in model.params order,
    default the robot's chosen set. estimates: the controller's p_hat of (33), default
    params (which is (21)). KP, KD: (n,) diagonal, (n, n), or batched (B, n) / (B, n, n);
    q10: (n,) or (B, n); dt, t_end: defaults from the robot's [experiment]. every: keep one
    sample in `every` steps. threads: default all cores. progress: True for a bar on
    stderr, or a callable given the fraction done. engine: "lanes" (SIMD across
    trajectories), "casadi" (CasADi's generated rk4, one trajectory per call), or "auto"
    (lanes for 4 trajectories or more, where its blocks of 8 pay off).
    check_dt: refuse a dt outside RK4's stability region (UsageError).
    """
    if engine not in ENGINES:
        raise UsageError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    folder, name, functions, rob = _source(robot)
    f = functions["rk4"]
    nx, P = f.size1_in(0), f.size1_in(1)
    n = nx // 4
    exp = rob.experiment if rob is not None else None

    def default(value, key):
        if value is not None:
            return value
        if exp is None:
            raise UsageError(f"{name} has no [experiment] table: pass {key} yourself")
        return getattr(exp, key)

    if x0 is None:
        x0 = [*default(None, "q1_start"), *exp.q2_start, *exp.dq1_start, *exp.dq2_start]
    if params is None:
        params = parameter_vector(rob if rob is not None else robot)
        if rob is not None:
            _check_order(folder, rob)
    arrays = {
        "x0": _batched(x0, (nx,), "x0"),
        "params": _batched(params, (P,), "params"),
        "KP": _gain(default(KP, "KP"), n, "KP"),
        "KD": _gain(default(KD, "KD"), n, "KD"),
        "q10": _batched(default(q10, "q10"), (n,), "q10"),
    }
    arrays["estimates"] = _batched(estimates, (P,), "estimates") if estimates is not None \
        else arrays["params"]
    B = _batch_size(arrays)
    single = all(a.shape[0] == 1 for a in arrays.values())
    dt = float(default(dt, "dt"))
    t_end = float(default(t_end, "t_end"))
    N = _steps(dt, t_end)
    every = int(every)
    if every < 1:
        raise UsageError(f"every must be >= 1, got {every}")
    full = {k: np.broadcast_to(a, (B, *a.shape[1:])) for k, a in arrays.items()}
    c_inputs = {"p": full["params"], "p_hat": full["estimates"], "KP": full["KP"],
                "KD": full["KD"], "q10": full["q10"], "dt": np.full((B, 1), dt)}
    if check_dt:
        check_step(functions, np.ascontiguousarray(full["x0"]), c_inputs, dt)

    from .compiled import library

    lib = library(folder, name)
    if engine == "auto":
        engine = "lanes" if B >= lib.width // 2 else "casadi"
    T = N // every + 1
    state, out, failed, seconds = _run(lib, f, engine, full["x0"], c_inputs, N, every, T,
                                       _threads(threads), _progress(progress, B * N))
    bad = failed >= 0
    final = state.copy()
    final[bad] = np.nan
    q1, q2, dq1, dq2 = (out[:, :, i * n:(i + 1) * n] for i in range(4))
    u = _control(functions["pd"], full, q2, dq2, B)
    return Simulation(
        t=np.arange(T) * every * dt, q1=q1, q2=q2, dq1=dq1, dq2=dq2, u=u, final_state=final,
        failed=bad, failed_at=np.where(bad, failed * dt, np.nan), robot=name, dt=dt,
        t_end=t_end, x0=np.array(full["x0"]), params=np.array(full["params"]),
        estimates=np.array(full["estimates"]), KP=np.array(full["KP"]),
        KD=np.array(full["KD"]), q10=np.array(full["q10"]), single=single, seconds=seconds,
        engine=engine)


def _run(lib, f, engine, x0, c_inputs, N, every, T, threads, bar):
    """The C loops (csrc/fj_batch.c): N steps of every trajectory, in chunks for the bar.
    Returns the final state, the samples (B, T, nx), the failing steps (-1: none), seconds."""
    from .compiled import Job

    B, nx = x0.shape
    # one row of constants per trajectory, in rk4's input order; matrices column-major
    order = [f.name_in(i) for i in range(1, f.n_in())]
    cols = [np.asarray(c_inputs[k]).transpose(0, 2, 1).reshape(B, -1)
            if np.ndim(c_inputs[k]) == 3 else np.asarray(c_inputs[k]) for k in order]
    c = np.ascontiguousarray(np.concatenate(cols, axis=1))
    if c.shape[1] != lib.nc + 1 or nx != lib.nx:  # the kernel's constants, then dt
        raise UsageError(f"{lib.path}: the compiled kernel expects {lib.nc} constants and "
                         f"{lib.nx} states, not {c.shape[1] - 1} and {nx}")
    try:
        out = np.full((B, T, nx), np.nan)
    except MemoryError:
        gb = B * T * nx * 8 / 2**30
        raise UsageError(f"the samples of {B} runs at {T} times need {gb:.1f} GiB: keep fewer "
                         f"(every = {max(1, N // 10)} keeps 11 per run, every = {N} only the "
                         "start and the end)") from None
    state = np.array(x0, dtype=float, order="C")
    out[:, 0, :] = state
    failed = np.full(B, -1, dtype=np.int64)
    job = Job(width=lib.width, n_inv=lib.n_inv, n_c_lanes=lib.nc, nx=nx, nc=c.shape[1],
              batch=B, n_samples=T, every=every, threads=threads)
    if engine == "lanes":
        job.setup, job.rhs = lib.setup, lib.rhs
    else:
        job.rk4 = lib.rk4
        job.sz_arg, job.sz_res, job.sz_iw, job.sz_w = lib.work
        job.n_c_inputs = len(order)
        for i, o in enumerate(np.cumsum([0] + [cc.shape[1] for cc in cols[:-1]])):
            job.c_offsets[i] = int(o)
    job.state, job.c, job.out = state.ctypes.data, c.ctypes.data, out.ctypes.data
    job.failed = failed.ctypes.data
    chunk = N if bar is None else max(1, min(N, -(-N // 100)))
    t0 = time.perf_counter()
    k = 0
    while k < N:
        job.k0, job.k1 = k, min(N, k + chunk)
        lib.run(job)  # ctypes releases the GIL
        k = job.k1
        if bar is not None:
            bar(k / N, time.perf_counter() - t0)
    seconds = time.perf_counter() - t0
    if bar is not None:
        bar.close()
    return state, out, failed, seconds


def _control(pd, full, q2, dq2, B) -> np.ndarray:
    """u of (33) at every sample. (33) is affine in the state: u = u0 - KP q2 - KD q2' with
    u0 = KP q20^ + e1^(q10) the law at x = 0, taken from the CasADi Function once per run."""
    zero = np.zeros((1, pd.size1_in(0)))
    u0 = evaluate_rows(pd, [zero, full["estimates"], full["KP"], full["KD"], full["q10"]])
    u0 = np.broadcast_to(u0, (B, u0.shape[1]))
    return (u0[:, None, :] - np.einsum("bij,btj->bti", full["KP"], q2)
            - np.einsum("bij,btj->bti", full["KD"], dq2))


# --------------------------------------------------------------------------- progress


class _Bar:
    def __init__(self, total_steps: int, stream=sys.stderr):
        self.total, self.stream = total_steps, stream

    def __call__(self, frac: float, seconds: float) -> None:
        width = 30
        fill = int(round(frac * width))
        rate = frac * self.total / seconds if seconds > 0 else 0.0
        self.stream.write(f"\r[{'#' * fill}{' ' * (width - fill)}] {100 * frac:5.1f}%  "
                          f"{rate:.3g} RK4 steps/s")
        self.stream.flush()

    def close(self) -> None:
        self.stream.write("\n")
        self.stream.flush()


class _Callback:
    def __init__(self, fn):
        self.fn = fn

    def __call__(self, frac: float, seconds: float) -> None:
        self.fn(frac)

    def close(self) -> None:
        pass


def _progress(progress, total_steps: int):
    if progress is None or progress is False:
        return None
    if progress is True:
        return _Bar(total_steps)
    if callable(progress):
        return _Callback(progress)
    raise UsageError("progress must be True, False, None or a callable")
