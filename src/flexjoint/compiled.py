"""Generated code on disk, compiled once, cached by content hash, loaded with ctypes.

Where the code of a robot comes from (`artifacts`):

- a shipped robot in its file's own variant: `generated/<robot>/`, committed and shipped in
  the wheel as `flexjoint/_generated` (an editable install reads the repository's folder),
  used when its manifest's `inputs_sha256` matches the robot file and this flexjoint;
- anything else (a variant, your own robot file, a stale generated/): generated on demand
  into `<cache>/src/<robot>-<hash>/`, the same layout.

The shared library (`library`) is the generated `<robot>.c` plus `csrc/fj_batch.c`, built
by `cc` (or $CC) into `<cache>/lib/<robot>-<hash>.so`, the hash taken over the C sources,
the flags and the compiler's version: compiled on first use, never again after that.
<cache> is $FLEXJOINT_CACHE, else $XDG_CACHE_HOME/flexjoint, else ~/.cache/flexjoint.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import shutil
import subprocess
import tempfile
import threading
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from .errors import FlexjointError

PACKAGE = Path(__file__).parent
CSRC = PACKAGE / "csrc"
DRIVER = CSRC / "fj_batch.c"
CFLAGS = ("-O3", "-fPIC", "-shared", "-std=gnu11", "-fno-math-errno")
LIBS = ("-lm", "-lpthread")
GENERATOR_VERSION = 1  # bump when the generated text changes for the same inputs
KINDS = ("dyn", "pd", "closed_loop", "rk4", "energy", "lyapunov")  # <robot>_<kind>
_lock = threading.Lock()


class CompileError(FlexjointError):
    """The C compiler is missing or failed."""


# --------------------------------------------------------------------------- places


def cache_dir() -> Path:
    env = os.environ.get("FLEXJOINT_CACHE")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "flexjoint"


def generated_dir() -> Path | None:
    """The shipped generated code: flexjoint/_generated in a wheel, the repository's
    generated/ in an editable install (src/flexjoint -> ../../generated)."""
    for cand in (PACKAGE / "_generated", PACKAGE.parent.parent / "generated"):
        if (cand / "README.md").is_file():
            return cand
    return None


# --------------------------------------------------------------------------- artifacts

# the library code whose text decides the generated files (plus the robot file itself)
HASHED_SOURCES = ("robot.py", "expr.py", "model.py", "trigpoly.py", "chain.py", "urdf.py",
                  "properties.py", "sxbridge.py", "functions.py", "codegen.py", "lanes.py",
                  "csrc/fj_lanes_math.h")


def inputs_hash(robot) -> str:
    """sha256 of what generated/<robot>/ is made from: the robot description (its parsed
    TOML, so comments do not count, and a URDF file it names), the variant, and the source
    of the stages that turn it into C."""
    h = hashlib.sha256()
    h.update(f"flexjoint codegen {GENERATOR_VERSION}\n".encode())
    h.update(json.dumps(dict(robot.raw), sort_keys=True, default=str).encode())
    h.update(f"\nvariant={robot.variant}\n".encode())
    for name, path in _referenced_files(robot):
        h.update(f"file {name}\0".encode() + hashlib.sha256(path.read_bytes()).digest())
    for rel in HASHED_SOURCES:
        path = PACKAGE / rel
        if path.is_file():
            h.update(rel.encode() + b"\0" + hashlib.sha256(path.read_bytes()).digest())
    return h.hexdigest()


def _referenced_files(robot) -> list[tuple[str, Path]]:
    """Files a robot file names (`urdf = "arm.urdf"`, next to it), as flexjoint.chain finds them."""
    value = robot.raw.get("urdf")
    if not isinstance(value, str):
        return []
    here = Path(robot.file)
    folder = here.parent if here.is_file() else PACKAGE / "robots" / here.parent
    path = folder / value
    return [(value, path)] if path.is_file() else []


def write_files(files: dict[str, bytes], folder: Path) -> None:
    """Write every file (atomically, each through a temporary name), manifest.json last so
    that a reader who finds a matching manifest finds the files too; drop stale files."""
    folder.mkdir(parents=True, exist_ok=True)
    for old in folder.iterdir():
        if old.is_file() and old.name not in files:
            old.unlink()
    for rel, data in sorted(files.items(), key=lambda kv: (kv[0] == "manifest.json", kv[0])):
        tmp = folder / f".{rel}.tmp{os.getpid()}"
        tmp.write_bytes(data)
        os.replace(tmp, folder / rel)



def load_functions(folder: Path, name: str) -> dict:
    """The six CasADi Functions from the `<name>_<kind>.casadi` files of a generated folder."""
    import casadi as ca

    return {k: ca.Function.load(str(folder / f"{name}_{k}.casadi")) for k in KINDS}




def read_manifest(folder: Path) -> dict | None:
    try:
        return json.loads((folder / "manifest.json").read_text())
    except (OSError, ValueError):
        return None


def artifacts(robot) -> Path:
    """The folder with <robot>.c, .h, *.casadi and manifest.json for this robot's model."""
    h = inputs_hash(robot)
    gen = generated_dir()
    if gen is not None:
        m = read_manifest(gen / robot.name)
        if m is not None and m.get("inputs_sha256") == h:
            return gen / robot.name
    folder = cache_dir() / "src" / f"{robot.name}-{h[:16]}"
    m = read_manifest(folder)
    if m is not None and m.get("inputs_sha256") == h:
        return folder
    from .codegen import write_artifacts
    from .model import derive

    with _lock:
        write_artifacts(derive(robot), folder, inputs_hash=h, properties=None)
    return folder


# --------------------------------------------------------------------------- compiling


