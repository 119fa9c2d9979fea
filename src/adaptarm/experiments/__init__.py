"""Scenario configs, the paper's study, and running scenarios."""

from .config import ScenarioConfig, load_config, parse_config, replace_fields
from .ge1997 import ge1997_config, ge1997_config_dict, reproduce
from .scenario import Scenario, build_scenario, run_scenario

__all__ = [
    "ScenarioConfig", "load_config", "parse_config", "replace_fields", "Scenario", "build_scenario", "run_scenario",
    "ge1997_config", "ge1997_config_dict", "reproduce",
]
