"""Benchmarks (``meshtool bench NAME``, ``scripts/bench_NAME.py``): each module has ``main(argv)``.

Benchmarks print figures and write JSON; tests only smoke-test their accuracy figures, never
their timings.
"""
