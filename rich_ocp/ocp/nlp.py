"""A stage-structured NLP with exact derivatives assembled from small per-stage functions.

An optimal control problem transcribed into stages ``k = 0..N`` has variables
``w = [x_0, u_0, x_1, u_1, ..., x_N]`` and constraints, stage by stage,
``[x_{k+1} − F_k(x_k, u_k); c_k(x_k, u_k)]`` (the gap-closing rows with coefficient +1 on
``x_{k+1}``, then the stage's path rows), the terminal stage ``c_N(x_N)``, and the objective
``Σ_k l_k``. This is FATROP's stage structure; IPOPT sees the same NLP.

Each stage is one small CasADi SX function ``(x, u, p_k) -> (F, c, l)``; consecutive stages
with the same function form a *group* and are evaluated with ``Function.map``. From each
group's function this module derives, symbolically and exactly, its Jacobian ``[I on x_k
(from the previous stage's gap rows); −∂F/∂z; ∂c/∂z]`` (``z = (x, u)``) and the Hessian of
its Lagrangian ``σ l − λ_Fᵀ F + λ_cᵀ c`` in ``z``. The NLP's Jacobian is then the
concatenation of the groups' column blocks and its Hessian the block diagonal of the stage
Hessians — no permutation, no AD through the whole NLP: the global functions are thin MX
"glue" around the mapped stage functions.

The stage functions and the glue are generated as C with CasADi's ``CodeGenerator`` and
compiled into one shared library (:mod:`rich_ocp.core.codegen`, cached on disk by a hash of the
C text: the model, ``N`` and the transcription, not the path data, which enters through the
NLP parameter ``p``). The library holds the functions CasADi's solver interfaces look for
by name when the NLP is given as an ``external`` oracle: ``nlp`` (x, p -> f, g), ``nlp_f``,
``nlp_g``, ``nlp_grad_f``, ``nlp_jac_g``, ``nlp_hess_l`` (FATROP's signatures) and
``nlp_grad`` (multipliers of the bounds and parameters after the solve), plus IPOPT's
``ipopt_grad_f`` and ``ipopt_hess_l`` (upper triangle) passed as options. Without a compiler
(``RICH_OCP_NO_COMPILE=1``) the same MX functions run interpreted (IPOPT through the
options; FATROP through CasADi's AD of the MX oracle), slower, same numbers.
"""

from __future__ import annotations

import hashlib
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["StageGroup", "StagedNLP", "OCP_CFLAGS"]

OCP_CFLAGS = ("-O0", "-fPIC", "-shared")
"""Compiler flags of the OCP library. The stage Hessians are straight-line functions of tens
of thousands of instructions: gcc's register allocation makes -O1 take ~100 s for them
(measured here), -O0 ~8 s, with ~2.6x slower evaluation (20 vs 54 us per atom Hessian). At
-O0 the Tiny C Compiler builds it where installed (:func:`rich_ocp.core.codegen.fast_compiler`):
the triangle's (N = 200) in 0.3 s, the same numbers bit for bit; with gcc the C is compiled in
parallel parts (:func:`rich_ocp.core.codegen.split_casadi_source`), 5.7-10 s on two cores,
11 s as one file."""
_ASSEMBLY_SOURCE = hashlib.sha256(b"".join(
    (Path(__file__).parent.parent / f).read_bytes()
    for f in ("ocp/nlp.py", "ocp/transcription.py", "ocp/problem.py", "ocp/margin.py", "ocp/declaration.py",
              "core/codegen.py"))).hexdigest()
"""The hash of the code that makes the stage functions' derivatives and assembles them (part of
the compiled library's input key)."""


@dataclass
class StageGroup:
    """``count`` consecutive stages sharing the function ``fun: (x, u, p) -> (F, c, l)``
    (terminal stage: ``u`` and ``F`` empty). ``derivs(has_prev, name)``, if given, returns
    the stage's derivative functions (``eval``, ``jac``, ``hess``, ``gradp``, the signatures
    of :func:`_stage_functions`) built by the transcription from the structure of its stage
    (e.g. by the chain rule through small per-node functions); otherwise they are derived
    symbolically from ``fun`` (an SX function)."""

    name: str
    fun: object
    count: int
    derivs: object = None

    @property
    def nx(self) -> int:
        return int(self.fun.size1_in(0))

    @property
    def nu(self) -> int:
        return int(self.fun.size1_in(1))

    @property
    def np(self) -> int:
        return int(self.fun.size1_in(2))

    @property
    def nF(self) -> int:
        return int(self.fun.size1_out(0))

    @property
    def nc(self) -> int:
        return int(self.fun.size1_out(1))


