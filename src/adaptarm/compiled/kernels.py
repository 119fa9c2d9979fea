"""Every compiled kernel under one name (the modules by concept are where they are written).

:mod:`~adaptarm.compiled.chain_planar` (the planar chain's dynamics), :mod:`~adaptarm.compiled.law`
(the paper's controller), :mod:`~adaptarm.compiled.linalg` (small dense algebra, ``vexp``),
:mod:`~adaptarm.compiled.loop` (reference, sensors, RK4 loop, recorder), their layouts in
:mod:`~adaptarm.compiled.spec` and their decorator in :mod:`~adaptarm.compiled.jit`. Written by hand
because they *are* the project's arithmetic: no library offers the GL product or this closed loop.
These are the compiled twins of the readable numpy code (:mod:`adaptarm.robots.planar`,
:mod:`adaptarm.controllers.ge1997`, :mod:`adaptarm.sim.steppers`); tests pin them together.
"""

from __future__ import annotations

from .chain_planar import chain_angles, chain_coriolis_matrix, chain_dynamics, chain_fk_jac, chain_jdot
from .chain_spatial import (
    spatial_bias,
    spatial_forward,
    spatial_forward_dynamics,
    spatial_jdot,
    spatial_mass_matrix,
    spatial_task,
)
from .jit import kernel
from .law import (
    VEXP_MIN_NODES,
    controller_core,
    controller_eval,
    gaussians,
    gl_fused,
    realtime_step,
    realtime_step_spatial,
    realtime_step_xj,
    saturation_aware,
)
from .linalg import cond2, inverse, matmul, spd_solve, vexp, vexp_array, weighted_square_sum
from .loop import (
    closed_loop_rhs,
    closed_loop_rk4,
    measure,
    record_core,
    record_sample,
    ref_eval,
    saturate,
    sense_and_control,
    spatial_analysis,
    task_space_analysis,
)
from .spec import (
    SIG_CLK,
    SIG_DEL,
    SIG_DF,
    SIG_E,
    SIG_F,
    SIG_ONE,
    SIG_R,
    SIG_RL,
    SIG_TAU,
    SIG_X,
    SIG_XDOT,
    SIG_XRD,
    SIG_XRDD,
    SIG_Z,
    ChainPlant,
    Controller,
    ControllerWork,
    LoopWork,
    Reference,
)

__all__ = [
    "kernel", "Controller", "ControllerWork", "ChainPlant", "Reference", "LoopWork",
    "chain_angles", "chain_fk_jac", "chain_jdot", "chain_dynamics", "chain_coriolis_matrix",
    "gaussians", "gl_fused", "controller_eval", "controller_core", "saturation_aware", "realtime_step",
    "realtime_step_xj", "realtime_step_spatial", "VEXP_MIN_NODES",
    "spatial_forward", "spatial_task", "spatial_jdot", "spatial_mass_matrix", "spatial_bias", "spatial_forward_dynamics",
    "spd_solve", "matmul", "inverse", "cond2", "vexp", "vexp_array", "weighted_square_sum",
    "ref_eval", "measure", "saturate", "sense_and_control", "closed_loop_rhs", "record_sample", "record_core",
    "closed_loop_rk4", "task_space_analysis", "spatial_analysis",
    "SIG_X", "SIG_XDOT", "SIG_E", "SIG_R", "SIG_XRD", "SIG_XRDD", "SIG_F", "SIG_Z", "SIG_TAU", "SIG_ONE", "SIG_RL",
    "SIG_DEL", "SIG_DF", "SIG_CLK",
]
