r"""The paper's controller as self-contained C99: ``adaptarm export CONFIG --out DIR``.

:func:`export_c` writes ``adaptarm_controller.h`` and ``adaptarm_controller.c`` for one configured
:class:`~adaptarm.controllers.RBFTaskSpaceController`: its packed form
(:func:`~adaptarm.controllers.packed.pack_controller` — the distinct Gaussian nodes of every element
network of D̂_x, Ĉ_x, Ĝ_x in any layout, the element blocks, the diagonal adaptation gains, K, Λ,
K⁻¹, the robust and saturation-aware options, the null-space posture term, composite learning's
filters and its memory form) as ``static const``
tables, and the law as plain C that mirrors the compiled kernels (:mod:`adaptarm.compiled.law`)
line for line, so that the two agree to round-off. No allocation, no global state (every work
array is on the stack, sized at compile time), nothing beyond ``<math.h>`` and ``<string.h>``:

.. code-block:: c

   adaptarm_state s;                 /* caller-owned: the weights [θ̂ | α̂ | β̂] (and ε) */
   adaptarm_init(&s);                /* the configured initial weights */
   adaptarm_step(&s, q, qd, xd, vd, ad, tau);          /* planar chains: x, J inside */
   adaptarm_step_xj(&s, q, qd, x, J, xd, vd, ad, tau); /* any arm: x, J (row-major m×n) given */
   adaptarm_eval(&s, q, qd, x, J, xd, vd, ad, tau, dw);/* τ and ẇ (eq. 5.4, 5.6–5.8), no step */

``step`` is :meth:`~adaptarm.controllers.RealtimeStepper.step`: τ at the current weights, then the
weights advanced by forward Euler over ``ADAPTARM_DT``; ``eval`` is the continuous law, for a
caller's own integrator (``examples/c/ge1997_case2.c`` runs the paper's Case 2 with it, RK4).

What the export cannot carry yet is refused in one line (:class:`~adaptarm.errors.ConfigError`):
full-block adaptation gains, a null-space projector with the model's inertia D̂(q), a controller
other than the paper's. A URDF arm (through Pinocchio: revolute and prismatic joints in a tree,
locked joints folded in) gets its task kinematics exported too — ``adaptarm_kinematics`` and
``adaptarm_step`` as for a planar chain, the twin of :func:`adaptarm.compiled.chain_spatial.spatial_task`
(joint placements, axes, the task frame and, for a pose task, the orientation error log(R₀ᵀR_f) with
its Jacobian through Jlog3) — so the whole sample runs in C; ``step_xj`` stays for kinematics from
the caller's own library (e.g. KDL in a ros2_control loop). An MJCF arm's controller is exported
with ``step_xj`` and ``eval`` only.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..compiled import spec
from ..errors import ConfigError
from .ge1997 import RBFTaskSpaceController
from .packed import pack_controller

__all__ = ["export_c", "export_obstacle"]


def export_obstacle(ctl) -> str:
    """Why ``ctl`` cannot be exported to C ("" when it can): the export carries what the packed form
    carries (:meth:`RBFTaskSpaceController.form_obstacle`)."""
    if type(ctl) is not RBFTaskSpaceController:
        return f"only the paper's controller (controller.type = \"ge1997\") is exported, not {type(ctl).__name__}"
    found = ctl.form_obstacle()
    if found is None and ctl.constraint is not None and ctl.constraint.enforce:
        found = ("controller.constraints", f"a task-error {ctl.constraint.kind} (the compiled kernels carry it)")
    return f"{found[0]}: {found[1]}: the C export does not carry it yet" if found else ""


def _num(v: float) -> str:
    v = float(v)
    if np.isposinf(v):
        return "HUGE_VAL"
    if np.isneginf(v):
        return "(-HUGE_VAL)"
    return repr(v)


def _array(name: str, ctype: str, a) -> str:
    """``static const`` C array of ``a`` (1-D or 2-D, nested braces), a one-element array if empty."""
    a = np.asarray(a)
    fmt = (lambda v: str(int(v))) if ctype == "long" else _num
    if a.ndim == 1:
        body = ", ".join(fmt(v) for v in a) if a.size else "0"
        return f"static const {ctype} {name}[{max(a.size, 1)}] = {{{body}}};\n"
    rows = ",\n    ".join("{" + ", ".join(fmt(v) for v in row) + "}" for row in a) if a.size else "{0}"
    return f"static const {ctype} {name}[{max(a.shape[0], 1)}][{max(a.shape[1], 1)}] = {{\n    {rows}}};\n"


def export_c(ctl, out_dir, dt: float, *, name: str = "adaptarm_controller") -> tuple[Path, Path]:
    """Write ``NAME.h`` and ``NAME.c`` for controller ``ctl`` sampled every ``dt`` seconds; returns their paths."""
    from .._io import atomic_write

    why = export_obstacle(ctl)
    if why:
        field, _, msg = why.partition(": ") if why.startswith("controller.") else ("controller", "", why)
        raise ConfigError(field, msg or why)
    if not (np.isfinite(dt) and dt > 0):
        raise ConfigError("solver.control_dt", f"the export's sample period must be > 0, got {dt}")
    p = pack_controller(ctl)
    n, m = ctl.n, ctl.m
    U = p.cent.shape[1]
    E = p.blk.shape[0]
    nw = int(p.ipar[spec.IP_NW])
    ns = ctl.init_state().size
    chain = getattr(ctl.kinematics, "chain_parameters", None)
    planar = chain is not None and chain() is not None
    spatial = None if planar else _spatial_chain(ctl.kinematics, m)
    M = max(m, 2 * n)
    # fpar after the scalars: lengths (n), torque limits (n), then the null-space term
    lim = np.asarray(p.fpar[spec.FP_LENGTHS + n: spec.FP_LENGTHS + 2 * n])
    null = bool(p.ipar[spec.IP_NULL])
    sat = int(p.ipar[spec.IP_SATURATION])
    parts = [_array("CENT", "double", p.cent), _array("ISIG", "double", p.isig), _array("BLK", "long", p.blk),
             _array("GAIN", "double", p.gain[0]), _array("KMAT", "double", p.mats[spec.MAT_K]),
             _array("LMAT", "double", p.mats[spec.MAT_LAMBDA]), _array("W0", "double", ctl.init_state())]
    if sat == 2:
        parts.append(_array("KINV", "double", p.mats[spec.MAT_KINV]))
    if planar:
        parts.append(_array("LENGTHS", "double", p.fpar[spec.FP_LENGTHS: spec.FP_LENGTHS + n]))
    if spatial is not None:
        fj = int(spatial.fpar[0])
        parts += [_array("JTYPE", "long", spatial.jtype), _array("PARENT", "long", spatial.parent),
                  _array("MOVES", "long", spatial.anc[:, fj].astype(np.int64)),
                  _array("AXIS", "double", spatial.axis.ravel()), _array("RP", "double", spatial.Rp.ravel()),
                  _array("PP", "double", spatial.pp.ravel()), _array("RF", "double", spatial.Rf.ravel()),
                  _array("PF", "double", spatial.pf)]
        if int(spatial.fpar[1]) == 2:  # the pose task's orientation reference
            parts.append(_array("R0", "double", spatial.R0.ravel()))
    if sat:
        parts.append(_array("TAU_LIMIT", "double", lim))
    if null:
        ns_ = ctl.null_space
        parts += [_array("POSTURE", "double", ns_.posture), _array("STIFFNESS", "double", ns_.stiffness),
                  _array("DAMPING", "double", ns_.damping), _array("WINV", "double", ns_.constant_weight_inverse)]
    tables = "".join(parts)
    f = p.fpar
    defines = {
        "N": n, "M": m, "U": U, "E": E, "NW": nw, "NS": ns, "NSIG": M,
        "ADAPT": int(p.ipar[spec.IP_ADAPT]), "KPOSE": int(p.ipar[spec.IP_KPOSE]),
        "SWITCHING": int(p.ipar[spec.IP_SWITCHING]), "UC0": int(p.ipar[spec.IP_UC0]), "UC1": int(p.ipar[spec.IP_UC1]),
        "SATURATION": int(p.ipar[spec.IP_SATURATION]), "NULLTERM": int(null), "PLANAR": int(planar),
        "SPATIAL": int(spatial is not None), "COMPOSITE": int(p.ipar[spec.IP_COMPOSITE]), "NWD": int(p.ipar[spec.IP_NWD]),
        "MEMORY": int(p.ipar[spec.IP_MEMORY]),
    }
    if spatial is not None:
        defines.update(FRAME_JOINT=int(spatial.fpar[0]), TASK=int(spatial.fpar[1]))
    fdef = {"KS": f[spec.FP_KS], "PHI": f[spec.FP_PHI], "SIGMA": f[spec.FP_SIGMA], "NU": f[spec.FP_NU],
            "RADIUS": f[spec.FP_RADIUS], "DEAD_ZONE": f[spec.FP_DEAD_ZONE], "AUG": f[spec.FP_AUG], "DT": dt,
            "KAPPA": f[spec.FP_KAPPA], "LAMF": f[spec.FP_LAMF], "LAMM": f[spec.FP_LAMM]}
    up = name.upper()
    header = f"""/* {name}.h: the adaptive RBF task-space controller of Ge, Hang & Woon (1997), as configured.
 * Written by adaptarm {_version()} (adaptarm export); C99, no allocation, libm only.
 * n = {n} joints, m = {m} task rows, {nw} weights{_extra_state(ctl)}, sample period {dt:g} s. */