def _compiler() -> str:
    cc = os.environ.get("CC") or next((c for c in ("cc", "gcc", "clang") if shutil.which(c)), None)
    if cc is None or shutil.which(cc.split()[0]) is None:
        raise CompileError("no C compiler found (install gcc, or set CC); flexjoint compiles "
                           "its generated code once and caches it")
    return cc


@lru_cache(maxsize=4)
def _compiler_id(cc: str) -> str:
    try:
        out = subprocess.run([*cc.split(), "--version"], capture_output=True, text=True,
                             timeout=30).stdout
    except (OSError, subprocess.SubprocessError) as exc:
        raise CompileError(f"cannot run the C compiler {cc!r}: {exc}") from None
    return out.splitlines()[0] if out else cc


def library_path(folder: Path, name: str) -> tuple[Path, list[str]]:
    """Where the library of these sources is cached, and the command that builds it."""
    cc = _compiler()
    srcs = [folder / f"{name}.c", DRIVER]
    h = hashlib.sha256()
    for part in (*(p.read_bytes() for p in (*srcs, folder / f"{name}.h")),
                 " ".join(CFLAGS + LIBS).encode(), _compiler_id(cc).encode()):
        h.update(hashlib.sha256(part).digest())
    out = cache_dir() / "lib" / f"{name}-{h.hexdigest()[:20]}.so"
    cmd = [*cc.split(), *CFLAGS, f"-I{folder}", *map(str, srcs), "-o", "{out}", *LIBS]
    return out, cmd


def compile_library(folder: Path, name: str) -> Path:
    """Compile (once) the generated code of `folder` with the batch driver; the .so path."""
    out, cmd = library_path(folder, name)
    if out.is_file():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=out.parent)
    os.close(fd)
    try:
        cmd = [c.replace("{out}", tmp) for c in cmd]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            tail = " | ".join(res.stderr.strip().splitlines()[-3:])
            raise CompileError(f"compiling {name} failed ({' '.join(cmd[:1])}): {tail}")
        os.replace(tmp, out)  # atomic: concurrent first uses never load a half-written file
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return out


# --------------------------------------------------------------------------- loading


class Job(ctypes.Structure):
    """Mirror of fj_job in csrc/fj_batch.c (checked against fj_job_size on load)."""

    _fields_ = [
        ("setup", ctypes.c_void_p), ("rhs", ctypes.c_void_p),
        ("width", ctypes.c_longlong), ("n_inv", ctypes.c_longlong),
        ("n_c_lanes", ctypes.c_longlong),
        ("rk4", ctypes.c_void_p),
        ("sz_arg", ctypes.c_longlong), ("sz_res", ctypes.c_longlong),
        ("sz_iw", ctypes.c_longlong), ("sz_w", ctypes.c_longlong),
        ("n_c_inputs", ctypes.c_longlong), ("c_offsets", ctypes.c_longlong * 16),
        ("nx", ctypes.c_longlong), ("nc", ctypes.c_longlong), ("batch", ctypes.c_longlong),
        ("state", ctypes.c_void_p), ("c", ctypes.c_void_p), ("out", ctypes.c_void_p),
        ("n_samples", ctypes.c_longlong), ("every", ctypes.c_longlong),
        ("k0", ctypes.c_longlong), ("k1", ctypes.c_longlong),
        ("failed", ctypes.c_void_p), ("threads", ctypes.c_longlong), ("next", ctypes.c_longlong),
    ]


@dataclass
class Library:
    """A loaded robot library: the lanes kernel, CasADi's rk4, and the driver's fj_run.
    nc is the lanes kernel's constants (closed_loop's, without dt)."""

    name: str
    path: Path
    dll: ctypes.CDLL
    width: int
    nx: int
    nc: int
    n_inv: int
    setup: int
    rhs: int
    rk4: int
    work: tuple[int, int, int, int]

    def run(self, job: Job) -> None:
        code = self.dll.fj_run(ctypes.byref(job))  # ctypes releases the GIL here
        if code:
            raise FlexjointError(f"the batch driver failed (code {code}: "
                                 + ("out of memory or threads)" if code == 1 else "bad sizes)"))


def load(path: Path, name: str) -> Library:
    dll = ctypes.CDLL(str(path))
    dll.fj_run.restype = ctypes.c_int
    dll.fj_run.argtypes = [ctypes.POINTER(Job)]
    dll.fj_job_size.restype = ctypes.c_longlong
    if dll.fj_job_size() != ctypes.sizeof(Job):
        raise FlexjointError(f"{path}: fj_job layout differs from flexjoint.compiled.Job")
    dims = (ctypes.c_int * 5)()
    getattr(dll, f"{name}_lanes_dims")(dims)
    sz = [ctypes.c_longlong() for _ in range(4)]
    getattr(dll, f"{name}_rk4_work")(*(ctypes.byref(s) for s in sz))
    addr = lambda sym: ctypes.cast(getattr(dll, sym), ctypes.c_void_p).value  # noqa: E731
    return Library(name, path, dll, dims[0], dims[1], dims[2], dims[3],
                   addr(f"{name}_lanes_setup"), addr(f"{name}_lanes_rhs"), addr(f"{name}_rk4"),
                   tuple(int(s.value) for s in sz))


def external(folder: Path, name: str, kind: str):
    """`<name>_<kind>` from the compiled library, as a CasADi Function (casadi.external):
    the generated C itself, for checking it against other paths."""
    import casadi as ca

    return ca.external(f"{name}_{kind}", str(compile_library(folder, name)))


_loaded: dict[Path, Library] = {}


def library(folder: Path, name: str) -> Library:
    """The compiled, loaded library of the generated code in `folder` (cached per process)."""
    path = compile_library(folder, name)
    with _lock:
        if path not in _loaded:
            _loaded[path] = load(path, name)
        return _loaded[path]
