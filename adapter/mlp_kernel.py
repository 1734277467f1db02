"""Compiled twin of the finetuned steady-state MLP: the estimate and the reference inversion in one call each.

`CompiledMlp` packs an `MlpNumpy` (standardisation folded in) into flat arrays that numba loops
over, so `estimate` is one call instead of some twenty numpy calls, and the reference inversion
(`command_offset`: damped Gauss-Newton for du with v_ss_hat(u + du) = target) runs all its
iterations and all its MLP evaluations in one call. The arithmetic is that of
`adapter.mlp_numpy.MlpNumpy` and `adapter.mlp_finetune.FinetunedSteadyStateEstimator.command_offset_for`
in the same order; matrix-vector products go to BLAS (numba's ``np.dot``) as numpy's ``@`` does, so
the two agree to rounding (`tests/test_adapter_compiled.py` holds them together).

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
def _layer(activation, weights, biases, gains, shifts, row, epsilon):
    """One hidden layer (affine, ReLU, LayerNorm as flagged) on a vector; returns (output, pre-norm, scale)."""
    out, width, weight_at, bias_at, flags = row[OUT], row[IN], row[WEIGHT_AT], row[BIAS_AT], row[FLAGS]
    weight = weights[weight_at:weight_at + out * width].reshape(out, width)
    value = np.dot(weight, activation) + biases[bias_at:bias_at + out]
    if flags & RELU_FLAG:
        value = np.maximum(value, 0.0)
    if not flags & NORM_FLAG:
        return value, value, 1.0
    centred = value - value.mean()
    scale = np.sqrt(np.dot(centred, centred) / out + epsilon)
    normed = centred * (gains[bias_at:bias_at + out] / scale) + shifts[bias_at:bias_at + out]
    return normed, centred, scale


@njit(cache=True)
def _embedding(observation, weights, biases, gains, shifts, layout, epsilon):
    """psi for one observation (MlpNumpy.embedding)."""
    activation = observation
    for index in range(layout.shape[0]):
        activation, _, _ = _layer(activation, weights, biases, gains, shifts, layout[index], epsilon)
    return activation


@njit(cache=True)
def _observation(commands, contacts, offset):
    """The MLP input of a (H+1, 3) command history shifted by ``offset`` and a (H+1, 4) contact history."""
    shifted = (commands + offset).ravel()
    return np.concatenate((shifted, contacts.ravel()))


@njit(cache=True)
def estimate(observation, net, head_weight, head_bias, correction, bias_feature, replace):
    """(finetuned v_ss_hat, pretrained v_ss_hat, features phi) of one observation (FinetunedSteadyStateEstimator.estimate)."""
    weights, biases, gains, shifts, layout, epsilon = net
    psi = _embedding(observation, weights, biases, gains, shifts, layout, epsilon)
    pretrained = np.dot(psi, head_weight) + head_bias
    features = np.append(psi, 1.0) if bias_feature else psi
    learned = np.dot(features, correction)
    return (learned if replace else pretrained + learned), pretrained, features


@njit(cache=True)
def _velocity(commands, contacts, offset, net, head_weight, head_bias, correction, bias_feature, replace):
    """The finetuned estimate for the command history shifted by ``offset``."""
    velocity, _, _ = estimate(_observation(commands, contacts, offset), net, head_weight, head_bias, correction,
                              bias_feature, replace)
    return velocity


@njit(cache=True)
def _analytic_jacobian(commands, contacts, offset, net, head_weight, correction, replace):
    """d v_ss_hat / d du (3, 3) at ``offset``: forward-mode through the layers, a constant shift of every command row."""
    weights, biases, gains, shifts, layout, epsilon = net
    activation = _observation(commands, contacts, offset)
    tangent = np.zeros((activation.size, COMMAND_DIM))
    for sample in range(commands.shape[0]):
        for axis in range(COMMAND_DIM):
            tangent[sample * COMMAND_DIM + axis, axis] = 1.0
    for index in range(layout.shape[0]):
        row = layout[index]
        out, width, weight_at, bias_at, flags = row[OUT], row[IN], row[WEIGHT_AT], row[BIAS_AT], row[FLAGS]
        weight = weights[weight_at:weight_at + out * width].reshape(out, width)
        pre = np.dot(weight, activation) + biases[bias_at:bias_at + out]
        tangent = np.dot(weight, tangent)
        if flags & RELU_FLAG:
            for unit in range(out):
                if pre[unit] <= 0.0:
                    tangent[unit, :] = 0.0
        activation, centred, scale = _layer(activation, weights, biases, gains, shifts, row, epsilon)
        if flags & NORM_FLAG:
            for axis in range(COMMAND_DIM):
                moved = tangent[:, axis] - tangent[:, axis].mean()
                along = np.dot(centred, moved) / (out * scale * scale)
                tangent[:, axis] = gains[bias_at:bias_at + out] / scale * (moved - centred * along)
    size = tangent.shape[0]
    output = correction[:size].copy() if replace else head_weight + correction[:size]
    return np.dot(output.T, tangent)


@njit(cache=True)
def command_offset(commands, contacts, target, start, limit, iterations, net, head_weight, head_bias, correction,
                   bias_feature, replace, step, damping, analytic):
    """du in [-limit, limit] with v_ss_hat(commands + du) = target (FinetunedSteadyStateEstimator.command_offset_for)."""
    offset = np.minimum(np.maximum(start, -limit), limit)
    identity = np.eye(COMMAND_DIM)
    for _ in range(iterations):
        current = _velocity(commands, contacts, offset, net, head_weight, head_bias, correction, bias_feature, replace)
        if analytic:
            jacobian = _analytic_jacobian(commands, contacts, offset, net, head_weight, correction, replace)
        else:
            jacobian = np.empty((COMMAND_DIM, COMMAND_DIM))
            for axis in range(COMMAND_DIM):  # (commands + offset) + step, in the numpy path's order
                shifted = _velocity(commands + offset, contacts, step * identity[axis], net, head_weight, head_bias,
                                    correction, bias_feature, replace)
                jacobian[:, axis] = (shifted - current) / step
        normal = np.dot(jacobian.T, jacobian) + damping * identity
        offset = offset + np.linalg.solve(normal, np.dot(jacobian.T, target - current))
        offset = np.minimum(np.maximum(offset, -limit), limit)
    return offset


@njit(cache=True)
def sample_rows(times, now_s, history_steps, rate_hz, tolerance_s):
    """(rows, found) of ``adapter.mlp_windows.sample_rows``: the same binary search (numpy's searchsorted, left)."""
    rows = np.empty(history_steps + 1, dtype=np.int64)
    count = times.size
    for k in range(history_steps + 1):
        wanted = now_s - (history_steps - k) / rate_hz
        target, low, high = wanted - tolerance_s, 0, count
        while low < high:
            middle = (low + high) // 2
            if times[middle] < target:
                low = middle + 1
            else:
                high = middle
        if low >= count or abs(times[low] - wanted) > tolerance_s:
            return rows, False
        rows[k] = low
    return rows, True


class CompiledMlp:
    """An MlpNumpy packed for the kernels: flat weights, biases, LayerNorm gains and shifts, a layout table."""

    def __init__(self, network: MlpNumpy) -> None:
        layers = network.layers
        layout = np.zeros((len(layers), 5), dtype=np.int64)
        weight_at = bias_at = 0
        for index, layer in enumerate(layers):
            out, width = layer.weight.shape
            flags = RELU_FLAG * layer.relu + NORM_FLAG * (layer.norm_gain is not None)
            layout[index] = (out, width, weight_at, bias_at, flags)
            weight_at, bias_at = weight_at + out * width, bias_at + out
        zeros = [np.zeros(len(layer.bias)) for layer in layers]
        self.net = (
            np.ascontiguousarray(np.concatenate([layer.weight.ravel() for layer in layers])),
            np.concatenate([layer.bias for layer in layers]),
            np.concatenate([zero if layer.norm_gain is None else layer.norm_gain for zero, layer in zip(zeros, layers)]),
            np.concatenate([zero if layer.norm_shift is None else layer.norm_shift
                            for zero, layer in zip(zeros, layers)]),
            layout,
            float(network.config.layer_norm_epsilon),
        )
        self.head_weight = np.ascontiguousarray(network.head_weight)
        self.head_bias = np.ascontiguousarray(network.head_bias)
