# A short mixed walk used by the two-process tests: forward, faster, a turn, then slow down.
- {t: 0.0, command: [0.0, 0.3, 0.0]}
- {t: 2.0, command: [0.0, 0.6, 0.0]}
- {t: 5.0, command: [0.3, 0.5, 0.0], flags: [adaptation_enable]}
- {t: 8.0, command: [0.0, 0.3, 0.0]}
