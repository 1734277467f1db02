description: States and tapes duplicated and reordered (5 % each), a little jitter; nothing lost.
seed: 0
robot_to_adapter:
  default: {jitter_ms: 0.5}
  channels:
    adapter_state: {duplicate_probability: 0.05, reorder_probability: 0.05, reorder_extra_ms: 5.0}
adapter_to_robot:
  default: {jitter_ms: 0.5}
  channels:
    adapter_tape: {duplicate_probability: 0.05, reorder_probability: 0.05, reorder_extra_ms: 30.0}
