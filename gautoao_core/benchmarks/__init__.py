"""Benchmarks behind ``gautoao bench``: each module exposes ``run(json: bool) -> rows``."""
