"""The values of ``jaxgrid sweep``: comma-separated sweep axes, environment parameters, the
TOML config file and the environment they name.

Comma-separated values become sweep axes; vector-valued environment parameters (such as
``wind``) take comma-separated components and ``/`` between settings.
"""

from __future__ import annotations

import argparse
import ast
import tomllib
from typing import Any

import numpy as np

import jaxgrid
from jaxgrid import config
from jaxgrid.cli.common import CLIError, did_you_mean
from jaxgrid.envs import REGISTRY
from jaxgrid.validation import suggest

#: Options of ``sweep`` that are not train() settings: (TOML key, flag).
SWEEP_ONLY = {"env": "--env", "env_args": "--env-arg", "out": "--out", "shard": "--shard",
              "summary_only": "--summary-only"}


def cli_settings() -> list[config.Setting]:
    """The settings that are flags of ``jaxgrid sweep``."""
    return [s for s in config.SETTINGS if s.cli != ""]


def number(text: str, kind: type, what: str) -> Any:
    """One item read as ``kind``: an int must be integral (``"1e3"`` is 1000), a bool is one
    of 1/true/yes or 0/false/no (any case)."""
    try:
        if kind is int:
            value = float(text)
            if not value.is_integer():
                raise ValueError
            return int(value)
        if kind is bool:
            low = text.strip().lower()
            if low in ("1", "true", "yes"):
                return True
            if low in ("0", "false", "no"):
                return False
            raise ValueError
        if kind is str:
            return text
        return float(text)
    except ValueError:
        raise CLIError(f"{what}: cannot read {text!r} as {kind.__name__}") from None


def _split(text: str, what: str) -> list[str]:
    parts = [p.strip() for p in str(text).split(",")]
    if any(not p for p in parts):
        raise CLIError(f"{what}: empty item in {text!r}")
    return parts


def values(text: Any, kind: type, what: str) -> Any:
    """``"0,5"`` -> ``[0, 5]`` (a sweep axis), ``"5"`` -> ``5``; TOML values pass through."""
    if not isinstance(text, str):
        return text
    items = [number(p, kind, what) for p in _split(text, what)]
    return items if len(items) > 1 else items[0]


def param_values(env: Any, name: str, text: Any) -> Any:
    """An environment parameter's value(s): scalars as :func:`values`, vectors as
    comma-separated components with ``/`` between settings."""
    if not isinstance(text, str):
        return text
    dtype = env.param_dtype(name)
    kind = bool if dtype == np.bool_ else int if np.issubdtype(dtype, np.integer) else float
    what = f"environment parameter {name}"
    if env.param_shape(name) == ():
        return values(text, kind, what)
    settings = [
        np.asarray([number(p, kind, what) for p in _split(item, what)], dtype)
        for item in text.split("/")
    ]
    return settings if len(settings) > 1 else settings[0]


def _literal(text: str) -> Any:
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def key_value(item: str, what: str) -> tuple[str, str]:
    if "=" not in item:
        raise CLIError(f"{what} must look like NAME=VALUE, got {item!r}")
    key, value = item.split("=", 1)
    return key.strip().replace("-", "_"), value.strip()


def _toml_keys() -> dict[str, str]:
    """TOML key (or alias) -> setting name, for every key a config file may hold."""
    keys = {k: k for k in SWEEP_ONLY}
    for st in cli_settings() + [config.BY_NAME["env_params"]]:
        keys[st.name] = st.name
        keys.update({a: st.name for a in st.aliases})
    keys.update({name: name for name in config.all_hyperparams()})
    return keys


def read_toml(path: str) -> dict[str, Any]:
    """The settings of a TOML config file by name (``-`` in keys read as ``_``)."""
    try:
        with open(path, "rb") as f:
            raw = tomllib.load(f)
    except OSError as err:
        raise CLIError(f"cannot read config file {path!r}: {err.strerror}") from None
    except tomllib.TOMLDecodeError as err:
        raise CLIError(f"config file {path!r} is not valid TOML: {err}") from None
    keys, out = _toml_keys(), {}
    for key, value in raw.items():
        k = key.replace("-", "_")
        if k not in keys:
            raise CLIError(f"{path}: unknown key {key!r}{suggest(k, keys)}")
        out[keys[k]] = value
    return out


def _extra_params(extra: list[str]) -> list[tuple[str, str]]:
    """``--p-success 0.8`` / ``--p-success=0.8`` tokens argparse did not know."""
    pairs = []
    i = 0
    while i < len(extra):
        tok = extra[i]
        if not tok.startswith("--") or len(tok) == 2:
            raise CLIError(f"unexpected argument {tok!r}")
        if "=" in tok:
            name, value = tok[2:].split("=", 1)
            i += 1
        else:
            if i + 1 >= len(extra) or extra[i + 1].startswith("--"):
                raise CLIError(f"option {tok} needs a value")
            name, value = tok[2:], extra[i + 1]
            i += 2
        pairs.append((name.replace("-", "_"), value))
    return pairs


def environment(opts: dict[str, Any], args: argparse.Namespace) -> tuple[Any, str]:
    """The environment ``opts`` and ``--env-arg`` name (default ``simple``), and its name."""
    env_args = dict(opts.pop("env_args", {}) or {})
    for item in args.env_arg:
        k, v = key_value(item, "--env-arg")
        env_args[k] = _literal(v)
    name = opts.pop("env", None) or "simple"
    if name not in REGISTRY:
        raise CLIError(f"unknown environment {name!r}{suggest(str(name), REGISTRY)}; "
                       f"choose one of {', '.join(REGISTRY)}")
    try:
        return jaxgrid.make(name, **env_args), name
    except TypeError as err:
        raise CLIError(f"environment {name!r}: {err}") from None


def env_params(env: Any, name: str, opts: dict[str, Any], args: argparse.Namespace,
               extra: list[str], flags: list[str]) -> dict[str, Any]:
    """The environment parameters of the TOML file, ``--param`` and the unknown ``--NAME``
    tokens; ``flags``: the command's own, for did-you-mean."""
    params = dict(opts.pop("env_params", {}) or {})
    known = env.param_names()
    for key, value in [key_value(item, "--param") for item in args.param] + _extra_params(extra):
        if key not in known:
            listed = ", ".join(known) or "none"
            flag = f"--{key.replace('_', '-')}"
            candidates = flags + [f"--{k.replace('_', '-')}" for k in known]
            raise CLIError(f"unknown option or parameter {flag}{did_you_mean(flag, candidates)}"
                           f" ({name} parameters: {listed})")
        params[key] = value
    for key in list(params):
        if key not in known:
            raise CLIError(f"{name} has no parameter {key!r}{suggest(key, known)}")
        params[key] = param_values(env, key, params[key])
    return params
