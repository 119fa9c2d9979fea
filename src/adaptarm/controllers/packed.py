"""The paper's controller in the compiled kernels' form: packing, weight collapse, work arrays.

:func:`pack_controller` is the controller's compiled form (:meth:`RBFTaskSpaceController.compiled_form`):
the structure :class:`adaptarm.compiled.spec.Controller` whose layout :mod:`adaptarm.compiled.spec`
documents. It lives with the controller because it reads the controller's own fields; the kernels
below it know nothing of the class.
"""

from __future__ import annotations

import numpy as np

from ..compiled import spec
from .constraints import XI_CLIP
from .ge1997 import RBFTaskSpaceController

__all__ = ["pack_controller", "collapse_weights", "controller_work"]


def pack_controller(ctl: RBFTaskSpaceController):
    """The controller as a :class:`~adaptarm.compiled.spec.Controller` (its layout is documented in :mod:`.kernels`)."""
    from ..compiled.spec import Controller

    n, m = ctl.n, ctl.m
    chain = getattr(ctl.kinematics, "chain_parameters", None)
    kin = (chain() if chain is not None else None) or {"lengths": np.zeros(n), "pose": False}  # x, J supplied by the caller
    cents, sigs, blks = [], [], []
    ranges = []
    u0 = 0
    w0 = 0
    for kind, net in enumerate((ctl.D_net, ctl.C_net, ctl.G_net)):
        c, s, blocks = net.node_table()
        padded = np.zeros((c.shape[0], 2 * n))
        padded[:, : c.shape[1]] = c
        cents.append(padded)
        sigs.append(s)
        rows, cols = net.shape
        off = net.layout.offsets
        for e in range(rows * cols):
            base, stride, ng, bias = blocks[e]
            blks.append((w0 + off[e], u0 + base, stride, ng, bias, kind, e // cols, e % cols, 1))
        ranges += [u0, u0 + c.shape[0]]
        u0 += c.shape[0]
        w0 += net.size
    g = np.concatenate([ctl.Gamma.diagonal, ctl.Q.diagonal, ctl.N.diagonal])
    gain = np.ascontiguousarray(np.stack([g, np.ones_like(g)]))  # gains; multiplicity 1: every weight stored
    mats = np.ascontiguousarray(np.stack([ctl.K, ctl.Lambda, ctl.K_inv]))
    uD0, uD1, uC0, uC1, uG0, uG1 = ranges
    ipar = spec.pack_ipar(adapt=int(ctl.adapt), kpose=int(bool(kin["pose"])), switching=spec.SWITCHING_CODES[ctl.switching],
                          n=n, m=m, uD0=uD0, uD1=uD1, uC0=uC0, uC1=uC1, uG0=uG0, uG1=uG1,
                          saturation=spec.SATURATION_CODES[ctl.saturation], nw=ctl.n_weights,
                          null=_null_code(ctl.null_space), block_gain=0, constraint=0, n_rearm=0,
                          composite=int(ctl.composite), nwD=ctl.D_net.size, memory=int(ctl.n_mem > 0))
    ns = ctl.null_space
    null = None if ns is None else (ns.posture, ns.stiffness, ns.damping, ns.constant_weight_inverse)
    limits = ctl.tau_limits if ctl.tau_limits is not None else np.full(n, np.inf)
    con, block, gain_c = ctl.constraint, None, 0.0
    if con is not None and con.enforce:
        ipar[spec.IP_CON] = spec.CONSTRAINT_CODES[con.kind]
        mask = con.mask.astype(float)
        if con.kind == "funnel":
            block = (mask, np.where(con.mask, con.rho_0, 0.0), np.where(con.mask, con.rho_inf, 0.0),
                     np.where(con.mask, con.rate, 0.0), con.rearm_at)
            ipar[spec.IP_NREARM] = con.rearm_at.size
        else:
            block = (mask, np.where(con.mask, con.k_b, 0.0), np.zeros(m), np.zeros(m), np.zeros(0))
            gain_c = con.gain
    fpar = spec.pack_fpar(kin["lengths"], limits, null, block, ks=ctl.ks, phi=ctl.boundary_layer or 1.0,
                          sigma=ctl.sigma_mod, nu=ctl.e_mod, radius=ctl.projection_radius or 0.0, dead_zone=ctl.dead_zone,
                          aug_bandwidth=ctl.augmentation_bandwidth, con_gain=gain_c,
                          con_clip=XI_CLIP if block is not None else 1.0,
                          kappa=ctl.composite_gain, lam_f=ctl.filter_bandwidth,
                          lam_m=ctl.memory_forgetting or 0.0)
    blk = np.ascontiguousarray(np.array(blks, dtype=np.int64).reshape(-1, 9))
    ipar[spec.IP_BLOCK_GAIN] = int(block_gain_uniform(blk, gain[0]))
    # centres transposed, one row per input coordinate: the distance loops then run over nodes (vectorised)
    return Controller(np.ascontiguousarray(np.concatenate(cents).T), np.ascontiguousarray(np.concatenate(sigs)),
                      blk, gain, mats, ipar, fpar)


def _null_code(ns) -> int:
    """``Controller.ipar``'s ``null``: 0 no posture term, 1 with a weight W⁻¹, 2 with W⁻¹ = I (the kinematic
    projector: the kernel skips the products with the identity, the same numbers)."""
    if ns is None:
        return 0
    w = np.asarray(ns.constant_weight_inverse, dtype=float)
    return 2 if np.array_equal(w, np.eye(w.shape[0])) else 1


def block_gain_uniform(blk, g) -> bool:
    """Whether every block's weights (its bias included) share one adaptation gain (``Controller.ipar``'s
    ``block_gain``): true for scalar Γ, Q, N, the paper's and the usual case."""
    for row in blk:
        lo, ng, bias = int(row[spec.BLK_LO]), int(row[spec.BLK_NG]), int(row[spec.BLK_BIAS])
        seg = g[lo : lo + ng + bias]
        if seg.size and not np.all(seg == seg[0]):
            return False
    return True


def collapse_weights(ctl, w0):
    """The exact reduction of identical weights: ``(ctl, w0, expand)``, a :class:`~adaptarm.compiled.spec.Controller`
    and its initial weights that store once the weights of every block whose nodes are one
    Gaussian (``stride = 0``), whose gains are equal and whose initial weights are equal — their derivatives (5.6)–(5.8) and every robust modification
    are then equal too, so they stay equal for all time. The block keeps one stored weight with
    multiplicity ``gaussians`` (the GL product multiplies by it; norms and the projection count it).
    ``expand`` maps every full weight to its stored index (``w_full = w_stored[expand]``).
    A composite-learning controller is left as it is: its filter states follow the full weights
    (:func:`adaptarm.compiled.law.composite_terms`).
    """
    blk, gain, ipar = ctl.blk, ctl.gain, ctl.ipar
    g, w0 = gain[0], np.asarray(w0, dtype=float)
    if ipar[spec.IP_COMPOSITE]:
        return ctl, w0.copy(), np.arange(g.size)
    new_blk, new_g, new_m, new_w, expand = [], [], [], [], np.empty(g.size, dtype=np.int64)
    pos = 0
    for row in blk:
        lo, base, stride, ng, bias = (int(v) for v in row[:5])
        seg = slice(lo, lo + ng)
        same = ng > 1 and stride == 0 and np.all(g[seg] == g[lo]) and np.all(w0[seg] == w0[lo])
        if same:
            new_blk.append((pos, base, 0, 1, bias, *row[5:8], ng))
            new_g.append(g[lo])
            new_m.append(float(ng))
            new_w.append(w0[lo])
            expand[seg] = pos
            pos += 1
        else:
            new_blk.append((pos, base, stride, ng, bias, *row[5:8], 1))
            new_g.extend(g[seg])
            new_m.extend([1.0] * ng)
            new_w.extend(w0[seg])
            expand[seg] = np.arange(pos, pos + ng)
            pos += ng
        if bias:
            new_g.append(g[lo + ng])
            new_m.append(1.0)
            new_w.append(w0[lo + ng])
            expand[lo + ng] = pos
            pos += 1
    ipar = ipar.copy()
    ipar[spec.IP_NW] = pos
    blk = np.ascontiguousarray(np.array(new_blk, dtype=np.int64).reshape(-1, 9))
    gain = np.ascontiguousarray(np.stack([np.array(new_g), np.array(new_m)]))
    ipar[spec.IP_BLOCK_GAIN] = int(block_gain_uniform(blk, gain[0]))
    ctl = ctl._replace(blk=blk, gain=gain, ipar=ipar)
    return ctl, np.array(new_w), expand


def controller_work(ctl: RBFTaskSpaceController):
    """The work arrays of :func:`adaptarm.compiled.law.controller_eval`, a :class:`~adaptarm.compiled.spec.ControllerWork`."""
    from ..compiled.spec import ControllerWork

    n, m = ctl.n, ctl.m
    U = sum(net.node_table()[0].shape[0] for net in (ctl.D_net, ctl.C_net, ctl.G_net))
    sig = np.zeros((len(spec.SIG), max(m, 2 * n)))
    sig[spec.SIG_ONE, :] = 1.0  # the "v = 1" of the G networks' adaptation (5.8)
    if not ctl.composite:
        sig[spec.SIG_PRED, :] = np.nan  # recorded as the prediction error: NaN without composite learning
    return ControllerWork(sig, np.zeros((m, n)), np.zeros((6, m, m)), np.zeros(2 * U), np.zeros(ctl.init_state().size))
