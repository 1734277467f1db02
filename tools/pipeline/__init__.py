"""The offline pipeline: closed-loop runs, data collection, datasets, MLP training, DMDc fit, models, workers and Ray."""
