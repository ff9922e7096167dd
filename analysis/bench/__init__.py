"""Benchmarks: ``simcars bench {analysis,world,env,io,dense}`` (speed and memory, each against a baseline run side by
side) and ``simcars benchmark convoy`` (accuracy of every method on generated convoy scenes), docs/benchmarks.md."""
