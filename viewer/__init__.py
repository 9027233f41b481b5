"""Web viewer (viser) for tail-sitter trajectories and trim envelopes: ``python -m viewer RESULT.csv``."""
