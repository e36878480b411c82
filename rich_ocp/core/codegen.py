"""Compiled code, built once and cached on disk: CasADi code generation and small C sources
compiled with the system C compiler into shared libraries.

The simulation's per-step laws and the OCP's stage functions are CasADi graphs. Interpreted
(CasADi's SX virtual machine) they cost 10-20 µs a call; generated as C and compiled they cost
well under a microsecond. This module does the generation and compilation and keeps the
libraries in a cache directory, keyed by a hash of everything that determines the binary
(the C text, the compiler and its flags, the CasADi version), so a second run loads the
library in milliseconds and any change of the graphs rebuilds it.

* cache directory: ``$RICH_OCP_CACHE``, else ``$XDG_CACHE_HOME/rich_ocp``, else
  ``~/.cache/rich_ocp``;
* compiler: ``$CC``, else ``cc`` or ``gcc`` on the ``PATH``;
* ``RICH_OCP_NO_COMPILE=1`` disables compilation: callers fall back to their interpreted
  path (same formulas, slower). So does a missing compiler, with one logged warning.

Builds are atomic (compiled in a temporary directory, then renamed into the cache), so
concurrent processes building the same library never see a partial file.
"""

from __future__ import annotations

import hashlib
import logging
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable, Mapping, Sequence
from functools import lru_cache
from pathlib import Path

log = logging.getLogger(__name__)

__all__ = [
    "CompileError",
    "cache_dir",
    "compiler",
    "compilation_enabled",
    "build_shared",
    "casadi_source",
    "casadi_library",
    "compiled_functions",
]

DEFAULT_FLAGS = ("-O2", "-fPIC", "-shared")


class CompileError(RuntimeError):
    """The C compiler failed (the message holds its first lines of output)."""


def cache_dir() -> Path:
    env = os.environ.get("RICH_OCP_CACHE")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "rich_ocp"


@lru_cache(maxsize=None)
def _compiler_version(cc: str) -> str:
    try:
        out = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
        return (out.stdout or out.stderr).splitlines()[0] if (out.stdout or out.stderr) else cc
    except (OSError, subprocess.SubprocessError):
        return cc


def compiler() -> str | None:
    """The C compiler to use, or None."""
    env = os.environ.get("CC")
    if env:
        return shutil.which(env) or (env if Path(env).exists() else None)
    for name in ("cc", "gcc"):
        p = shutil.which(name)
        if p:
            return p
    return None


_warned: set[str] = set()


def compilation_enabled(what: str = "") -> bool:
    """Whether compiled code can be used here (``RICH_OCP_NO_COMPILE`` unset and a compiler
    found). Logs one warning per ``what`` when it cannot."""
    if os.environ.get("RICH_OCP_NO_COMPILE", "") not in ("", "0"):
        return False
    if compiler() is None:
        if what not in _warned:
            _warned.add(what)
            log.warning("no C compiler found (set CC): %s runs interpreted (slower, same numbers)", what or "code")
        return False
    return True


def _digest(parts: Iterable[bytes | str]) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(p.encode() if isinstance(p, str) else p)
        h.update(b"\0")
    return h.hexdigest()[:20]


def build_shared(name: str, sources: Mapping[str, str], *, include_dirs: Sequence[str | Path] = (),
                 lib_dirs: Sequence[str | Path] = (), libs: Sequence[str] = (), rpath: Sequence[str | Path] = (),
                 flags: Sequence[str] = DEFAULT_FLAGS, link_args: Sequence[str] = ()) -> Path:
    """Compile the C ``sources`` (file name -> text) into ``<cache>/<name>-<hash>.so`` unless
    it is there already; return its path. Raises :class:`CompileError` on failure."""
    cc = compiler()
    if cc is None:
        raise CompileError("no C compiler found (set CC)")
    key = _digest([name, _compiler_version(cc), platform.machine(), sys.platform, *flags, *link_args,
                   *map(str, include_dirs), *map(str, lib_dirs), *libs, *map(str, rpath),
                   *(k + "\n" + v for k, v in sorted(sources.items()))])
    out = cache_dir() / f"{name}-{key}.so"
    if out.exists():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=f"{name}-", dir=out.parent) as tmp:
        files = []
        for fname, text in sources.items():
            p = Path(tmp) / fname
            p.write_text(text)
            if fname.endswith(".c"):
                files.append(str(p))
        so = Path(tmp) / out.name
        cmd = [cc, *flags, *(f"-I{d}" for d in include_dirs), *files, "-o", str(so),
               *(f"-L{d}" for d in lib_dirs), *(f"-Wl,-rpath,{d}" for d in rpath), *link_args,
               *(lib if lib.startswith(("-", "/")) else f"-l{lib}" for lib in libs), "-lm"]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            msg = "\n".join((res.stderr or res.stdout).splitlines()[:20])
            raise CompileError(f"compiling {name} failed ({' '.join(cmd[:3])} ...):\n{msg}")
        os.replace(so, out)
    log.info("compiled %s in %.1f s -> %s", name, time.perf_counter() - t0, out)
    return out


def casadi_source(functions: Sequence, name: str) -> str:
    """C text of CasADi ``functions`` (each with its own symbol name), via CodeGenerator."""
    import casadi as ca

    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for f in functions:
            cg.add(f)
        cg.generate(tmp + os.sep)
        return (Path(tmp) / f"{name}.c").read_text()


def casadi_library(functions: Sequence, name: str, flags: Sequence[str] = DEFAULT_FLAGS,
                   input_key: str | None = None) -> Path:
    """Generate and compile CasADi ``functions`` into one cached library; return its path.
    The CasADi version is part of the key (through the generated text and explicitly).

    ``input_key``: a hash of everything the functions are made from (the caller's
    responsibility, e.g. the serialised stage functions and the assembling code). A library
    built before under the same input key is returned without generating its C text (for large
    assembled graphs the generation itself takes seconds); the alias
    ``<name>-in-<key>.ref`` in the cache names the library it was built as."""
    import casadi as ca

    alias = None
    if input_key is not None:
        alias = cache_dir() / f"{name}-in-{_digest([input_key, compiler() or '', *flags, ca.__version__])}.ref"
        if alias.exists():
            lib = cache_dir() / alias.read_text().strip()
            if lib.exists():
                return lib
    src = casadi_source(functions, name)
    out = build_shared(name, {f"{name}.c": f"/* casadi {ca.__version__} */\n" + src}, flags=flags)
    if alias is not None:
        fd, tmp = tempfile.mkstemp(prefix=alias.name + ".", dir=alias.parent)
        with os.fdopen(fd, "w") as fh:
            fh.write(out.name + "\n")
        os.replace(tmp, alias)
    return out


def compiled_functions(functions: Sequence, name: str, flags: Sequence[str] = DEFAULT_FLAGS) -> dict:
    """``{fn.name(): compiled Function}`` for CasADi ``functions``, compiled into one cached
    library and loaded with ``casadi.external``; the interpreted functions themselves when
    compilation is disabled or fails (a warning says why)."""
    import casadi as ca

    if compilation_enabled(name):
        try:
            path = casadi_library(functions, name, flags)
            return {f.name(): ca.external(f.name(), str(path)) for f in functions}
        except CompileError as exc:
            log.warning("%s: %s; running interpreted", name, exc)
    return {f.name(): f for f in functions}
