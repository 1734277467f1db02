description: 20 % of the messages lost in both directions, on every channel.
seed: 0
robot_to_adapter:
  default: {drop_probability: 0.2}
adapter_to_robot:
  default: {drop_probability: 0.2}
