"""Hydra configuration of the apps (``agile-catch``, ``agile-catch-train``): YAML only.

A regular package so that it installs beside ``harness/`` and Hydra's ``config_path="../conf"``
resolves to this one directory whether the apps run from a checkout (``python -m harness``:
a file path) or as console scripts of a non-editable install (``pkg://conf``).
"""