#ifndef {up}_H
#define {up}_H

#define ADAPTARM_N {n}
#define ADAPTARM_M {m}
#define ADAPTARM_NS {ns}
#define ADAPTARM_DT {_num(dt)}
#define ADAPTARM_PLANAR {int(planar)}
#define ADAPTARM_SPATIAL {int(spatial is not None)}
#define ADAPTARM_KINEMATICS (ADAPTARM_PLANAR || ADAPTARM_SPATIAL)

/* The controller's state: the weights [theta | alpha | beta] (then the augmentation filter, or composite
   learning's filters H[xi xdot], H[xi' xdot], H[zeta xdot], H[eta], H[F_x]). Caller-owned. */
typedef struct {{ double w[ADAPTARM_NS]; }} adaptarm_state;

/* The configured initial weights. */
void adaptarm_init(adaptarm_state *s);
/* The same as adaptarm_init (a restart). */
void adaptarm_reset(adaptarm_state *s);
/* tau = J^T F_x (+ N^T tau_0) and dw (eq. 5.4, 5.6-5.8) at the state s, x and J (row-major m x n) given. */
void adaptarm_eval(const adaptarm_state *s, const double q[ADAPTARM_N], const double qd[ADAPTARM_N],
                   const double x[ADAPTARM_M], const double J[ADAPTARM_M * ADAPTARM_N],
                   const double xd[ADAPTARM_M], const double vd[ADAPTARM_M], const double ad[ADAPTARM_M],
                   double tau[ADAPTARM_N], double dw[ADAPTARM_NS]);
