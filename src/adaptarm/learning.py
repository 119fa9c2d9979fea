r"""What the networks learned: the learned model's error, a held-out check, warm starts and a payload estimate.

The paper's controller learns D̂_x(q), Ĉ_x(q, q̇), Ĝ_x(q) on line; this module reads what it learned.

* :func:`model_error_summary` — over a window of a run (default the last 2 s), the relative error of the
  learned model at the states visited, :math:`\sqrt{\overline{\|\hat D_x - D_x\|_F^2}} /
  \sqrt{\overline{\|D_x\|_F^2}}` (and the same for C_x and G_x) from the recorded ``Dx_err``, ``Dx_norm``, …
  (a ratio of rms values: C_x vanishes at rest, so the per-sample ratio is not defined there), and
  ``Cv``, the same ratio for the Coriolis force :math:`\hat C_x\dot x` against :math:`C_x\dot x`. Forces
  identify Ĉ_x only along ẋ: any Ĉ_x with :math:`(\hat C_x - C_x)\dot x = 0` predicts every force
  exactly, so ``C`` (the whole matrix) need not shrink under any law, and ``Cv`` is what learning can reach.
* :func:`held_out_errors` — the final weights' model against the plant's own at states *near* the path
  that the run did not visit (each recorded state moved by a seeded random offset).
* :func:`representation_errors` — the layout's best fit (least squares per element) of the plant's own
  D_x, C_x, G_x at a run's states: what no law can get below on that layout.
* :func:`layout_fingerprint` / :func:`warm_start_weights` — a run's final weights as the next run's
  initial ones, refused in one line when the layout (centres, widths, element shapes), the robot or the
  task differ.
* :func:`payload_estimate` — for a position task, the change of Ĝ_x along gravity after a payload event
  divided by g: a point mass m at the task point adds :math:`-m\,g` to :math:`G_x = J^{-T}G` exactly, so
  :math:`\hat m(t) = u^T(\hat G_x(t) - \hat G_x^-(q(t)))/\|g\|` with :math:`u = -g/\|g\|` and
  :math:`\hat G_x^-` the controller's own estimate before the event, read at the recorded pre-event
  sample whose q is nearest (scipy.spatial.cKDTree) — the controller's knowledge only, no plant model.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np

from .errors import ConfigError, ResultFileError

__all__ = ["MODEL_PARTS", "model_error_summary", "held_out_errors", "representation_errors", "layout_fingerprint", "warm_start_weights",
           "payload_estimate", "learning_metrics"]

#: the learned model's parts the errors are reported for: D̂_x, Ĉ_x, Ĝ_x and the Coriolis force Ĉ_x ẋ
#: (signals ``Dx_err``/``Dx_norm``, …, ``Cxv_err``/``Cxv_norm``)
MODEL_PARTS = ("D", "C", "G", "Cv")
SIGNAL_OF = {"D": "Dx", "C": "Cx", "G": "Gx", "Cv": "Cxv"}

#: robot-table fields a warm start may change (the payload is what a warm start is for)
_FREE_ROBOT_FIELDS = ("payload", "payload_inertia")


def model_error_summary(result, window: float = 2.0) -> dict:
    """``{"D": rel, "C": rel, "G": rel, "Cv": rel}`` over the last ``window`` seconds (module docstring); NaN when
    the run recorded no analysis there (``record_analysis = false``) or the controller has no networks."""
    S = result.signals
    out = {}
    if not result.t.size:
        return {k: math.nan for k in MODEL_PARTS}
    late = result.t >= result.t[-1] - window
    for k in MODEL_PARTS:
        sig = SIGNAL_OF[k]
        err, nrm = S.get(f"{sig}_err"), S.get(f"{sig}_norm")
        if err is None or nrm is None:
            out[k] = math.nan
            continue
        e, n_ = err[late], nrm[late]
        ok = np.isfinite(e) & np.isfinite(n_)
        den = math.sqrt(float(np.mean(n_[ok] ** 2))) if ok.any() else 0.0
        out[k] = math.sqrt(float(np.mean(e[ok] ** 2))) / den if den > 0 else math.nan
    return out


def held_out_errors(controller, plant, result, *, samples: int = 200, spread: float = 0.05, seed: int = 0) -> dict:
    """The final weights' D̂_x, Ĉ_x, Ĝ_x against ``plant`` (the arm as it ended, payload included) at
    ``samples`` states near the path that the run did not visit: recorded (q, q̇) of the second half of
    the run, each moved by a seeded uniform offset of ±``spread`` (rad, and rad/s) per joint.
    Returns rms-ratio relative errors as :func:`model_error_summary` does."""
    from .taskspace import task_space_dynamics

    n = plant.n_joints
    w = np.asarray(result.final_state)[2 * n: 2 * n + controller.n_weights]
    half = np.flatnonzero(result.t >= result.t[-1] / 2)
    rng = np.random.default_rng(seed)
    pick = rng.choice(half, size=min(samples, half.size), replace=False)
    sq = {k: [0.0, 0.0] for k in MODEL_PARTS}
    state = np.concatenate([w, np.zeros(controller.init_state().size - w.size)])
    for i in pick:
        q = result.q[i] + rng.uniform(-spread, spread, n)
        qd = result.qd[i] + rng.uniform(-spread, spread, n)
        ts = task_space_dynamics(plant, q, qd, on_singular="nan")
        if ts.singular:
            continue
        x = controller.kinematics.forward_kinematics(q)
        out = controller.evaluate(0.0, q, qd, (x, np.zeros_like(x), np.zeros_like(x)), state)
        xdot = controller.kinematics.jacobian(q) @ qd
        for k, hat, true in (("D", out.Dx_hat, 0.5 * (ts.Dx + ts.Dx.T)), ("C", out.Cx_hat, ts.Cx), ("G", out.Gx_hat, ts.Gx),
                             ("Cv", out.Cx_hat @ xdot, ts.Cx @ xdot)):
            sq[k][0] += float(np.sum((hat - true) ** 2))
            sq[k][1] += float(np.sum(true**2))
    return {k: (math.sqrt(a / b) if b > 0 else math.nan) for k, (a, b) in sq.items()}


def representation_errors(controller, plants, result, *, every: int = 10) -> dict:
    """How well the controller's layout *can* represent the arm along a run, whatever a law learns: per payload
    epoch of the run (the arm a fixed set of weights would have to represent) and per element (k, j) of D̂_x,
    Ĉ_x and row k of Ĝ_x, the least-squares weights of its basis against the plant's own D_x, C_x, G_x at every
    ``every``-th recorded state of the epoch (``plants`` a callable ``payload → plant``); returns the fits'
    rms-ratio error over all epochs as :func:`model_error_summary` reports it (``{"D", "C", "G"}``). A learned
    model's error far above this is the law's or the path's, not the layout's."""
    from .taskspace import task_space_dynamics

    idx = np.arange(0, result.t.size, max(1, int(every)))
    sq = {k: [0.0, 0.0] for k in "DCG"}
    nets = (("D", controller.D_net), ("C", controller.C_net), ("G", controller.G_net))
    for payload in np.unique(result.payload[idx]):
        rows = {"D": [], "C": [], "G": []}
        basis = {"D": [], "C": [], "G": []}
        plant = plants(float(payload))
        for i in idx[result.payload[idx] == payload]:
            q, qd = result.q[i], result.qd[i]
            ts = task_space_dynamics(plant, q, qd, on_singular="nan")
            if ts.singular:
                continue
            rows["D"].append(0.5 * (ts.Dx + ts.Dx.T))
            rows["C"].append(ts.Cx)
            rows["G"].append(ts.Gx[:, None])
            basis["D"].append(controller.D_net.evaluate(q))
            basis["C"].append(controller.C_net.evaluate(np.concatenate([q, qd])))
            basis["G"].append(controller.G_net.evaluate(q))
        for name, net in nets:
            if not rows[name]:
                continue
            Y, A = np.array(rows[name]), np.array(basis[name])
            lay = net.layout
            for k in range(Y.shape[1]):
                for j in range(Y.shape[2]):
                    cols = np.flatnonzero((lay.row_of == k) & (lay.col_of == j))
                    y = Y[:, k, j]
                    if cols.size:
                        sol, *_ = np.linalg.lstsq(A[:, cols], y, rcond=None)
                        y = A[:, cols] @ sol - y
                    sq[name][0] += float(y @ y)
            sq[name][1] += float(np.sum(Y**2))
    return {k: (math.sqrt(a / b) if b > 0 else math.nan) for k, (a, b) in sq.items()}


# ---------------------------------------------------------------- warm starts


def layout_fingerprint(controller) -> dict:
    """``{"D"|"C"|"G": {shape, input_dim, nodes, digest}}`` of an RBF controller's networks: the digest is a
    SHA-256 of every element basis' centres, widths and bias node, so equal digests mean equal networks."""
    out = {}
    for name, net in (("D", controller.D_net), ("C", controller.C_net), ("G", controller.G_net)):
        h = hashlib.sha256()
        for row in net.bases:
            for b in row:
                h.update(np.ascontiguousarray(b.centres, dtype=float).tobytes())
                h.update(np.ascontiguousarray(b.inv_sigma2, dtype=float).tobytes())
                h.update(b"bias" if b.bias else b"none")
        out[name] = {"shape": list(net.shape), "input_dim": int(net.input_dim), "nodes": net.layout.sizes.ravel().tolist(),
                     "digest": h.hexdigest()}
    return out


