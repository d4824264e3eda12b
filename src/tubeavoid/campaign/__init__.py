"""Monte-Carlo encounter campaigns: generator, runner, statistics, report.

Modules, one job each: :mod:`~tubeavoid.campaign.config` (what shapes a
campaign), :mod:`~tubeavoid.campaign.kinematics` and
:mod:`~tubeavoid.campaign.generator` (encounters, :mod:`~tubeavoid.campaign.encounter`),
:mod:`~tubeavoid.campaign.trial` (one run), :mod:`~tubeavoid.campaign.results`
(``results.csv``), :mod:`~tubeavoid.campaign.folder` (manifest, encounter files,
lock), :mod:`~tubeavoid.campaign.backends` (serial, process pool, Dask),
:mod:`~tubeavoid.campaign.runner` (the driver), :mod:`~tubeavoid.campaign.stats`
and :mod:`~tubeavoid.campaign.report`. The click commands are in
:mod:`tubeavoid.cli_campaign`; this package imports neither click nor tqdm.
Names below are imported on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "CLASSES": "config",
    "Encounter": "encounter",
    "FaultConfig": "config",
    "GeneratorConfig": "config",
    "generate_encounter": "generator",
    "generate_encounters": "generator",
    "straight_flight": "kinematics",
    "REFERENCE": "config",
    "CampaignConfig": "config",
    "CampaignError": "config",
    "read_results": "results",
    "run_campaign": "runner",
    "simulate_trial": "trial",
    "summarize": "stats",
    "wilson_interval": "stats",
    "finalize": "report",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        module = importlib.import_module(f"tubeavoid.campaign.{_EXPORTS[name]}")
        return getattr(module, name)
    raise AttributeError(f"module 'tubeavoid.campaign' has no attribute {name!r}")
