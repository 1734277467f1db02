"""Compiled twin of the finetuned steady-state MLP: the estimate and the reference inversion in one call each.

`CompiledMlp` packs an `MlpNumpy` (standardisation folded in) into tuples of per-layer arrays that
numba loops over, so `estimate` is one call instead of some twenty numpy calls, and the reference
inversion (`command_offset`: damped Gauss-Newton for du with v_ss_hat(u + du) = target) runs all its
iterations and all its MLP evaluations in one call. The inversion computes the first layer (77 inputs,
the only wide one) once a call: a constant shift du of every command row moves its output by
``S du``, S the sums of its command columns, so each further evaluation starts from ``W x + b + S du``
(the numpy path recomputes ``W (x + du) + b``: the same number to rounding). Otherwise the arithmetic
is that of `adapter.mlp_numpy.MlpNumpy` and
`adapter.mlp_finetune.FinetunedSteadyStateEstimator.command_offset_for` in the same order; products go
to BLAS (numba's ``np.dot``) as numpy's ``@`` does, so the two agree to rounding
(`tests/test_adapter_compiled.py` holds them together).

The Jacobian of the inversion is the finite difference of the numpy path by default (the same
numbers). ``analytic=True`` takes the exact derivative by forward-mode differentiation through
the layers instead (ReLU's derivative taken as 0 at 0); it differs from the finite difference by
the curvature of LayerNorm over one step and wherever the step crosses a ReLU kink, so it is an
option (``FrameworkConfig.reference_jacobian``), not the default.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from adapter.mlp_numpy import COMMAND_DIM, MlpNumpy

RELU_FLAG, NORM_FLAG = 1, 2  # bits of a layer's flags
# Columns of the layout table: output size, input size, weight offset, bias offset, flags
OUT, IN, WEIGHT_AT, BIAS_AT, FLAGS = range(5)


@njit(cache=True)
def _affine(weights, biases, row, activation):
    """``W a + b`` of the layer in ``row`` of the layout (row-major weights in the flat array), by BLAS."""
    out, width, weight_at, bias_at = row[OUT], row[IN], row[WEIGHT_AT], row[BIAS_AT]
    matrix = weights[weight_at:weight_at + out * width].reshape(out, width)
    return np.dot(matrix, activation) + biases[bias_at:bias_at + out]


@njit(cache=True)
def _finish_layer(value, gains, shifts, row, epsilon):
    """ReLU and LayerNorm (as flagged) on a layer's affine output; returns (output, centred, scale) for the Jacobian."""
    flags, bias_at, out = row[FLAGS], row[BIAS_AT], row[OUT]
    if flags & RELU_FLAG:
        value = np.maximum(value, 0.0)
    if not flags & NORM_FLAG:
        return value, value, 1.0
    centred = value - value.mean()
    scale = np.sqrt(np.dot(centred, centred) / out + epsilon)
    return centred * (gains[bias_at:bias_at + out] / scale) + shifts[bias_at:bias_at + out], centred, scale


@njit(cache=True)
def _from_first(first, weights, biases, gains, shifts, layout, epsilon):
    """psi from the first layer's affine output (MlpNumpy.embedding after ``W x + b``)."""
    activation, _, _ = _finish_layer(first, gains, shifts, layout[0], epsilon)
    for index in range(1, layout.shape[0]):
        value = _affine(weights, biases, layout[index], activation)
        activation, _, _ = _finish_layer(value, gains, shifts, layout[index], epsilon)
    return activation


@njit(cache=True)
def _affine_columns(weights, biases, row, columns):
    """``W X + b`` for the layer in ``row`` on k columns side by side (X: (width, k)).

    Each output is summed over the inputs in order from zero, then the bias added (the order of the
    first loops, kept to the bit: tests/test_adapter_compiled.py). Four columns at a time run as four
    independent sums held in registers, which is what makes it fast; any rest goes one by one.
    """
    out, width, weight_at, bias_at = row[OUT], row[IN], row[WEIGHT_AT], row[BIAS_AT]
    count = columns.shape[1]
    value = np.empty((out, count))
    for unit in range(out):
        start, bias = weight_at + unit * width, biases[bias_at + unit]
        c = 0
        while c + 4 <= count:
            total0 = total1 = total2 = total3 = 0.0
            for j in range(width):
                weight = weights[start + j]
                total0 += weight * columns[j, c]
                total1 += weight * columns[j, c + 1]
                total2 += weight * columns[j, c + 2]
                total3 += weight * columns[j, c + 3]
            value[unit, c], value[unit, c + 1] = total0 + bias, total1 + bias
            value[unit, c + 2], value[unit, c + 3] = total2 + bias, total3 + bias
            c += 4
        for rest in range(c, count):
            total = 0.0
            for j in range(width):
                total += weights[start + j] * columns[j, rest]
            value[unit, rest] = total + bias
    return value