def _robot_identity(robot: dict) -> dict:
    return {k: v for k, v in robot.items() if k not in _FREE_ROBOT_FIELDS}


def warm_start_weights(path, controller, robot: dict, field: str = "controller.networks.initial") -> np.ndarray:
    """The final weights of the result file ``path`` for ``controller`` (a warm start), after checking that
    the file is an adaptarm result of an RBF controller with the same network layout (:func:`layout_fingerprint`)
    on the same robot and task (the ``robot`` table, payload aside). Every refusal is one
    :class:`~adaptarm.errors.ConfigError` on ``field`` naming what differs."""
    from .results import load_result

    try:
        res = load_result(path)
    except ResultFileError as exc:
        raise ConfigError(field, str(exc)) from None
    stored = res.info.get("networks")
    if not isinstance(stored, dict) or "layout" not in stored:
        raise ConfigError(field, f"{path} holds no learned networks (a run of the paper's controller writes them)")
    theirs = (res.config or {}).get("robot", {})
    mine = _robot_identity(robot)
    diff = sorted(k for k in set(mine) | set(_robot_identity(theirs)) if mine.get(k) != theirs.get(k))
    if diff:
        k = diff[0]
        raise ConfigError(field, f"{path} was learned on another robot or task: robot.{k} = {theirs.get(k)!r} there,"
                                 f" {mine.get(k)!r} here")
    here = layout_fingerprint(controller)
    for name in "DCG":
        a, b = stored["layout"].get(name, {}), here[name]
        for key, what in (("shape", "element shape"), ("input_dim", "input dimension"), ("nodes", "node counts"),
                          ("digest", "centres or widths")):
            if a.get(key) != b[key]:
                detail = f": {a.get(key)} there, {b[key]} here" if key != "digest" else ""
                raise ConfigError(field, f"{path} has another layout of the {name} networks ({what} differ{detail})")
    nw = int(stored.get("n_weights", -1))
    n = controller.n
    fs = np.asarray(res.final_state, dtype=float)
    if nw != controller.n_weights or fs.size < 2 * n + nw:
        raise ConfigError(field, f"{path}: its final state holds {max(fs.size - 2 * n, 0)} weights, this layout has"
                                 f" {controller.n_weights}")
    w = fs[2 * n: 2 * n + nw]
    if not np.all(np.isfinite(w)):
        raise ConfigError(field, f"{path}: its final weights are not finite (the run it records diverged)")
    return w.copy()


