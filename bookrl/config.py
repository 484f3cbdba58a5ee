"""The commands' config outside a Hydra app: conf/, the typed schema and the resolvers it uses, composed once.

Importing this module registers what composition needs (the typed schema, bookrl.config_schema; the `mul`
resolver of conf/train), so a Hydra command gets it too (bookrl.cli imports it).
"""

from __future__ import annotations

from omegaconf import OmegaConf

from bookrl import config_schema  # noqa: F401  (registers the typed schema before any composition)
from bookrl.robot import REPO_ROOT

CONF_DIR = REPO_ROOT / "conf"

OmegaConf.register_new_resolver("mul", lambda a, b: a * b, replace=True)


def compose_config(overrides=()):
    """The config the commands compose from conf/ with these overrides, outside a Hydra app (tests, scripts)."""
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides))
