description: 40 ms added to every message from the adapter to the robot (tapes arrive late).
seed: 0
adapter_to_robot:
  default: {delay_ms: 40.0}
