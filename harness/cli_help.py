"""The config-group list of the command-line help (``agile-catch --help``, ``python -m harness.tune
--help``): Hydra's ``$APP_CONFIG_GROUPS`` lists every non-Hydra group, including the private
``_schema/...`` groups the plugins register their schemas in. The apps' help templates
(``conf/hydra/help/*.yaml``) use ``${public_config_groups:}`` instead, resolved here from the same
Hydra config loader, without the groups whose name (or a parent's) starts with ``_``."""

from __future__ import annotations

from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

RESOLVER = "public_config_groups"


def is_public_group(group: str) -> bool:
    """A group a user composes from: not Hydra's own, not private (``_schema/...``)."""
    parts = group.split("/")
    return parts[0] != "hydra" and not any(p.startswith("_") for p in parts)


def public_config_groups() -> str:
    """``group: option, option`` lines (sorted) of the public groups of the running app."""
    hydra = GlobalHydra.instance().hydra
    if hydra is None:
        return ""
    return hydra.format_config_groups(is_public_group).rstrip("\n")


def register_help_resolver() -> None:
    """Make ``${public_config_groups:}`` available to the help templates (idempotent)."""
    if not OmegaConf.has_resolver(RESOLVER):
        OmegaConf.register_new_resolver(RESOLVER, public_config_groups)
