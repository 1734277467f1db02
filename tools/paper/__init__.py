"""The paper's experiments: the figure registry, each figure, tables, claims, the report and the demo."""