# ---------------------------------------------------------------- payload


def payload_estimate(result, gravity, *, position_dims: int | None = None, match_window: float = 2.0,
                     max_distance: float = 0.05, band: float = 0.1, hold: float = 0.5) -> list[dict]:
    """One estimate per payload event of the run (module docstring): ``{"t", "true", "estimate",
    "settle_s", "error"}`` — ``true`` the change of the plant's payload (kg), ``estimate`` the median of
    :math:`\\hat m(t)` over the run's last second, ``settle_s`` the time after the event from which
    :math:`\\hat m` stays within ±``band`` of the true change to the end of the segment, for at least
    ``hold`` seconds (NaN if it never does).

    ``gravity`` is the gravity vector in task coordinates (its first ``position_dims`` rows); pre-event
    samples of the last ``match_window`` s are matched by nearest q within ``max_distance`` (rad), later
    samples with no near match are NaN."""
    from scipy.spatial import cKDTree

    S, t = result.signals, result.t
    pay, gh = S.get("payload"), S.get("Gx_hat")
    if pay is None or gh is None or not np.any(np.isfinite(gh)):
        return []
    g = np.asarray(gravity, dtype=float)
    k = int(position_dims if position_dims is not None else min(g.size, gh.shape[1]))
    g = g[:k]
    gn = float(np.linalg.norm(g))
    if gn == 0:
        return []
    u = -g / gn
    jumps = np.flatnonzero(np.abs(np.diff(pay)) > 0) + 1
    out = []
    for j_i, j in enumerate(jumps):
        end = jumps[j_i + 1] if j_i + 1 < len(jumps) else t.size
        te = t[j]
        before = np.flatnonzero((t >= te - match_window) & (t < te))
        if before.size < 2:
            continue
        tree = cKDTree(result.q[before])
        after = np.arange(j, end)
        dist, idx = tree.query(result.q[after])
        m_hat = (gh[after, :k] - gh[before[idx], :k]) @ u / gn
        m_hat[dist > max_distance] = np.nan
        true = float(pay[j] - pay[j - 1])
        tail = m_hat[t[after] >= t[end - 1] - 1.0]
        est = float(np.nanmedian(tail)) if np.any(np.isfinite(tail)) else math.nan
        bad = ~(np.abs(m_hat - true) <= band * abs(true))
        settle = math.nan
        if not bad[-1]:
            last_bad = np.flatnonzero(bad)
            settle = float(t[after[last_bad[-1] + 1]] - te) if last_bad.size else 0.0
            if t[end - 1] - (te + settle) < hold:
                settle = math.nan  # inside the band only at the very end: not settled
        out.append({"t": float(te), "true": true, "estimate": est, "settle_s": settle,
                    "error": (est - true) / true if true else math.nan})
    return out


def learning_metrics(result, gravity=None) -> dict:
    """What a run learned, for ``metrics.json`` and the summary line: the learned-model errors of the last
    2 s (:func:`model_error_summary`) and, with ``gravity``, the payload estimates (:func:`payload_estimate`)."""
    out = {"model_error_last_2s": model_error_summary(result)}
    if gravity is not None:
        out["payload_estimate"] = payload_estimate(result, gravity,
                                                   position_dims=result.info.get("position_dims"))
    return out
