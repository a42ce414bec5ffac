"""One override syntax for every command line: ``--set FIELD=VALUE`` changes a :class:`Scenario`
field, ``--set agent.FIELD=VALUE`` an :class:`AgentConfig` field (``scenario.FIELD`` is accepted
too). ``python -m uavdc`` and ``python -m sweeps.run`` both parse with :func:`parse_overrides`.

Values are JSON, falling back to the bare string, so no shell quoting is needed for strings::

    --set num_antennas=8 --set p_max=0.05 --set agent.hidden=[128,128]
    --set agent.observation=full --set agent.random_warmup=false

Parsing checks names only (unknown names fail with the close matches); the values are checked
by the dataclasses themselves when :func:`apply_overrides` builds the configuration.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import re
from collections.abc import Iterable, Mapping
from typing import Any

from .config import AgentConfig, Scenario

__all__ = ["SECTIONS", "apply_overrides", "coerce_value", "parse_overrides", "parse_value",
           "preset_label", "preset_name", "split_overrides"]

SECTIONS: dict[str, type] = {"scenario": Scenario, "agent": AgentConfig}
"""override prefix -> the dataclass whose fields it names (no prefix: ``scenario``)"""


def _field_types(cls: type) -> dict[str, str]:
    # the module uses postponed annotations, so f.type is the annotation's text: "float", ...
    return {f.name: str(f.type) for f in dataclasses.fields(cls)}


def parse_value(text: str) -> Any:
    """A command-line literal: JSON (``30``, ``0.1``, ``true``, ``[64, 64]``, ``"x"``), else the
    string itself (``full`` -> ``"full"``)."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def coerce_value(cls: type, name: str, value: Any) -> Any:
    """Fit ``value`` to the declared type where nothing is lost (``1`` for a float field is
    ``1.0``, a list for a tuple field a tuple), so equal configurations hash equally; anything
    else is left to the dataclass's validation, which names the field and the value."""
    kind = _field_types(cls)[name]
    if kind == "float" and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if kind.startswith("tuple") and isinstance(value, list):
        return tuple(value)
    return value


def _unknown(option: str, item: str, key: str, section: str | None) -> ValueError:
    scenario, agent = _field_types(Scenario), _field_types(AgentConfig)
    name = key.rpartition(".")[2]
    if section is None and "." not in key and name in agent:
        return ValueError(f"{option} {item}: {name!r} is an agent field; write "
                          f"--set agent.{item.strip()}")
    if section == "agent" and "." not in key and name in scenario:
        return ValueError(f"{option} {item}: {name!r} is a scenario field; write --set {item.strip()}")
    candidates = ([*scenario, *(f"agent.{n}" for n in agent)] if section is None
                  else list(scenario if section == "scenario" else agent))
    close = difflib.get_close_matches(key, candidates, n=3, cutoff=0.6)
    hint = f"did you mean {' or '.join(close)}? " if close else ""
    return ValueError(f"{option} {item}: unknown field {key!r}; {hint}scenario fields: "
                      f"{', '.join(sorted(scenario))}; agent fields (as agent.FIELD): "
                      f"{', '.join(sorted(agent))}")


def parse_overrides(items: Iterable[str], *, option: str = "--set",
                    section: str | None = None) -> dict[str, Any]:
    """``["num_slots=20", "agent.episodes=5"]`` -> ``{"scenario.num_slots": 20, "agent.episodes": 5}``.

    A bare ``FIELD`` is a scenario field, ``agent.FIELD`` an agent field. ``section="agent"``
    reads bare names as agent fields (``benchmarks/bench_runs.py``'s ``--agent-set``). ``option``
    is the flag named in error messages. Raises ``ValueError`` for a malformed item or an
    unknown field (with the closest names)."""
    if section is not None and section not in SECTIONS:
        raise ValueError(f"section={section!r}: valid: {sorted(SECTIONS)}")
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"{option} {item!r}: expected FIELD=VALUE, e.g. --set num_slots=20 "
                             f"or --set agent.episodes=5")
        prefix, dot, name = key.partition(".")
        if not dot:
            prefix, name = section or "scenario", key
        cls = SECTIONS.get(prefix)
        if cls is None or name not in _field_types(cls) or (section and prefix != section):
            raise _unknown(option, item, key, section)
        out[f"{prefix}.{name}"] = coerce_value(cls, name, parse_value(raw.strip()))
    return out


def split_overrides(overrides: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """``{"scenario.f": v, "agent.g": w}`` -> ``({"f": v}, {"g": w})``."""
    parts: dict[str, dict[str, Any]] = {name: {} for name in SECTIONS}
    for key, value in overrides.items():
        prefix, dot, name = key.partition(".")
        if not dot or prefix not in parts:
            raise ValueError(f"override {key!r}: expected scenario.FIELD or agent.FIELD")
        parts[prefix][name] = value
    return parts["scenario"], parts["agent"]


def apply_overrides(scenario: Scenario, agent: AgentConfig,
                    overrides: Mapping[str, Any]) -> tuple[Scenario, AgentConfig]:
    """Validated copies of ``scenario`` and ``agent`` with ``overrides`` applied."""
    scenario_changes, agent_changes = split_overrides(overrides)
    return scenario.replace(**scenario_changes), agent.replace(**agent_changes)


def preset_label(preset: str, overrides: Mapping[str, Any]) -> str:
    """The label runs of ``preset`` with ``overrides`` carry: the preset name, or
    ``name-<8 hex>`` (a hash of the overrides) when ``--set`` changed its configuration, so runs
    of a modified preset are never exported as if they were the named one."""
    if not overrides:
        return preset
    digest = hashlib.sha256(json.dumps(dict(overrides), sort_keys=True).encode()).hexdigest()
    return f"{preset}-{digest[:8]}"


_HASH_SUFFIX = re.compile(r"-[0-9a-f]{8}$")


def preset_name(label: str) -> str:
    """The preset a :func:`preset_label` names: ``paper-<8 hex>`` -> ``paper``, ``paper`` ->
    ``paper``."""
    return _HASH_SUFFIX.sub("", label)