@dataclass
class StagedNLP:
    """The assembled NLP: functions for the solvers, sizes per stage, and the helpers to
    evaluate constraints and their groups at a point."""

    groups: list
    nx: list          # per stage k = 0..N
    nu: list
    ng: list          # path rows per stage
    nw: int
    ngt: int
    np_total: int
    functions: dict = field(default_factory=dict)      # name -> casadi Function (interpreted MX)
    library: str | None = None
    build_time_s: float = 0.0
    compile_time_s: float = 0.0
    compiled: bool = False

    @property
    def N(self) -> int:
        return len(self.nx) - 1

    # ---- assembly
    @classmethod
    def build(cls, groups: list, name: str, compile: bool = True, cflags: tuple = OCP_CFLAGS) -> StagedNLP:
        import casadi as ca

        t0 = time.perf_counter()
        nx, nu, ng, npk, nF = [], [], [], [], []
        for g in groups:
            for _ in range(g.count):
                nx.append(g.nx)
                nu.append(g.nu)
                ng.append(g.nc)
                npk.append(g.np)
                nF.append(g.nF)
        K = len(nx)
        for k in range(K - 1):
            if nF[k] != nx[k + 1]:
                raise ValueError(f"stage {k}: F has {nF[k]} rows, next state has {nx[k + 1]}")
        if nu[-1] != 0 or nF[-1] != 0:
            raise ValueError("the last stage must be terminal (no controls, no dynamics)")
        nz = [a + b for a, b in zip(nx, nu)]
        nw = int(sum(nz))
        ngt = int(sum(nF) + sum(ng))
        np_total = int(sum(npk))
        w = ca.MX.sym("x", nw)
        p = ca.MX.sym("p", np_total)
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", ngt)
        # offsets
        zoff = np.concatenate([[0], np.cumsum(nz)]).astype(int)
        poff = np.concatenate([[0], np.cumsum(npk)]).astype(int)
        roff = np.concatenate([[0], np.cumsum(np.add(nF, ng))]).astype(int)
        parts = {k: [] for k in ("f", "g", "gradf", "jac", "hess_full", "hess_triu", "gradL", "gradp")}
        # the compiled library's input key: this assembly's code, the stage layout and every
        # stage function (serialised), so that a cached library is found without generating C
        key = [name, _ASSEMBLY_SOURCE, repr([(g.name, g.count) for g in groups])]
        trip_J_r, trip_J_c = [], []
        trip_H_r, trip_H_c = [], []
        trip_T_r, trip_T_c = [], []
        k0 = 0
        for gi, g in enumerate(groups):
            n = g.count
            has_prev = k0 > 0
            fx = (g.derivs(has_prev, f"{name}_{g.name}") if g.derivs is not None
                  else _stage_functions(ca, g, has_prev, f"{name}_{g.name}"))
            if compile:
                # the stage's values and first derivatives (serialising the Hessians too would
                # cost ~0.2 s a group; they follow from these by the code hashed in the key)
                key += [f"{gi}:{has_prev}"] + [k + "=" + fx[k].serialize() for k in ("eval", "jac")]
            Zs = ca.reshape(w[zoff[k0]:zoff[k0 + n]], g.nx + g.nu, n)
            Ps = ca.reshape(p[poff[k0]:poff[k0 + n]], g.np, n) if g.np else ca.MX(0, n)
            Ls = ca.reshape(lam_g[roff[k0]:roff[k0 + n]], g.nF + g.nc, n)
            m_eval = fx["eval"].map(n) if n > 1 else fx["eval"]
            m_jac = fx["jac"].map(n) if n > 1 else fx["jac"]
            m_hess = fx["hess"].map(n) if n > 1 else fx["hess"]
            m_gp = fx["gradp"].map(n) if n > 1 else fx["gradp"]
            l, F, c = m_eval(Zs, Ps)
            parts["f"].append(ca.sum2(l))
            if g.nF:
                idx = [int(zoff[k + 1] + i) for k in range(k0, k0 + n) for i in range(g.nF)]
                Xn = ca.reshape(w[idx], g.nF, n)
                parts["g"].append(ca.vec(ca.vertcat(Xn - F, c)))
            else:
                parts["g"].append(ca.vec(c))
            gl, Jc = m_jac(Zs, Ps)
            if "grad" in fx:
                gl = (fx["grad"].map(n) if n > 1 else fx["grad"])(Zs, Ps)
            parts["gradf"].append(ca.vec(gl))
            parts["jac"].append(Jc.nz[:] if Jc.nnz() else ca.MX(0, 1))
            Hf, Ht, gL = m_hess(Zs, Ps, lam_f, Ls[:g.nF, :] if g.nF else ca.MX(0, n), Ls[g.nF:, :])
            parts["hess_full"].append(Hf.nz[:] if Hf.nnz() else ca.MX(0, 1))
            parts["hess_triu"].append(Ht.nz[:] if Ht.nnz() else ca.MX(0, 1))
            parts["gradL"].append(ca.vec(gL))
            if g.np:
                parts["gradp"].append(ca.vec(m_gp(Zs, Ps, lam_f, Ls[:g.nF, :] if g.nF else ca.MX(0, n), Ls[g.nF:, :])))
            # sparsity triplets in the global matrices
            spJ = fx["jac"].sparsity_out(1)
            rJ, cJ = (np.asarray(a, int) for a in spJ.get_triplet())
            spH = fx["hess"].sparsity_out(0)
            rH, cH = (np.asarray(a, int) for a in spH.get_triplet())
            spT = fx["hess"].sparsity_out(1)
            rT, cT = (np.asarray(a, int) for a in spT.get_triplet())
            for k in range(k0, k0 + n):
                if has_prev:
                    # rows 0..nx-1 of the column block are the previous stage's gap rows
                    rows = np.where(rJ < g.nx, roff[k - 1] + rJ, roff[k] + rJ - g.nx)
                else:
                    rows = roff[k] + rJ
                trip_J_r.append(rows)
                trip_J_c.append(zoff[k] + cJ)
                trip_H_r.append(zoff[k] + rH)
                trip_H_c.append(zoff[k] + cH)
                trip_T_r.append(zoff[k] + rT)
                trip_T_c.append(zoff[k] + cT)
            k0 += n
        f = sum(parts["f"][1:], parts["f"][0])
        # vectors dense: the solver interfaces copy nonzeros into dense arrays, and a
        # structurally zero entry (e.g. the terminal stage's empty cost gradient) would be left
        # unwritten (found with valgrind: uninitialised gradient entries in IPOPT)
        gexpr = ca.densify(ca.vertcat(*parts["g"]))
        gradf = ca.densify(ca.vertcat(*parts["gradf"]))
        J = _assemble(ca, ngt, nw, trip_J_r, trip_J_c, ca.vertcat(*parts["jac"]), "Jacobian")
        Hf = _assemble(ca, nw, nw, trip_H_r, trip_H_c, ca.vertcat(*parts["hess_full"]), "Hessian")
        Ht = _assemble(ca, nw, nw, trip_T_r, trip_T_c, ca.vertcat(*parts["hess_triu"]), "Hessian (triu)")
        # gradient of the Lagrangian: stage parts + the gap rows' multipliers on x_{k+1}
        rows_e, cols_e = [], []
        for k in range(K - 1):
            for i in range(nF[k]):
                rows_e.append(int(zoff[k + 1] + i))
                cols_e.append(int(roff[k] + i))
        E = ca.DM.triplet(rows_e, cols_e, ca.DM.ones(len(rows_e)), nw, ngt)
        gradL = ca.densify(ca.vertcat(*parts["gradL"]) + ca.mtimes(E, lam_g))
        gradp = ca.densify(ca.vertcat(*parts["gradp"])) if parts["gradp"] else ca.MX(0, 1)
        io = ["x", "p"]
        io_l = ["x", "p", "lam_f", "lam_g"]
        fns = {
            "nlp": ca.Function("nlp", [w, p], [f, gexpr], io, ["f", "g"]),
            "nlp_f": ca.Function("nlp_f", [w, p], [f], io, ["f"]),
            "nlp_g": ca.Function("nlp_g", [w, p], [gexpr], io, ["g"]),
            "nlp_grad_f": ca.Function("nlp_grad_f", [w, p], [gradf], io, ["grad_f_x"]),
            "nlp_jac_g": ca.Function("nlp_jac_g", [w, p], [gexpr, J], io, ["g", "jac_g_x"]),
            "nlp_hess_l": ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [gradL, Hf], io_l,
                                      ["grad_gamma_x", "hess_gamma_x_x"]),
            "nlp_grad": ca.Function("nlp_grad", [w, p, lam_f, lam_g], [f, gexpr, gradL, gradp], io_l,
                                    ["f", "g", "grad_gamma_x", "grad_gamma_p"]),
            "ipopt_grad_f": ca.Function("ipopt_grad_f", [w, p], [f, gradf], io, ["f", "grad_f_x"]),
            "ipopt_hess_l": ca.Function("ipopt_hess_l", [w, p, lam_f, lam_g], [Ht], io_l, ["triu_hess_gamma_x_x"]),
        }
        out = cls(groups, nx, nu, ng, nw, ngt, np_total, fns)
        out.build_time_s = time.perf_counter() - t0
        if compile:
            out._input_key = hashlib.sha256("\0".join(key).encode()).hexdigest()
            out._compile(name, tuple(cflags))
        return out

    def _compile(self, name: str, cflags: tuple = OCP_CFLAGS) -> None:
        import casadi as ca

        from rich_ocp.core import codegen

        if not codegen.compilation_enabled(f"OCP {name}"):
            return
        t0 = time.perf_counter()
        try:
            path = codegen.casadi_library(list(self.functions.values()), name, flags=cflags,
                                          input_key=getattr(self, "_input_key", None))
        except codegen.CompileError as exc:
            log.warning("%s: %s; running interpreted", name, exc)
            return
        self.library = str(path)
        self.functions = {k: ca.external(k, self.library) for k in self.functions}
        self.compiled = True
        self.compile_time_s = time.perf_counter() - t0

    # ---- solver inputs
    def oracle(self):
        """The NLP as CasADi sees it: the compiled ``nlp`` (its derivative functions are found
        in the same library by name) or the interpreted MX function."""
        return self.functions["nlp"]

    def ipopt_options(self) -> dict:
        return {"grad_f": self.functions["ipopt_grad_f"], "jac_g": self.functions["nlp_jac_g"],
                "hess_lag": self.functions["ipopt_hess_l"]}

    def fatrop_structure(self) -> dict:
        return {"structure_detection": "manual", "N": self.N, "nx": list(self.nx), "nu": list(self.nu),
                "ng": list(self.ng)}


