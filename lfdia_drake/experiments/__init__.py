"""Reproductions of the thesis' experiments; each module has ``run(out_dir)``."""