/* One sample: tau at the current weights, then w += ADAPTARM_DT * dw (forward Euler). */
void adaptarm_step_xj(adaptarm_state *s, const double q[ADAPTARM_N], const double qd[ADAPTARM_N],
                      const double x[ADAPTARM_M], const double J[ADAPTARM_M * ADAPTARM_N],
                      const double xd[ADAPTARM_M], const double vd[ADAPTARM_M], const double ad[ADAPTARM_M],
                      double tau[ADAPTARM_N]);
#if ADAPTARM_KINEMATICS
/* The arm's task position and Jacobian (row-major m x n): the planar chain's, or the URDF arm's serial chain. */
void adaptarm_kinematics(const double q[ADAPTARM_N], double x[ADAPTARM_M], double J[ADAPTARM_M * ADAPTARM_N]);
/* One sample with the arm's own kinematics. */
void adaptarm_step(adaptarm_state *s, const double q[ADAPTARM_N], const double qd[ADAPTARM_N],
                   const double xd[ADAPTARM_M], const double vd[ADAPTARM_M], const double ad[ADAPTARM_M],
                   double tau[ADAPTARM_N]);
#endif

#endif
"""
    body = "".join(f"#define {k} {v}\n" for k, v in defines.items())
    body += "".join(f"#define {k} {_num(v)}\n" for k, v in fdef.items())
    source = f"/* {name}.c: see {name}.h. Written by adaptarm {_version()} (adaptarm export). */\n" \
             f'#include "{name}.h"\n#include <math.h>\n#include <string.h>\n\n' + body + "\n" + tables + _LAW
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    h, c = out / f"{name}.h", out / f"{name}.c"
    atomic_write(h, header)
    atomic_write(c, source)
    return h, c


def _extra_state(ctl) -> str:
    """The header's words for the state after the weights."""
    if ctl.n_aug:
        return ", augmentation filter"
    if ctl.n_mem:
        return f", {ctl.n_filt} composite-learning filter states and {ctl.n_mem} of its memory"
    if ctl.n_filt:
        return f", {ctl.n_filt} composite-learning filter states"
    return ""


def _spatial_chain(kin, m: int):
    """The compiled spatial chain of a URDF arm (Pinocchio) or an MJCF arm (its MuJoCo model) whose task has ``m``
    rows, or None (any other kinematics: exported with ``step_xj`` only)."""
    from ..compiled.chain_spatial import from_robot, task_rows

    ch, _ = from_robot(kin)
    if ch is None or task_rows(ch) != m:
        return None
    return ch


def _version() -> str:
    from .._version import __version__

    return __version__


