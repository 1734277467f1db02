"""The disturbance suite: tuning and validation cases (config/suite.yaml), runs, scores and claims (issue 16)."""
