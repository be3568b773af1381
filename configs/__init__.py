"""The project's shipped configuration files (YAML, one folder per kind).

Not code: this file makes ``configs/`` a package so that setuptools installs it,
as ``quadcore.configs`` (the mapping is in pyproject.toml), inside a wheel;
``quadcore.config.shipped_configs_dir`` finds it there with importlib.resources,
and in a source checkout uses this folder directly.
"""
