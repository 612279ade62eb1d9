"""Packaging that ``pyproject.toml`` cannot express (everything else is there).

The built-in scenarios stay in the top-level ``ssp/`` folder of the repository
and ship as the data package ``orchestrator.scenarios`` (package data), so
that ``build``, ``run``, ``compare`` and ``campaign`` find them after a
regular (non-editable) install, from any folder (``orchestrator/ssp.py``,
``SSP_DIR``).
"""
from setuptools import find_namespace_packages, setup

setup(
    packages=find_namespace_packages(include=["fmus*", "orchestrator*"])
    + ["orchestrator.scenarios", "orchestrator.scenarios.dispersions"],
    package_dir={"orchestrator.scenarios": "ssp"},
    package_data={"orchestrator.scenarios": ["*.ssd", "*.ssv", "*.ssm", "*.md"],
                  "orchestrator.scenarios.dispersions": ["*.json", "*.toml"]},
)
