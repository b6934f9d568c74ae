"""Tests of the reproduction side, beside its modules (``python -m pytest benchmarks/reproduction``)."""