# The law, mirroring adaptarm.compiled.law (controller_core, gaussians, gl_fused, saturation_aware,
# null_space_torque), adaptarm.compiled.chain_planar.chain_fk_jac and adaptarm.compiled.chain_spatial
# (spatial_forward's poses, spatial_task, log3, jlog3) in the same order of operations.
_LAW = r"""
enum { S_X, S_XDOT, S_E, S_R, S_XRD, S_XRDD, S_F, S_TAU, S_RL, S_DEL, S_DF, S_T0, S_NSY, S_NSB, S_NSC, S_ROWS };

#if PLANAR
void adaptarm_kinematics(const double q[N], double x[M], double J[M * N])
{
    double phi = 0.0, px = 0.0, py = 0.0;
    int k, j;
    for (k = 0; k < N; ++k) {
        double c, s;
        phi += q[k];
        c = cos(phi);
        s = sin(phi);
        px += LENGTHS[k] * c;
        py += LENGTHS[k] * s;
        J[0 * N + k] = -LENGTHS[k] * s;
        J[1 * N + k] = LENGTHS[k] * c;
#if KPOSE
        J[2 * N + k] = 1.0;
#endif
    }
    x[0] = px;
    x[1] = py;
#if KPOSE
    x[2] = phi;
#endif
    for (j = N - 2; j >= 0; --j) {
        J[0 * N + j] += J[0 * N + j + 1];
        J[1 * N + j] += J[1 * N + j + 1];
    }
}
#endif

#if NULLTERM
/* Cholesky solve of A y = b for SPD A (m x m); 0 if A is not SPD. */
static int spd_solve(const double A[M][M], const double *b, double L[M][M], double *y)
{
    int i, j, k;
    for (i = 0; i < M; ++i)
        for (j = 0; j <= i; ++j) {
            double s = A[i][j];
            for (k = 0; k < j; ++k) s -= L[i][k] * L[j][k];
            if (i == j) {
                if (s <= 0.0) return 0;
                L[i][i] = sqrt(s);
            } else {
                L[i][j] = s / L[j][j];
            }
        }
    for (i = 0; i < M; ++i) {
        double s = b[i];
        for (k = 0; k < i; ++k) s -= L[i][k] * y[k];
        y[i] = s / L[i][i];
    }
    for (i = M - 1; i >= 0; --i) {
        double s = y[i];
        for (k = i + 1; k < M; ++k) s -= L[k][i] * y[k];
        y[i] = s / L[i][i];
    }
    return 1;
}
#endif

#if COMPOSITE && MEMORY
/* Weight lo + t of block e (t = ng: its bias): its filtered regressor phi_f and (in *ii) its index. */
static double phi_f(const double *w, const double a[], const double xdot[], int e, long t, long *ii)
{
    long lo = BLK[e][0], base = BLK[e][1], stride = BLK[e][2], ng = BLK[e][3];
    int kind = (int)BLK[e][5], j = (int)BLK[e][7];
    double b = t == ng ? 1.0 : a[base + stride * t];
    *ii = lo + t;
    return kind == 0 ? LAMF * (b * xdot[j] - w[NW + *ii]) - w[NW + NWD + *ii] : w[NW + NWD + *ii];
}
#endif

void adaptarm_init(adaptarm_state *s) { memcpy(s->w, W0, sizeof(s->w)); }

void adaptarm_reset(adaptarm_state *s) { adaptarm_init(s); }

void adaptarm_eval(const adaptarm_state *st, const double q[N], const double qd[N], const double x[M],
                   const double J[M * N], const double xd[M], const double vd[M], const double ad[M],
                   double tau[N], double dw[NS])
{
    double sig[S_ROWS][NSIG];
    double z[2 * N];
    double a[U > 0 ? U : 1];
    double H[3][M][M];
    const double *w = st->w;
    int i, jj, u, e;
    long t;
    memset(sig, 0, sizeof(sig));
    memset(H, 0, sizeof(H));
    for (i = 0; i < M; ++i) sig[S_X][i] = x[i];
    for (i = 0; i < M; ++i) {
        double s = 0.0;
        for (jj = 0; jj < N; ++jj) s += J[i * N + jj] * qd[jj];
        sig[S_XDOT][i] = s;
    }
    for (i = 0; i < M; ++i) sig[S_E][i] = xd[i] - sig[S_X][i]; /* (5.1) */
    for (i = 0; i < M; ++i) {
        double s1 = vd[i], s2 = ad[i];
        for (jj = 0; jj < M; ++jj) {
            s1 += LMAT[i][jj] * sig[S_E][jj];
            s2 += LMAT[i][jj] * (vd[jj] - sig[S_XDOT][jj]);
        }
        sig[S_XRD][i] = s1;  /* (5.2) */
        sig[S_XRDD][i] = s2;
        sig[S_R][i] = s1 - sig[S_XDOT][i]; /* (5.3) */
    }
    for (i = 0; i < M; ++i) sig[S_RL][i] = (SATURATION == 2 && ADAPT) ? sig[S_R][i] - w[NW + i] : sig[S_R][i];
    for (i = 0; i < N; ++i) {
        z[i] = q[i];
        z[N + i] = qd[i];
    }
    /* the distinct Gaussian nodes (eq. 3.2): D and G nodes read q, C nodes z = [q; qd] */
    for (u = 0; u < U; ++u) a[u] = 0.0;
    for (i = 0; i < N; ++i)
        for (u = 0; u < U; ++u) {
            double d = CENT[i][u] - z[i];
            a[u] += d * d;
        }
    for (i = N; i < 2 * N; ++i)
        for (u = UC0; u < UC1; ++u) {
            double d = CENT[i][u] - z[i];
            a[u] += d * d;
        }
    for (u = 0; u < U; ++u) a[u] = exp(-ISIG[u] * a[u]);
    /* GL products (eq. 2.5, 4.14-4.16) and, adapting, the laws (5.6)-(5.8), one pass over the weights */
    for (e = 0; e < E; ++e) {
        long lo = BLK[e][0], base = BLK[e][1], stride = BLK[e][2], ng = BLK[e][3], bias = BLK[e][4];
        int kind = (int)BLK[e][5], kk = (int)BLK[e][6], j = (int)BLK[e][7];
        double mult = (double)BLK[e][8];
        double v = kind == 0 ? sig[S_XRDD][j] : (kind == 1 ? sig[S_XRD][j] : 1.0);
        double f = ADAPT ? v * sig[S_RL][kk] : 0.0;
        double s = 0.0;
        if (stride == 1) {
            for (t = 0; t < ng; ++t) {
                double at = a[base + t];
                s += w[lo + t] * at;
                dw[lo + t] = GAIN[lo + t] * (at * f);
            }
        } else {
            double b = ng > 0 ? a[base] : 0.0, acc = 0.0, bf;
            for (t = 0; t < ng; ++t) acc += w[lo + t];
            s = acc * b * mult;
            bf = b * f;
            for (t = 0; t < ng; ++t) dw[lo + t] = GAIN[lo + t] * bf;
        }
        if (bias) {
            s += w[lo + ng];
            dw[lo + ng] = GAIN[lo + ng] * f;
        }
        H[kind][kk][j] = s;
    }
    for (i = 0; i < M; ++i) { /* (5.4) */
        double s = H[2][i][0], ri = sig[S_R][i];
        for (jj = 0; jj < M; ++jj)
            s += H[0][i][jj] * sig[S_XRDD][jj] + H[1][i][jj] * sig[S_XRD][jj] + KMAT[i][jj] * sig[S_R][jj];
        if (KS != 0.0) {
            if (SWITCHING == 0) s += KS * (ri > 0 ? 1.0 : (ri < 0 ? -1.0 : 0.0));
            else if (SWITCHING == 1) { double vv = ri / PHI; s += KS * (vv > 1.0 ? 1.0 : (vv < -1.0 ? -1.0 : vv)); }
            else s += KS * tanh(ri / PHI);
        }
        sig[S_F][i] = s;
    }
    for (jj = 0; jj < N; ++jj) { /* tau = J^T F_x */
        double s = 0.0;
        for (i = 0; i < M; ++i) s += J[i * N + jj] * sig[S_F][i];
        sig[S_TAU][jj] = s;
    }
#if NULLTERM
    { /* the posture term N^T tau_0 = tau_0 - J^T (J W^-1 J^T)^-1 J W^-1 tau_0 */
        double A[M][M], L[M][M];
        int k;
        for (i = 0; i < N; ++i) sig[S_T0][i] = -STIFFNESS[i] * (q[i] - POSTURE[i]) - DAMPING[i] * qd[i];
        for (i = 0; i < N; ++i) {
            double s = 0.0;
            for (jj = 0; jj < N; ++jj) s += WINV[i][jj] * sig[S_T0][jj];
            sig[S_NSY][i] = s;
        }
        for (i = 0; i < M; ++i) {
            double s = 0.0;
            for (jj = 0; jj < N; ++jj) s += J[i * N + jj] * sig[S_NSY][jj];
            sig[S_NSB][i] = s;
            for (k = 0; k <= i; ++k) {
                double aa = 0.0;
                for (jj = 0; jj < N; ++jj) {
                    double wj = 0.0;
                    int l;
                    for (l = 0; l < N; ++l) wj += WINV[jj][l] * J[k * N + l];
                    aa += J[i * N + jj] * wj;
                }
                A[i][k] = aa;
                A[k][i] = aa;
            }
        }
        if (spd_solve((const double (*)[M])A, sig[S_NSB], L, sig[S_NSC]))
            for (jj = 0; jj < N; ++jj) {
                double s = sig[S_T0][jj];
                for (i = 0; i < M; ++i) s -= J[i * N + jj] * sig[S_NSC][i];
                sig[S_TAU][jj] += s;
            }
    }
#endif
    for (jj = 0; jj < N; ++jj) tau[jj] = sig[S_TAU][jj];
    if (!ADAPT) {
        for (i = 0; i < NS; ++i) dw[i] = 0.0;
        return;
    }
#if COMPOSITE
    { /* composite learning: eps = H[F_x] - w^T phi_f, the term GAIN kappa phi_f eps, the filters after the weights */
        const double *yD = w + NW, *y2 = w + NW + NWD, *yF = w + NW + NWD + NW;
        double pred[M];
        int pass;
        for (i = 0; i < M; ++i) pred[i] = 0.0;
        for (pass = 0; pass < (MEMORY ? 1 : 2); ++pass) {
            for (e = 0; e < E; ++e) {
                long lo = BLK[e][0], base = BLK[e][1], stride = BLK[e][2], ng = BLK[e][3], nb = ng + BLK[e][4];
                int kind = (int)BLK[e][5], kk = (int)BLK[e][6], j = (int)BLK[e][7];
                double xj = sig[S_XDOT][j], ek = KAPPA * pred[kk];
                for (t = 0; t < nb; ++t) {
                    long ii = lo + t;
                    double b = t == ng ? 1.0 : a[base + stride * t];
                    double phi = kind == 0 ? LAMF * (b * xj - yD[ii]) - y2[ii] : y2[ii];
                    if (pass == 1) {
                        dw[ii] += GAIN[ii] * (phi * ek);
                        continue;
                    }
                    pred[kk] += w[ii] * phi;
                    if (kind == 0) {
                        double rate = 0.0;
                        if (t < ng) { /* the Gaussian's rate along qd */
                            long uu = base + stride * t;
                            double sr = 0.0;
                            for (i = 0; i < N; ++i) sr += (q[i] - CENT[i][uu]) * qd[i];
                            rate = -2.0 * b * sr * ISIG[uu];
                        }
                        dw[NW + ii] = LAMF * (b * xj - yD[ii]);
                        dw[NW + NWD + ii] = LAMF * (rate * xj - y2[ii]);
                    } else {
                        dw[NW + NWD + ii] = LAMF * ((kind == 1 ? b * xj : b) - y2[ii]);
                    }
                }
            }
            if (pass == 0)
                for (i = 0; i < M; ++i) {
                    pred[i] = yF[i] - pred[i];
                    dw[NW + NWD + NW + i] = LAMF * (sig[S_F][i] - yF[i]);
                }
        }
#if MEMORY
        { /* the memory form: per row k, dw += GAIN kappa (N_k - Theta_k w_k), Theta_k' = phi phi^T - lm Theta_k,
             N_k' = phi H[F_x,k] - lm N_k (Theta_k, N_k after the filters, row after row) */
            long off = 0;
            int k, e1, e2;
            for (k = 0; k < M; ++k) {
                long p = 0, aa = 0, mt;
                for (e1 = 0; e1 < E; ++e1)
                    if (BLK[e1][6] == k) p += BLK[e1][3] + BLK[e1][4];
                mt = NW + NWD + NW + M + off;
                for (e1 = 0; e1 < E; ++e1) {
                    long t1;
                    if (BLK[e1][6] != k) continue;
                    for (t1 = 0; t1 < BLK[e1][3] + BLK[e1][4]; ++t1) {
                        long i1, bb = 0, t2;
                        double phi1 = phi_f(w, a, sig[S_XDOT], e1, t1, &i1), tw = 0.0, na;
                        for (e2 = 0; e2 < E; ++e2) {
                            if (BLK[e2][6] != k) continue;
                            for (t2 = 0; t2 < BLK[e2][3] + BLK[e2][4]; ++t2) {
                                long i2;
                                double phi2 = phi_f(w, a, sig[S_XDOT], e2, t2, &i2), th = w[mt + aa * p + bb];
                                tw += th * w[i2];
                                dw[mt + aa * p + bb] = phi1 * phi2 - LAMM * th;
                                ++bb;
                            }
                        }
                        na = w[mt + p * p + aa];
                        dw[i1] += GAIN[i1] * (KAPPA * (na - tw));
                        dw[mt + p * p + aa] = phi1 * yF[k] - LAMM * na;
                        ++aa;
                    }
                }
                off += p * p + p;
            }
        }
#endif
    }
#endif
#if SATURATION != 0
    { /* saturation-aware adaptation: the deficit delta = tau - sat(tau) */
        int any = 0;
        for (i = 0; i < N; ++i) {
            double tm = TAU_LIMIT[i], tv = sig[S_TAU][i];
            double d = tv > tm ? tv - tm : (tv < -tm ? tv + tm : 0.0);
            sig[S_DEL][i] = d;
            any |= d != 0.0;
        }
#if SATURATION == 1
        if (any)
            for (e = 0; e < E; ++e) { /* conditional: stop row k while it drives a saturated joint further */
                int kk = (int)BLK[e][6], push = 0;
                double rk = sig[S_R][kk];
                for (i = 0; i < N; ++i) push |= J[kk * N + i] * rk * sig[S_DEL][i] > 0.0;
                if (push)
                    for (t = 0; t < BLK[e][3] + BLK[e][4]; ++t) dw[BLK[e][0] + t] = 0.0;
            }
#else
        { /* augmented: J^T dF = delta (Gaussian elimination, partial pivoting), eps' = lambda (K^-1 dF - eps) */
            double A[M][M];
            int c, pr;
            for (i = 0; i < M; ++i) sig[S_DF][i] = 0.0;
            if (any) {
                for (i = 0; i < M; ++i) {
                    for (jj = 0; jj < M; ++jj) A[i][jj] = J[jj * N + i];
                    sig[S_DF][i] = sig[S_DEL][i];
                }
                for (c = 0; c < M; ++c) {
                    double piv;
                    pr = c;
                    for (i = c + 1; i < M; ++i) if (fabs(A[i][c]) > fabs(A[pr][c])) pr = i;
                    if (pr != c) {
                        double tmp;
                        for (jj = 0; jj < M; ++jj) { tmp = A[c][jj]; A[c][jj] = A[pr][jj]; A[pr][jj] = tmp; }
                        tmp = sig[S_DF][c]; sig[S_DF][c] = sig[S_DF][pr]; sig[S_DF][pr] = tmp;
                    }
                    piv = A[c][c];
                    for (i = c + 1; i < M; ++i) {
                        double fct = A[i][c] / piv;
                        for (jj = c; jj < M; ++jj) A[i][jj] -= fct * A[c][jj];
                        sig[S_DF][i] -= fct * sig[S_DF][c];
                    }
                }
                for (i = M - 1; i >= 0; --i) {
                    double s = sig[S_DF][i];
                    for (jj = i + 1; jj < M; ++jj) s -= A[i][jj] * sig[S_DF][jj];
                    sig[S_DF][i] = s / A[i][i];
                }
            }
            for (i = 0; i < M; ++i) {
                double s = 0.0;
                for (jj = 0; jj < M; ++jj) s += KINV[i][jj] * sig[S_DF][jj];
                dw[NW + i] = AUG * (s - w[NW + i]);
            }
        }
#endif
    }
#endif
    { /* robust modifications: dead zone, sigma/e-modification, projection onto ||w|| <= R */
        double rn = 0.0, leak;
        for (i = 0; i < M; ++i) rn += sig[S_R][i] * sig[S_R][i];
        rn = sqrt(rn);
        if (DEAD_ZONE > 0.0 && rn < DEAD_ZONE) {
            for (i = 0; i < NW; ++i) dw[i] = 0.0;
            return;
        }
        leak = SIGMA + NU * rn;
        if (leak != 0.0)
            for (i = 0; i < NW; ++i) dw[i] -= leak * GAIN[i] * w[i];
        if (RADIUS > 0.0) {
            double ww = 0.0, wd = 0.0, wgw = 0.0;
            for (i = 0; i < NW; ++i) {
                ww += w[i] * w[i];
                wd += w[i] * dw[i];
                wgw += w[i] * GAIN[i] * w[i];
            }
            if (ww >= RADIUS * RADIUS && wd > 0.0 && wgw > 0.0) {
                double cc = wd / wgw;
                for (i = 0; i < NW; ++i) dw[i] -= cc * GAIN[i] * w[i];
            }
        }
    }
}

#if SPATIAL
static void mm3(const double A[9], const double B[9], double C[9])
{
    int i, j;
    for (i = 0; i < 3; ++i)
        for (j = 0; j < 3; ++j)
            C[3 * i + j] = A[3 * i + 0] * B[0 + j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
}

static void mv3(const double A[9], const double x[3], double y[3])
{
    int i;
    for (i = 0; i < 3; ++i) y[i] = A[3 * i + 0] * x[0] + A[3 * i + 1] * x[1] + A[3 * i + 2] * x[2];
}

static void rot_axis(const double a[3], double q, double R[9])
{
    double c = cos(q), s = sin(q), v = 1.0 - c, x = a[0], y = a[1], z = a[2];
    R[0] = c + x * x * v; R[1] = x * y * v - z * s; R[2] = x * z * v + y * s;
    R[3] = y * x * v + z * s; R[4] = c + y * y * v; R[5] = y * z * v - x * s;
    R[6] = z * x * v - y * s; R[7] = z * y * v + x * s; R[8] = c + z * z * v;
}

#if TASK == 2
static double log3_(const double R[9], double r[3])
{
    double tr = R[0] + R[4] + R[8], vx = 0.5 * (R[7] - R[5]), vy = 0.5 * (R[2] - R[6]), vz = 0.5 * (R[3] - R[1]);
    double s = sqrt(vx * vx + vy * vy + vz * vz), c = 0.5 * (tr - 1.0), th = atan2(s, c), k, ax, ay, az, nrm;
    if (s > 1e-3 || c > 0.0) {
        double f = s > 1e-12 ? th / s : 1.0 + th * th / 6.0;
        r[0] = f * vx; r[1] = f * vy; r[2] = f * vz;
        return th;
    }
    k = 1.0 / (1.0 - c);
    if (R[0] >= R[4] && R[0] >= R[8]) {
        ax = sqrt(fmax(0.0, (R[0] - c) * k)); ay = 0.5 * (R[1] + R[3]) * k / ax; az = 0.5 * (R[2] + R[6]) * k / ax;
    } else if (R[4] >= R[8]) {
        ay = sqrt(fmax(0.0, (R[4] - c) * k)); ax = 0.5 * (R[1] + R[3]) * k / ay; az = 0.5 * (R[5] + R[7]) * k / ay;
    } else {
        az = sqrt(fmax(0.0, (R[8] - c) * k)); ax = 0.5 * (R[2] + R[6]) * k / az; ay = 0.5 * (R[5] + R[7]) * k / az;
    }
    if (ax * vx + ay * vy + az * vz < 0.0) { ax = -ax; ay = -ay; az = -az; }
    nrm = sqrt(ax * ax + ay * ay + az * az);
    r[0] = th * ax / nrm; r[1] = th * ay / nrm; r[2] = th * az / nrm;
    return th;
}

static void jlog3_(const double r[3], double th, double out[9])
{
    double a, K[9], K2[9];
    int i, j;
    if (th < 1e-3) {
        a = 1.0 / 12.0 + th * th / 720.0;
    } else {
        double s = sin(th), c = cos(th), half_cot = (1.0 + c) / s;
        a = 1.0 / (th * th) - half_cot / (2.0 * th);
    }
    K[0] = 0.0; K[1] = -r[2]; K[2] = r[1];
    K[3] = r[2]; K[4] = 0.0; K[5] = -r[0];
    K[6] = -r[1]; K[7] = r[0]; K[8] = 0.0;
    mm3(K, K, K2);
    for (i = 0; i < 3; ++i)
        for (j = 0; j < 3; ++j) out[3 * i + j] = (i == j ? 1.0 : 0.0) + 0.5 * K[3 * i + j] + a * K2[3 * i + j];
}
#endif

void adaptarm_kinematics(const double q[N], double x[M], double J[M * N])
{
    /* every joint frame's pose from its parent's (row 0 the base), the world axes, then the task frame */
    double R[(N + 1) * 9], P[(N + 1) * 3], W[(N + 1) * 3], Rpre[9], Rq[9], Rf[9], pfw[3], T[6 * N];
    int i, j, k, fj = FRAME_JOINT + 1;
    for (i = 0; i < 9; ++i) R[i] = (i % 4 == 0) ? 1.0 : 0.0;
    for (i = 0; i < 3; ++i) P[i] = 0.0;
    for (k = 0; k < N; ++k) {
        int pk = (int)PARENT[k] + 1;
        mm3(R + 9 * pk, RP + 9 * k, Rpre);
        mv3(R + 9 * pk, PP + 3 * k, P + 3 * (k + 1));
        mv3(Rpre, AXIS + 3 * k, W + 3 * (k + 1));
        for (i = 0; i < 3; ++i) P[3 * (k + 1) + i] += P[3 * pk + i];
        if (JTYPE[k] == 0) {
            rot_axis(AXIS + 3 * k, q[k], Rq);
            mm3(Rpre, Rq, R + 9 * (k + 1));
        } else {
            for (i = 0; i < 9; ++i) R[9 * (k + 1) + i] = Rpre[i];
            for (i = 0; i < 3; ++i) P[3 * (k + 1) + i] += W[3 * (k + 1) + i] * q[k];
        }
    }
    mm3(R + 9 * fj, RF, Rf);
    mv3(R + 9 * fj, PF, pfw);
    for (i = 0; i < 3; ++i) pfw[i] += P[3 * fj + i];
    for (j = 0; j < N; ++j) { /* the frame's world Jacobian, linear rows first */
        const double *w = W + 3 * (j + 1), *pj = P + 3 * (j + 1);
        if (!MOVES[j]) {
            for (i = 0; i < 6; ++i) T[i * N + j] = 0.0;
        } else if (JTYPE[j] == 0) {
            double d0 = pfw[0] - pj[0], d1 = pfw[1] - pj[1], d2 = pfw[2] - pj[2];
            T[0 * N + j] = w[1] * d2 - w[2] * d1;
            T[1 * N + j] = w[2] * d0 - w[0] * d2;
            T[2 * N + j] = w[0] * d1 - w[1] * d0;
            for (i = 0; i < 3; ++i) T[(3 + i) * N + j] = w[i];
        } else {
            for (i = 0; i < 3; ++i) { T[i * N + j] = w[i]; T[(3 + i) * N + j] = 0.0; }
        }
    }
    for (i = 0; i < (TASK == 0 ? 2 : 3); ++i) {
        x[i] = pfw[i];
        for (j = 0; j < N; ++j) J[i * N + j] = T[i * N + j];
    }
#if TASK == 2
    {
        double Rrel[9], r[3], Jl[9], c[3], th;
        for (i = 0; i < 3; ++i)
            for (j = 0; j < 3; ++j) Rrel[3 * i + j] = R0[0 + i] * Rf[0 + j] + R0[3 + i] * Rf[3 + j] + R0[6 + i] * Rf[6 + j];
        th = log3_(Rrel, r);
        for (i = 0; i < 3; ++i) x[3 + i] = r[i];
        jlog3_(r, th, Jl);
        for (j = 0; j < N; ++j) {
            for (i = 0; i < 3; ++i)
                c[i] = Rf[0 + i] * T[3 * N + j] + Rf[3 + i] * T[4 * N + j] + Rf[6 + i] * T[5 * N + j];
            for (i = 0; i < 3; ++i) J[(3 + i) * N + j] = Jl[3 * i + 0] * c[0] + Jl[3 * i + 1] * c[1] + Jl[3 * i + 2] * c[2];
        }
    }
#endif
}
#endif

void adaptarm_step_xj(adaptarm_state *s, const double q[N], const double qd[N], const double x[M],
                      const double J[M * N], const double xd[M], const double vd[M], const double ad[M],
                      double tau[N])
{
    double dw[NS];
    int i;
    adaptarm_eval(s, q, qd, x, J, xd, vd, ad, tau, dw);
    for (i = 0; i < NS; ++i) s->w[i] = s->w[i] + DT * dw[i];
}

#if PLANAR || SPATIAL
void adaptarm_step(adaptarm_state *s, const double q[N], const double qd[N], const double xd[M],
                   const double vd[M], const double ad[M], double tau[N])
{
    double x[M], J[M * N];
    memset(J, 0, sizeof(J));
    adaptarm_kinematics(q, x, J);
    adaptarm_step_xj(s, q, qd, x, J, xd, vd, ad, tau);
}
#endif
"""
