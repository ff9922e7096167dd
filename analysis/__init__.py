"""Causal analysis of recorded traffic and the ``simcars`` command line."""
