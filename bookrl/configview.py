"""A resolved config as a plain read-only nested dict with attribute access.

OmegaConf's attribute access costs ~20 us per lookup; the task reads dozens of values per reset row
(scenario sampling, shelf layout), which made OmegaConf most of the main process's reset work.
Written here because OmegaConf has no fast read-only mode; ~20 lines.
"""

from __future__ import annotations

from omegaconf import OmegaConf


class ConfigView(dict):
    """cfg.a.b, cfg["a"]["b"] and cfg.get("a") all work; values are plain Python (lists for sequences)."""

    @classmethod
    def of(cls, cfg) -> "ConfigView":
        if isinstance(cfg, ConfigView):
            return cfg
        data = OmegaConf.to_container(cfg, resolve=True) if OmegaConf.is_config(cfg) else cfg
        return cls._wrap(data)

    @classmethod
    def _wrap(cls, value):
        if isinstance(value, dict):
            return cls({k: cls._wrap(v) for k, v in value.items()})
        if isinstance(value, (list, tuple)):
            return [cls._wrap(v) for v in value]
        return value

    def __getattr__(self, key):
        try:
            return self[key]
        except KeyError:
            raise AttributeError(key) from None

    def __setitem__(self, key, value):
        raise TypeError("ConfigView is read-only")

    def plain(self) -> dict:
        """Nested plain dicts (what the scene workers take)."""

        def unwrap(v):
            if isinstance(v, dict):
                return {k: unwrap(x) for k, x in v.items()}
            if isinstance(v, list):
                return [unwrap(x) for x in v]
            return v

        return unwrap(self)
