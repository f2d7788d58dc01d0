"""Benchmarks: the figures a robotics engineer asks for, each a script that prints a table.

Run one with ``./rosenv python -m bench.<name>`` from the repository root, or all of them with
``bench/run_all``; each writes ``bench/results/<name>.json`` stamped with the machine, date and commit.
docs/benchmarks.md says what each figure means and how it is measured.
"""
