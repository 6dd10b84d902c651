"""The config-group list of the command-line help (``agile-catch --help``, ``python -m harness.tune
--help``): Hydra's ``$APP_CONFIG_GROUPS`` lists every non-Hydra group, including the private
``_schema/...`` groups the plugins register their schemas in. The apps' help templates
(``conf/hydra/help/*.yaml``) use ``${public_config_groups:}`` instead, resolved here from the same
Hydra config loader, without the groups whose name (or a parent's) starts with ``_``.

OmegaConf resolves that interpolation whenever Hydra merges the help node, i.e. on every
start-up, and listing the groups costs ~1.3 CPU-s per compose (two per run: 2.6 of a 6.6 CPU-s
``controller=hold trials=1`` start). So the list is built only when the command line asks for
the help (``--help`` / ``-h``); otherwise the resolver returns an empty string that nobody reads."""

from __future__ import annotations

import sys
from collections.abc import Sequence

from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

RESOLVER = "public_config_groups"
HELP_FLAGS = frozenset({"--help", "-h"})  # Hydra's flags that print the app's help template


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


def help_requested(argv: Sequence[str]) -> bool:
    """Whether the command line ``argv`` (without the program name) prints the app's help."""
    return not HELP_FLAGS.isdisjoint(argv)


def register_help_resolver(argv: Sequence[str] | None = None) -> None:
    """Make ``${public_config_groups:}`` available to the help templates: the group list when
    ``argv`` (default: ``sys.argv[1:]``) asks for the help, else ``""`` (see the module's note)."""
    wanted = help_requested(sys.argv[1:] if argv is None else argv)
    OmegaConf.register_new_resolver(RESOLVER, public_config_groups if wanted else str, replace=True)