@njit(cache=True)
def _velocities(first, weights, biases, gains, shifts, layout, epsilon, head_weight, head_bias, correction,
                bias_feature, replace):
    """Finetuned v_ss_hat (k, 3) of k first-layer outputs side by side (first: (n, k))."""
    activation = first
    for index in range(layout.shape[0]):
        row = layout[index]
        out, bias_at, flags = row[OUT], row[BIAS_AT], row[FLAGS]
        if index > 0:
            activation = _affine_columns(weights, biases, row, activation)
        if flags & RELU_FLAG:
            activation = np.maximum(activation, 0.0)
        if flags & NORM_FLAG:
            for c in range(activation.shape[1]):
                centred = activation[:, c] - activation[:, c].mean()
                scale = np.sqrt(np.dot(centred, centred) / out + epsilon)
                for unit in range(out):
                    activation[unit, c] = centred[unit] * (gains[bias_at + unit] / scale) + shifts[bias_at + unit]
    count, size = activation.shape[1], activation.shape[0]
    velocities = np.zeros((count, COMMAND_DIM))
    for c in range(count):
        for axis in range(COMMAND_DIM):
            learned = correction[size, axis] if bias_feature else 0.0
            pretrained = 0.0
            for unit in range(size):
                learned += activation[unit, c] * correction[unit, axis]
                pretrained += activation[unit, c] * head_weight[unit, axis]
            velocities[c, axis] = learned if replace else pretrained + head_bias[axis] + learned
    return velocities


@njit(cache=True)
def _head(psi, head_weight, head_bias, correction, bias_feature, replace):
    """(finetuned, pretrained, features) from psi."""
    pretrained = np.dot(psi, head_weight) + head_bias
    features = np.append(psi, 1.0) if bias_feature else psi
    learned = np.dot(features, correction)
    return (learned if replace else pretrained + learned), pretrained, features


@njit(cache=True)
def estimate(observation, weights, biases, gains, shifts, layout, epsilon, head_weight, head_bias, correction,
             bias_feature, replace):
    """(finetuned v_ss_hat, pretrained v_ss_hat, features phi) of one observation (FinetunedSteadyStateEstimator.estimate)."""
    first = _affine(weights, biases, layout[0], observation)
    psi = _from_first(first, weights, biases, gains, shifts, layout, epsilon)
    return _head(psi, head_weight, head_bias, correction, bias_feature, replace)


@njit(cache=True)
def _analytic_jacobian(first, shift_map, weights, biases, gains, shifts, layout, epsilon, head_weight, correction,
                       replace):
    """d v_ss_hat / d du (3, 3) at the first-layer output ``first``: forward mode, d first / d du = ``shift_map``."""
    value, tangent = first, shift_map.copy()
    for index in range(layout.shape[0]):
        row = layout[index]
        if index > 0:
            moved = np.empty((row[OUT], COMMAND_DIM))
            for axis in range(COMMAND_DIM):
                moved[:, axis] = _affine(weights, np.zeros(biases.size), row, np.ascontiguousarray(tangent[:, axis]))
            tangent = moved
        if row[FLAGS] & RELU_FLAG:
            for unit in range(value.size):
                if value[unit] <= 0.0:
                    tangent[unit, :] = 0.0
        activation, centred, scale = _finish_layer(value, gains, shifts, row, epsilon)
        if row[FLAGS] & NORM_FLAG:
            gain = gains[row[BIAS_AT]:row[BIAS_AT] + row[OUT]]
            for axis in range(COMMAND_DIM):
                moved_axis = tangent[:, axis] - tangent[:, axis].mean()
                along = np.dot(centred, moved_axis) / (row[OUT] * scale * scale)
                tangent[:, axis] = gain / scale * (moved_axis - centred * along)
        if index + 1 < layout.shape[0]:
            value = _affine(weights, biases, layout[index + 1], activation)
    size = tangent.shape[0]
    output = correction[:size].copy() if replace else head_weight + correction[:size]
    return np.dot(output.T, tangent)


