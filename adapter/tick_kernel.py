"""The fused tick's compiled calls: the MLP work of a tick in one, the MPC's solve in another.

`mlp_passes` finds and gathers the MLP's history rows, checks the inputs as the policy's safety checker does,
and runs the tick's MLP passes: the estimate for the operator's command, the inversion for du_ss
and the estimate at u + du_ss (``reference: nominal`` once the MLP has learnt), and the estimate for
the executed command that the finetuning update pairs with v. Each pass is the kernel the unfused
tick calls (`adapter.mlp_kernel.estimate`, `command_offset`) on the same numbers in the same order, so
the fused tick is the unfused one to the bit (`tests/test_adapter_fused_tick.py`); only the Python
between the calls (gathers, concatenations, dataclasses, safety-check calls) is gone. `mpc_step` is
`adapter.dmdc_mpc.DmdcMpc.solve` on warm_daqp up to daqp (the input checks, q, l, u, G's factor and
the warm start) and the tape's clipping, likewise from the unfused tick's kernels.

numba's on-disk cache of a kernel here is keyed on this file alone, not on the kernels it calls from
other modules: a change to one of those (as when ``sample_rows`` came to take the nearest state) must come
with a change to this file, or a warm cache keeps running the old callee.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from adapter.mlp_kernel import command_offset, estimate, sample_rows
from adapter.mpc_kernel import condensed_matrices, qp_vectors
from adapter.mpc_warm_kernel import hessian_factor, shifted_sides, warm_solve
from adapter.rls_kernel import APPLIED, rls_update

PASSED, INPUT_NOT_FINITE, ERROR_OUT_OF_RANGE, ROWS_MISSING = 0, 1, 2, 3  # outcomes of `mlp_passes`
NO_UPDATE, OPERATOR, EXECUTED, COMPENSATED = 0, 1, 2, 3  # the MLP update's pairing in `mlp_passes`
INVALID_STATE, CERTIFIED, UNCERTIFIED = 0, 1, 2  # outcomes of `mpc_step`
NOT_RUN = -1  # an update `learn_step` did not run (else rls_kernel's APPLIED or SKIPPED)


@njit(cache=True)
def _observation(command_rows, contact_rows, rows, offset):
    """The MLP input: the command rows at ``rows`` plus ``offset``, then the contact rows (flatten_observation)."""
    steps, commands, contacts = rows.size, command_rows.shape[1], contact_rows.shape[1]
    observation = np.empty(steps * (commands + contacts))
    for k in range(steps):
        for j in range(commands):
            observation[k * commands + j] = command_rows[rows[k], j] + offset[j]
        for j in range(contacts):
            observation[steps * commands + k * contacts + j] = contact_rows[rows[k], j]
    return observation


@njit(cache=True)
def _gathered(command_rows, contact_rows, rows):
    """The MLP input of the rows as they are (no offset added: the values themselves, not value + 0)."""
    steps, commands, contacts = rows.size, command_rows.shape[1], contact_rows.shape[1]
    observation = np.empty(steps * (commands + contacts))
    for k in range(steps):
        for j in range(commands):
            observation[k * commands + j] = command_rows[rows[k], j]
        for j in range(contacts):
            observation[steps * commands + k * contacts + j] = contact_rows[rows[k], j]
    return observation


@njit(cache=True)
def _all_finite(values):
    """Whether every entry is finite."""
    for value in values.ravel():
        if not math.isfinite(value):
            return False
    return True


@njit(cache=True)
def mlp_passes(times, now_s, history_steps, rate_hz, tolerance_s, operator_rows, contact_rows, total_rows, velocity,
               start, limit, iterations, invert, pairing, correction_form, max_error, shift_map, weights, biases, gains,
               shifts, layout, epsilon, head_weight, head_bias, correction, bias_feature, replace, step, damping,
               analytic, update_features, update_target):
    """(outcome, [du_ss, reference v, error] stacked); the finetuning update's phi and target into the last two.

    The rows are the history's at the MLP's sample times ending at ``now_s`` (`adapter.mlp_kernel.sample_rows`).
    The outcome is PASSED; or ROWS_MISSING (a sample time has no state yet); or where the policy's safety
    check must look: INPUT_NOT_FINITE (command, contact phase or velocity), ERROR_OUT_OF_RANGE (|e| beyond
    ``max_error`` or NaN). What an outcome other than PASSED leaves out is not computed. ``pairing``
    (OPERATOR, EXECUTED, COMPENSATED; NO_UPDATE when the MLP does not learn) chooses the update's phi and the
    pretrained estimate its target subtracts from v in correction form (adapter.framework_mlp's regressor_estimate and
    FinetunedSteadyStateEstimator.update_target). Returned arrays are few: numba boxes each at a cost.
    """
    net = (weights, biases, gains, shifts, layout, epsilon, head_weight, head_bias, correction, bias_feature, replace)
    size = start.size
    values = np.empty(3 * size)  # du_ss, the reference, the error
    rows, found = sample_rows(times, now_s, history_steps, rate_hz, tolerance_s)
    if not found:
        return ROWS_MISSING, values
    observation = _gathered(operator_rows, contact_rows, rows)
    if not (_all_finite(observation) and _all_finite(velocity)):
        return INPUT_NOT_FINITE, values
    velocity_hat, pretrained, features = estimate(observation, *net)
    if invert:
        offset = command_offset(observation, shift_map, pretrained, start, limit, iterations, weights, biases, gains,
                                shifts, layout, epsilon, head_weight, head_bias, correction, bias_feature, replace,
                                step, damping, analytic)
        reference, _, _ = estimate(_observation(operator_rows, contact_rows, rows, offset), *net)
    else:
        offset, reference = np.zeros(size), velocity_hat
    outcome = PASSED
    for j in range(size):
        values[j], values[size + j], values[2 * size + j] = offset[j], reference[j], reference[j] - velocity[j]
        if not abs(values[2 * size + j]) <= max_error:
            outcome = ERROR_OUT_OF_RANGE
    if outcome != PASSED or pairing == NO_UPDATE:
        return outcome, values
    phi, base = features, pretrained
    if pairing != OPERATOR:
        _, executed_pretrained, executed_features = estimate(_gathered(total_rows, contact_rows, rows), *net)
        base = executed_pretrained
        if pairing == EXECUTED:
            phi = executed_features
    update_features[:] = phi
    for j in range(size):
        update_target[j] = velocity[j] - base[j] if correction_form else velocity[j]
    return outcome, values


@njit(cache=True)
def mpc_step(linear_map, initial_state, totals, operators, offset, max_offset, stacked_bound, fix_first_step, rate,
             input_dim, hessian, factor, has_factor, constraints, sides, horizon, never_active, max_iterations,
             linear_term, lower, upper, new_sides):
    """The DMDc-MPC's solve from z_0 (`DmdcMpc.solve` with warm_daqp's warm start) and the tape it gives the robot.

    The playing offset is ``totals[-1] - operators[-1] - offset`` (the input du - du_ss), checked and
    clipped to the box as `DmdcMpc.solve` does; q, l, u (written into ``linear_term``, ``lower``, ``upper``)
    and the warm start are `adapter.mpc_kernel.qp_vectors` and `adapter.mpc_warm_kernel.warm_solve` from the
    last ``sides`` shifted one step; G's factor is taken into ``factor`` unless ``has_factor``, and the new
    sides written into ``new_sides``. Returns (outcome, steps, (3, H, m): U, the tape, tape + offset within
    the box); on UNCERTIFIED the caller runs daqp on q, l, u, on INVALID_STATE nothing was solved.
    """
    rows = totals.shape[0]
    playing = np.empty(input_dim)
    for j in range(input_dim):
        playing[j] = totals[rows - 1, j] - operators[rows - 1, j] - offset[j]
    if not (_all_finite(initial_state) and _all_finite(playing)):
        return INVALID_STATE, 0, np.empty((0, horizon, input_dim))
    playing = np.minimum(np.maximum(playing, -max_offset), max_offset)
    q, l, u = qp_vectors(linear_map, initial_state, playing, stacked_bound, fix_first_step, rate, input_dim)
    linear_term[:], lower[:], upper[:] = q, l, u
    if not has_factor:
        factor[:] = hessian_factor(hessian)
    guess = shifted_sides(sides, horizon, input_dim)
    primal, certified, solved_sides, steps = warm_solve(factor, q, constraints, l, u, guess, never_active,
                                                        max_iterations)
    tapes = np.empty((3, horizon, input_dim))
    if not certified:
        return UNCERTIFIED, steps, tapes
    new_sides[:] = solved_sides
    tapes[0] = primal.reshape(horizon, input_dim)
    tapes[1] = np.minimum(np.maximum(tapes[0], -max_offset), max_offset)
    tapes[2] = np.minimum(np.maximum(tapes[1] + offset, -max_offset), max_offset)
    return CERTIFIED, steps, tapes


@njit(cache=True)
def _applied(totals, operators, period_states):
    """Mean executed du over the last adapter period, the newest state left out (FrameworkPolicy._learn's window)."""
    rows, columns = totals.shape
    stop, start = max(rows - 1, 0), max(rows - period_states - 1, 0)
    applied = np.full(columns, np.nan)  # numpy's 0 / 0 for an empty window
    for j in range(columns):
        if stop > start:
            total = totals[start, j] - operators[start, j]
            for row in range(start + 1, stop):
                total += totals[row, j] - operators[row, j]
            applied[j] = total / (stop - start)
    return applied


@njit(cache=True)
def _push(delays, error):
    """DelayEmbedding.push in place: the errors move one age down, ``error`` first; z, newest first."""
    for age in range(delays.shape[0] - 1, 0, -1):
        delays[age] = delays[age - 1]
    delays[0] = error
    return delays.ravel().copy()


@njit(cache=True)
def learn_step(totals, operators, period_states, error, delays, ready, previous_z, previous_offset, dmdc_on,
               dmdc_weights, dmdc_covariance, dmdc_noise, dmdc_process, dmdc_max_trace, dmdc_figures, mlp_on,
               mlp_features, mlp_target, mlp_weights, mlp_covariance, mlp_noise, mlp_process, mlp_max_trace,
               mlp_figures, state_weight_root, stacked_offset_weight, horizon, hessian, linear_map, dmdc_features):
    """The tick's learning (FrameworkPolicy._learn): (z, MLP outcome, DMDc outcome).

    Pushes ``error`` into the embedding ``delays`` in place; with ``mlp_on`` runs the MLP filter's update
    on (``mlp_features``, ``mlp_target``); with ``dmdc_on`` and a previous z (and the embedding ``ready``
    after the push) the DMDc filter's update on (z_{t-1}, mean du applied - du_ss of then) -> z_t, those
    features written into ``dmdc_features``, and after an applied one the MPC's G and F of the new model
    into ``hessian`` and ``linear_map``. Each is the unfused tick's kernel on the same numbers
    (`rls_update`, `condensed_matrices`); outcomes are APPLIED, SKIPPED or NOT_RUN.
    """
    applied = _applied(totals, operators, period_states)
    z = _push(delays, error)
    mlp_outcome = dmdc_outcome = NOT_RUN
    if mlp_on:
        mlp_outcome = rls_update(mlp_weights, mlp_covariance, mlp_features, mlp_target, mlp_noise, mlp_process,
                                 mlp_max_trace, mlp_figures)
    if dmdc_on and ready and previous_z.size:
        state_dim = z.size
        dmdc_features[:state_dim] = previous_z
        dmdc_features[state_dim:] = applied - previous_offset
        dmdc_outcome = rls_update(dmdc_weights, dmdc_covariance, dmdc_features, z, dmdc_noise, dmdc_process,
                                  dmdc_max_trace, dmdc_figures)
        if dmdc_outcome == APPLIED:
            A = np.ascontiguousarray(dmdc_weights[:state_dim].T)
            B = np.ascontiguousarray(dmdc_weights[state_dim:].T)
            new_hessian, new_linear_map = condensed_matrices(A, B, state_weight_root, stacked_offset_weight, horizon)
            hessian[:] = new_hessian
            linear_map[:] = new_linear_map
    return z, mlp_outcome, dmdc_outcome