def _stage_functions(ca, g: StageGroup, has_prev: bool, name: str) -> dict:
    """SX derivative functions of one stage group (see the module docstring)."""
    nx, nu, npar = g.nx, g.nu, g.np
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", nu)
    pk = ca.SX.sym("p", npar)
    z = ca.vertcat(x, u)
    F, c, l = g.fun(x, u, pk)
    nF, nc = F.shape[0], c.shape[0]
    rows = ca.vertcat(-F, c)
    Jr = ca.jacobian(rows, z)
    if has_prev:
        Jr = ca.vertcat(ca.horzcat(ca.SX.eye(nx), ca.SX(nx, nu)), Jr)
    sig = ca.SX.sym("sigma")
    lF = ca.SX.sym("lam_F", nF)
    lc = ca.SX.sym("lam_c", nc)
    L = sig * l + ca.dot(lF, -F) + ca.dot(lc, c)
    H, gL = ca.hessian(L, z)
    H = 0.5 * (H + H.T)
    fe = ca.Function(f"{name}_eval", [z, pk], [l, F, c])
    fj = ca.Function(f"{name}_jac", [z, pk], [ca.gradient(l, z), Jr])
    fh = ca.Function(f"{name}_hess", [z, pk, sig, lF, lc], [H, ca.triu(H), gL])
    gp = ca.gradient(L, pk) if npar else ca.SX(0, 1)
    fp = ca.Function(f"{name}_gradp", [z, pk, sig, lF, lc], [gp])
    fg = ca.Function(f"{name}_grad", [z, pk], [ca.gradient(l, z)])
    return {"eval": fe, "jac": fj, "hess": fh, "gradp": fp, "grad": fg}


def _assemble(ca, nrow: int, ncol: int, rows, cols, nz, what: str):
    """Sparse MX matrix with the triplets' pattern and the nonzeros ``nz`` given in the
    concatenated order of the stage blocks, which must be the pattern's column-major order."""
    r = np.concatenate(rows) if rows else np.zeros(0, int)
    c = np.concatenate(cols) if cols else np.zeros(0, int)
    order = np.arange(1, len(r) + 1, dtype=float)
    D = ca.DM.triplet(r.tolist(), c.tolist(), ca.DM(order), nrow, ncol)
    got = np.asarray(D.nonzeros())
    if D.nnz() != len(r) or not np.array_equal(got, order):
        raise AssertionError(f"staged NLP: the stage blocks of the {what} are not in column-major order")
    return ca.MX(D.sparsity(), nz)