@njit(cache=True)
def command_offset(observation, shift_map, target, start, limit, iterations, weights, biases, gains, shifts, layout,
                   epsilon, head_weight, head_bias, correction, bias_feature, replace, step, damping, analytic):
    """du in [-limit, limit] with v_ss_hat(u + du) = target (FinetunedSteadyStateEstimator.command_offset_for).

    ``observation`` is the MLP input of the unshifted histories and ``shift_map`` the first layer's response
    to a constant shift of every command row, so the first layer, the only wide one, runs once a call;
    the point and its three finite-difference neighbours go through the other layers side by side.
    """
    first = _affine(weights, biases, layout[0], observation)
    offset = np.minimum(np.maximum(start, -limit), limit)
    identity = np.eye(COMMAND_DIM)
    points = np.empty((first.size, COMMAND_DIM + 1))  # the offset, then one step along each command axis
    for _ in range(iterations):
        here = first + np.dot(shift_map, offset)
        if analytic:
            psi = _from_first(here, weights, biases, gains, shifts, layout, epsilon)
            current, _, _ = _head(psi, head_weight, head_bias, correction, bias_feature, replace)
            jacobian = _analytic_jacobian(here, shift_map, weights, biases, gains, shifts, layout, epsilon,
                                          head_weight, correction, replace)
        else:
            points[:, 0] = here
            for axis in range(COMMAND_DIM):
                points[:, axis + 1] = first + np.dot(shift_map, offset + step * identity[axis])
            velocities = _velocities(points, weights, biases, gains, shifts, layout, epsilon, head_weight,
                                     head_bias, correction, bias_feature, replace)
            current = velocities[0].copy()
            jacobian = np.empty((COMMAND_DIM, COMMAND_DIM))
            for axis in range(COMMAND_DIM):
                jacobian[:, axis] = (velocities[axis + 1] - current) / step
        normal = np.dot(jacobian.T, jacobian) + damping * identity
        offset = offset + np.linalg.solve(normal, np.dot(jacobian.T, target - current))
        offset = np.minimum(np.maximum(offset, -limit), limit)
    return offset


@njit(cache=True)
def sample_rows(times, now_s, history_steps, rate_hz, tolerance_s):
    """(rows, found) of ``adapter.mlp_windows.sample_rows``: the same search (numpy's searchsorted, left, then
    the nearer of that row and the one before it, the earlier on a tie)."""
    rows = np.empty(history_steps + 1, dtype=np.int64)
    count = times.size
    if count == 0:
        return rows, False
    for k in range(history_steps + 1):
        wanted = now_s - (history_steps - k) / rate_hz
        low, high = 0, count
        while low < high:
            middle = (low + high) // 2
            if times[middle] < wanted:
                low = middle + 1
            else:
                high = middle
        after = min(low, count - 1)
        before = max(after - 1, 0)
        row = before if abs(times[before] - wanted) <= abs(times[after] - wanted) else after
        if abs(times[row] - wanted) > tolerance_s:
            return rows, False
        rows[k] = row
    return rows, True


class CompiledMlp:
    """An MlpNumpy for the kernels: flat weights, biases, LayerNorm gains and shifts, a layout table, the shift map.

    ``net`` is the kernels' network arguments in order (flat arrays, not a tuple: numba types a tuple
    argument element by element at every call, some microseconds).
    """

    def __init__(self, network: MlpNumpy) -> None:
        layers = network.layers
        layout = np.zeros((len(layers), 5), dtype=np.int64)
        weight_at = bias_at = 0
        for index, layer in enumerate(layers):
            out, width = layer.weight.shape
            layout[index] = (out, width, weight_at, bias_at,
                             RELU_FLAG * layer.relu + NORM_FLAG * (layer.norm_gain is not None))
            weight_at, bias_at = weight_at + out * width, bias_at + out
        zeros = [np.zeros(len(layer.bias)) for layer in layers]
        self.net = (
            np.concatenate([layer.weight.ravel() for layer in layers]),
            np.concatenate([layer.bias for layer in layers]),
            np.concatenate([zero if layer.norm_gain is None else layer.norm_gain for zero, layer in zip(zeros, layers)]),
            np.concatenate([zero if layer.norm_shift is None else layer.norm_shift
                            for zero, layer in zip(zeros, layers)]),
            layout,
            float(network.config.layer_norm_epsilon),
        )
        first = layers[0].weight  # columns: (H+1) command rows of 3, then the contact rows
        commands = (network.config.history_steps + 1) * COMMAND_DIM
        self.shift_map = np.ascontiguousarray(first[:, :commands].reshape(len(first), -1, COMMAND_DIM).sum(axis=1))
        self.head_weight = np.ascontiguousarray(network.head_weight)
        self.head_bias = np.ascontiguousarray(network.head_bias)
