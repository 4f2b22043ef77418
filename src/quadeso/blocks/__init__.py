"""The blocks of the closed loop, one module per concern.

Every block module declares, in the same shape:

* ``PARAMS_DTYPE``: the numpy record of its packed parameters, made by a ``pack`` function
  from the block's frozen, validated parameter dataclass;
* ``STATE``: the names and units of its own continuous state (an empty tuple when it has none);
* compiled functions with explicit inputs and outputs (see each module).

A block knows nothing of any other block's layout, of the scenario format or of the loop it
sits in: its checks see a :class:`quadeso.blocks.context.Context`, never the scenario.
:mod:`quadeso.blocks.registry` names every block by kind; :mod:`quadeso.compose` picks a
scenario's blocks from it and :mod:`quadeso.kernel` composes them into one compiled loop.
Disturbance sources and sensor errors come in lists (:mod:`quadeso.blocks.slots`).

=============  =============================================================================
block          interface (compiled functions)
=============  =============================================================================
plant          ``attitude(x, att)``, ``derivative(t, x, att, u, force, torque, p, dx)``,
               ``outputs(x, y)``, ``divergence(x)``, ``tilt(att)`` [rad], ``weight(t, p)``
               [N] (the hover thrust)
actuation      ``limited(cmd, p, work, u_lim)``, ``output(xa, cmd, p, work, u)``,
               ``derivative(xa, cmd, p, work, dxa)`` (``limited`` is called first for each
               command, so it may leave what the other two need in ``work``)
sensing        ``measure(t, x, att, force, force_dot, p_plant, p, w, xm, att_m, oracle,
               fresh)``
disturbance    ``begin_step(t, p, work)``, ``evaluate(t, x, p, work, force, torque, v_dist,
               force_dot, wind)``
reference      ``begin_step(t, p, work)``, ``evaluate(t, p, work, ref)``
estimation     ``start(xe, y, chain, p)``, ``output(xe, chain, p, w_hat, d_hat, has)``,
               ``derivative(t, xe, y, chain, v, fresh, p, dxe)``, ``advance(t, xe, y, chain,
               v, fresh, p, work)``; ``NEEDS_CHAIN`` says whether it reads ``chain``
control        ``chain(t, xc, xm, att_m, oracle, p, work, chain)`` (the linearized system's
               state, called only for an estimator that reads it), ``output(t, xc, xm, att_m,
               oracle, w_hat, d_hat, has, ref, v_dist, p, work, cmd, v, aux)``,
               ``applied(xc, cmd, u_lim, v, p, work, v_app)``, ``derivative(xc, p, work,
               dxc)``, ``advance(xc, p, work, h)``
metrics        ``derivative(t, y, ref, v, thrust, weight, dq)``
=============  =============================================================================
"""
