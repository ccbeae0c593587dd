"""Experiment campaigns: the paper's experiments (section IV) rerun on the built-in SITL.

``sav-offboard experiment NAME --trials N --seed S --jobs J --out DIR`` plans the
campaign's trials (``campaigns``), flies each one with the real daemon against the
simulator in a subprocess (``trial``), turns its flight log and results into metrics
(``analysis``, pure) and writes per-trial JSON, a CSV, a Markdown table and PNG figures
(``report``, ``figures``). The campaigns: ``observer``, ``payload``, ``grasp``,
``robustness``.
"""
