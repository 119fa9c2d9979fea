r"""The layout of everything the kernels read and write: named structures and named indices.

The kernels take their arrays in a few named structures (namedtuples, which numba compiles to plain
structs: reading a field costs nothing), and read parameter vectors and work rows by the named index
constants below, never by bare numbers. Each vector's names are listed once (``IPAR``, ``FPAR``, …)
and the constants are checked against the lists by ``tests/test_kernels_spec.py``; the packers
(:func:`pack_ipar`, :func:`pack_fpar`, :func:`pack_ppar`) build the vectors from the same names.

``Controller`` — the packed controller (:func:`adaptarm.controllers.packed.pack_controller`):

    cent (2n, U), isig (U,)     distinct Gaussian nodes of the D, C and G networks (eq. 3.2), one row
                                per input coordinate (D and G nodes use the first n)
    blk (E, 9) int              per element block, columns ``BLK``: lo, base, stride, gaussians, bias,
                                kind, k, j, mult (kind 0: D, v = ẍ_r; 1: C, v = ẋ_r; 2: G, v = 1;
                                mult: how many identical weights the block's one stored weight stands for)
    gain (2, nw)                diagonal adaptation gains Γ, Q, N; the multiplicity of each stored weight
    mats (3, m, m)              K, Λ, K⁻¹ (``MAT_K``, ``MAT_LAMBDA``, ``MAT_KINV``)
    ipar int                    ``IPAR``
    fpar float                  ``FPAR``, then the kinematics' n link lengths from ``FP_LENGTHS``,
                                then the n torque limits τ̄, then (``null`` = 1, a redundant arm's
                                posture term) the posture q₀, stiffness K₀, damping B₀ (n each) and
                                the projector's W⁻¹ (n·n, row-major; the identity for "kinematic"),
                                then (``constraint`` ≠ 0) the task-error bound: mask, ρ₀ or k_b, ρ∞, ℓ
                                (m each) and the funnel's ``n_rearm`` re-arm times

``ControllerWork`` — where the law writes (:func:`adaptarm.controllers.packed.controller_work`):
sig (19, M) rows ``SIG`` (``clock``: the time the caller evaluates the law at, in column 0; ``pred``: composite learning's ε); J (m, n); H (6, m, m) D̂, Ĉ, Ĝ, a scratch matrix, J W⁻¹ Jᵀ and its
Cholesky factor; a (2U,) Gaussian
values, then work space; dw (nw + m_ε,) the state derivative where no caller's array takes it.

``ChainPlant`` — a planar chain per payload epoch: Mc (E, n, n), Ic (E, n, n), wv (E, n); ppar
``PPAR`` then the n link lengths from ``PP_LENGTHS``, then the n torque limits; payload (E,).

``SpatialPlant`` — a URDF arm (:mod:`adaptarm.compiled.chain_spatial`) in place of a ``ChainPlant``: the
loop specializes on the plant's type (``compiled/loop.py``), and both have ``ppar`` and ``payload``.

``LoopWork`` — the loop's work: pw (12, M) rows ``PW``; pm (12, M, M) matrices ``PM``; dD (n, n, n);
K6 (6, N) the RK4 stages; R3 (3, m) the reference now; col the recording matrix's column of each
``REC`` signal (from :func:`adaptarm.signals.columns`, so the kernels never hard-code the order).

Sensor noise: nz (R + 1, 2n); row 0 = [noise_dt, on]; row 1 + ⌊t/noise_dt⌋ = [δq, δq̇]. Reference (the
layout of :class:`adaptarm.references.CompiledReference`): refc (m,) centre, refp [radius, ω, phase,
axis0, axis1], sines (S, 4) rows [axis, A, ω, φ], knots (K + 1,) and coef (K, order, m) of a piecewise
polynomial, ppar [periodic]. The loop's cursor ``cur`` has ``CUR``.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

from ..references.base import CompiledReference

Controller = namedtuple("Controller", ["cent", "isig", "blk", "gain", "mats", "ipar", "fpar"])
ControllerWork = namedtuple("ControllerWork", ["sig", "J", "H", "a", "dw"])
ChainPlant = namedtuple("ChainPlant", ["Mc", "Ic", "wv", "ppar", "payload"])
Reference = CompiledReference  # the one layout, defined beside the references that fill it
LoopWork = namedtuple("LoopWork", ["pw", "pm", "dD", "K6", "R3", "col"])
#: a URDF arm as the compiled loop's plant: a spatial chain per payload epoch (``mass``, ``com``,
#: ``Icom`` with a leading epoch axis; the rest of ``ch`` is shared), the controller's kinematics
#: ``kin`` (the arm without payload), both works, and ``ppar``, ``payload`` as a ChainPlant's
SpatialPlant = namedtuple("SpatialPlant", ["ch", "mass", "com", "Icom", "kin", "work", "kwork", "ppar", "payload"])

#: rows of ``ControllerWork.sig``: x, ẋ, e, r, ẋ_r, ẍ_r, F_x, z = [q; q̇], τ, ones, the laws' error
#: (r, or r − ε), the saturation deficit δ, ΔF; the null-space term's τ₀, W⁻¹τ₀, J W⁻¹τ₀ and the solve's result;
#: the time; composite learning's prediction error ε = H[F_x] − ŵᵀφ_f (its own ε, not the augmented error's)
SIG = ("x", "xdot", "e", "r", "xr_dot", "xr_ddot", "F", "z", "tau", "one", "r_law", "delta", "dF", "tau0", "ns_y",
       "ns_b", "ns_c", "clock", "pred")
(SIG_X, SIG_XDOT, SIG_E, SIG_R, SIG_XRD, SIG_XRDD, SIG_F, SIG_Z, SIG_TAU, SIG_ONE, SIG_RL, SIG_DEL, SIG_DF, SIG_T0,
 SIG_NSY, SIG_NSB, SIG_NSC, SIG_CLK, SIG_PRED) = range(19)

#: ``ControllerWork.H`` matrices: D̂_x, Ĉ_x, Ĝ_x, a scratch matrix, J W⁻¹ Jᵀ, its Cholesky factor
H_D, H_C, H_G, H_SCRATCH, H_NSA, H_NSL = range(6)

#: ``Controller.ipar``: adapting?, pose kinematics?, switching function, joints, task rows, node
#: ranges of the D, C, G networks, saturation mode (0 none, 1 conditional, 2 augmented), weights stored,
#: a null-space posture term (0 none, 1 with the W⁻¹ in ``fpar``), one gain per block (every weight of a
#: block, its bias included, has the same adaptation gain: the real-time step then fuses the law's
#: products with the forward-Euler update, :func:`adaptarm.compiled.law.gl_euler`), the task-error bound,
#: the funnel's re-arm times, composite learning (0 the gradient laws, 1 composite: the filter states
#: follow the weights, :func:`adaptarm.compiled.law.composite_terms`), the D network's weights nD and
#: composite learning's memory form (1: Θ_k, N_k of each task row after the filters,
#: :func:`adaptarm.compiled.law.composite_memory`)
IPAR = ("adapt", "kpose", "switching", "n", "m", "uD0", "uD1", "uC0", "uC1", "uG0", "uG1", "saturation", "nw", "null",
        "block_gain", "constraint", "n_rearm", "composite", "nwD", "memory")
(IP_ADAPT, IP_KPOSE, IP_SWITCHING, IP_N, IP_M, IP_UD0, IP_UD1, IP_UC0, IP_UC1, IP_UG0, IP_UG1, IP_SATURATION,
 IP_NW, IP_NULL, IP_BLOCK_GAIN, IP_CON, IP_NREARM, IP_COMPOSITE, IP_NWD, IP_MEMORY) = range(20)

#: ``ipar[IP_CON]``: the task-error bound (:mod:`adaptarm.controllers.constraints`): none, a funnel, a barrier
CON_NONE, CON_FUNNEL, CON_BARRIER = range(3)
CONSTRAINT_CODES = {"funnel": CON_FUNNEL, "barrier": CON_BARRIER}

#: the kernels' codes for ``ipar[IP_SWITCHING]`` and ``ipar[IP_SATURATION]``: the compiled layer's own
#: tables (a controller maps its names to them, :func:`adaptarm.controllers.packed.pack_controller`)
SWITCH_SIGN, SWITCH_SAT, SWITCH_TANH = range(3)
SWITCHING_CODES = {"sign": SWITCH_SIGN, "sat": SWITCH_SAT, "tanh": SWITCH_TANH}
SAT_NONE, SAT_CONDITIONAL, SAT_AUGMENTED = range(3)
SATURATION_CODES = {"none": SAT_NONE, "conditional": SAT_CONDITIONAL, "augmented": SAT_AUGMENTED}

#: ``Controller.fpar`` scalars: k_s, boundary layer φ, σ- and ν (e-) modification, projection radius
#: (0: off), dead zone δ, augmentation bandwidth λ_a, the barrier's gain c and the bound's clip of |ξ|,
#: composite learning's gain κ, filter bandwidth λ_f and the memory's forgetting rate λ_m; the link lengths
#: follow, then the torque limits
FPAR = ("ks", "phi", "sigma", "nu", "radius", "dead_zone", "aug_bandwidth", "con_gain", "con_clip", "kappa", "lam_f",
        "lam_m")
(FP_KS, FP_PHI, FP_SIGMA, FP_NU, FP_RADIUS, FP_DEAD_ZONE, FP_AUG, FP_CON_GAIN, FP_CON_CLIP, FP_KAPPA, FP_LAMF,
 FP_LAMM) = range(12)
FP_LENGTHS = 12

#: ``ChainPlant.ppar`` scalars: gravity, pose task?, the Jacobian's singularity cut-off, the state
#: bound; the link lengths follow, then the torque limits
PPAR = ("g", "pose", "max_cond", "state_bound")
PP_G, PP_POSE, PP_MAX_COND, PP_STATE_BOUND = range(4)
PP_LENGTHS = 4

#: ``Controller.blk`` columns
BLK = ("lo", "base", "stride", "gaussians", "bias", "kind", "k", "j", "mult")
BLK_LO, BLK_BASE, BLK_STRIDE, BLK_NG, BLK_BIAS, BLK_KIND, BLK_K, BLK_J, BLK_MULT = range(9)

#: ``Controller.mats``
MAT_K, MAT_LAMBDA, MAT_KINV = range(3)

#: rows of ``LoopWork.pw``: cos φ, sin φ, h = C q̇, G, q̈, the dynamics' right-hand side, true q, q̇,
#: the plant's x, (unused), measured q, q̇
PW = ("cos", "sin", "h", "G", "qdd", "rhs", "q", "qd", "x", "spare", "q_meas", "qd_meas")
W_COS, W_SIN, W_H, W_G, W_QDD, W_RHS, W_Q, W_QD, W_X, W_SPARE, W_QM, W_QDM = range(12)

#: matrices of ``LoopWork.pm``: D, its Cholesky factor, the plant's J and J̇, C, the condition
#: number's work, J⁻¹, a product/inverse work matrix, D_x, J⁻¹J̇, C − D J⁻¹J̇, C_x
PM = ("D", "L", "J", "Jdot", "C", "cond", "Jinv", "T1", "Dx", "T2", "T3", "Cx")
M_D, M_L, M_J, M_JD, M_C, M_COND, M_JI, M_T1, M_DX, M_T2, M_T3, M_CX = range(12)

#: the loop's cursor: segment, step in it, samples, steps so far, a sample pending
CUR = ("segment", "step", "samples", "steps", "pending")
CUR_SEGMENT, CUR_STEP, CUR_SAMPLES, CUR_STEPS, CUR_PENDING = range(5)

#: the compiled sampled loop's cursor (:mod:`adaptarm.compiled.loop_sampled`): the next sample, the weight buffer
#: holding the current weights, rows recorded in this call's matrix, samples whose torque the actuators changed
SCUR = ("sample", "parity", "rows", "saturated")
SC_SAMPLE, SC_PARITY, SC_ROWS, SC_SATURATED = range(4)

#: the recorded signals the compiled recorder writes (``LoopWork.col`` holds their columns)
REC = ("t", "q", "qd", "tau", "x", "xdot", "x_d", "xdot_d", "Fx", "r", "e", "Gx_hat", "Gx", "Dx_norm", "Dx_hat_norm",
       "Cx_norm", "Cx_hat_norm", "Gx_norm", "Gx_hat_norm", "V_r", "weight_norm", "payload", "cond_J",
       "Dx_err", "Cx_err", "Gx_err", "Cxv_norm", "Cxv_err", "prediction_error")
(REC_T, REC_Q, REC_QD, REC_TAU, REC_X, REC_XDOT, REC_XD, REC_XDOTD, REC_FX, REC_R, REC_E, REC_GXH, REC_GX, REC_DXN,
 REC_DXHN, REC_CXN, REC_CXHN, REC_GXN, REC_GXHN, REC_VR, REC_WN, REC_PAYLOAD, REC_COND,
 REC_DXE, REC_CXE, REC_GXE, REC_CXVN, REC_CXVE, REC_PRED) = range(29)


def _pack(names: tuple, values: dict, dtype) -> np.ndarray:
    missing = set(names) - set(values)
    extra = set(values) - set(names)
    if missing or extra:
        raise KeyError(f"fields {sorted(missing)} missing, {sorted(extra)} unknown")
    return np.array([values[k] for k in names], dtype=dtype)


def pack_ipar(**values) -> np.ndarray:
    """``Controller.ipar`` from its named fields (every one of ``IPAR``)."""
    return _pack(IPAR, values, np.int64)


def pack_fpar(lengths, tau_limits, null=None, constraint=None, **values) -> np.ndarray:
    """``Controller.fpar``: the ``FPAR`` scalars, then the link lengths, then the torque limits, then
    (``null`` = ``(posture, stiffness, damping, W⁻¹)``) the null-space term's parameters, then
    (``constraint`` = ``(mask, a, b, rate, rearm times)``, m each but the times) the task-error bound's:
    per axis 1/0 constrained, ρ₀ or k_b, ρ∞, ℓ, then the funnel's re-arm times (:func:`constraint_base`)."""
    parts = [_pack(FPAR, values, float), np.asarray(lengths, float), np.asarray(tau_limits, float)]
    if null is not None:
        parts += [np.asarray(v, float).ravel() for v in null]
    if constraint is not None:
        parts += [np.asarray(v, float).ravel() for v in constraint]
    return np.concatenate(parts)


def constraint_base(n: int, null: int) -> int:
    """Where the task-error bound's parameters start in ``Controller.fpar`` (after a null-space term's)."""
    return FP_LENGTHS + 2 * n + (3 * n + n * n if null != 0 else 0)


def pack_ppar(lengths, tau_max, **values) -> np.ndarray:
    """``ChainPlant.ppar``: the ``PPAR`` scalars, then the link lengths, then the torque limits."""
    return np.concatenate([_pack(PPAR, values, float), np.asarray(lengths, float), np.asarray(tau_max, float)])


def record_columns(cols: dict) -> np.ndarray:
    """``LoopWork.col`` from :func:`adaptarm.signals.columns` (``compiled=True``): each ``REC`` signal's first column."""
    return np.array([cols[name][0] for name in REC], dtype=np.int64)
