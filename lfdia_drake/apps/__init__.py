"""End-to-end jobs that the CLI runs (top layer: may use everything)."""
