"""Variants: the ablations and baselines as settings overrides of the one runtime.

A variant never forks the loop: it is a set of config keys (validated by runtime/config.py
like a config file) plus, for the oracle, a map handed to NavEpisode(grid=...). The keys
are NavConfig's relay_policy / explore_policy / use_kg / dynamic_replan and
introspection.enabled (see runtime/config.py for what each value means).
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any, Dict, List, Sequence

from runtime.config import ConfigError, Settings, settings_from_dict, to_toml


@dataclass(frozen=True)
class Variant:
    name: str
    doc: str                                  # one line for reports
    overrides: Dict[str, Any] = field(default_factory=dict)   # "section.key" -> value
    oracle_grid: bool = False                 # pre-filled ground-truth occupancy
    paper_row: str = ""                       # the paper's name for it, if it has one

    def apply(self, settings: Settings) -> Settings:
        """A validated copy of settings with this variant's overrides."""
        return apply_overrides(settings, self.overrides, "variant " + self.name)


_FULL = {"nav.relay_policy": "scored", "nav.explore_policy": "semantic", "nav.use_kg": True,
         "nav.dynamic_replan": True, "nav.rotate_step_deg": 90.0, "nav.look_step_deg": 90.0,
         "introspection.enabled": True, "introspection.mode": "rules"}


def _full(**changes: Any) -> Dict[str, Any]:
    d = dict(_FULL)
    d.update({k.replace("__", "."): v for k, v in changes.items()})
    return d


VARIANTS: Dict[str, Variant] = {v.name: v for v in (
    Variant("full", "GRIP-R: scored relays, semantic frontiers, KG, re-planning, rule "
            "introspection", _full(), paper_row="GRIP-F (Full Model)"),
    Variant("no-kg", "without the co-occurrence graph (no relays, no semantic prior)",
            _full(nav__use_kg=False, nav__relay_policy="none"),
            paper_row="w/o Co-occurrence Graph"),
    Variant("no-relay", "without relay chaining (goal or frontier only)",
            _full(nav__relay_policy="none"), paper_row="w/o Symbolic Relay Chaining"),
    Variant("random-relay", "relay anchors drawn at random",
            _full(nav__relay_policy="random"), paper_row="w/ Random Relay Objects"),
    Variant("paper-chain", "the paper's sum-of-w relay chain objective",
            _full(nav__relay_policy="paper-chain")),
    Variant("oracle-grid", "ground-truth occupancy given at start (objects still unknown)",
            _full(), oracle_grid=True, paper_row="Static Grid (Oracle)"),
    Variant("grip-l", "GRIP-L: chain fixed at start, no introspection",
            _full(nav__dynamic_replan=False, introspection__enabled=False)),
    Variant("frontier", "baseline: nearest frontier, no semantics",
            _full(nav__explore_policy="nearest", nav__relay_policy="none",
                  nav__use_kg=False)),
    Variant("random", "baseline: collision-avoiding random walk",
            _full(nav__explore_policy="random-walk", nav__relay_policy="none",
                  nav__use_kg=False)),
    # The paper's rotations are 90 deg; the loop may look around and turn to face the goal
    # in finer steps (nav.look_step_deg); every primitive still counts for SAE.
    Variant("full-fine", "GRIP-R with 45 deg look-around / turn-to-face rotations",
            _full(nav__look_step_deg=45.0)),
)}

ABLATIONS = ("full", "no-kg", "no-relay", "random-relay", "oracle-grid")
BASELINES = ("frontier", "random")


def get_variant(name: str) -> Variant:
    if name not in VARIANTS:
        raise ValueError("variant %r: expected one of %s" % (name, ", ".join(VARIANTS)))
    return VARIANTS[name]


def parse_variants(text: str) -> List[Variant]:
    """'full,frontier' -> variants ('all' for every one); duplicates are kept once."""
    names = [t.strip() for t in str(text).split(",") if t.strip()]
    if names == ["all"]:
        names = list(VARIANTS)
    if not names:
        raise ValueError("--variants: got %r, expected a comma list of %s"
                         % (text, ", ".join(VARIANTS)))
    out: List[Variant] = []
    for n in names:
        v = get_variant(n)
        if v not in out:
            out.append(v)
    return out


def apply_overrides(settings: Settings, overrides: Dict[str, Any], what: str = "overrides"
                    ) -> Settings:
    """settings with dotted keys replaced, validated as a config file would be."""
    try:
        import tomllib as toml  # novm (tomli below on 3.8-3.10)
    except ImportError:  # pragma: no cover - Python < 3.11
        import tomli as toml  # type: ignore[no-redef]
    data = toml.loads(to_toml(settings))
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        node = data
        for p in parts[:-1]:
            if not isinstance(node.get(p), dict):
                raise ValueError("%s: unknown config section %r in %r" % (what, p, dotted))
            node = node[p]
        if parts[-1] not in node:
            raise ValueError("%s: unknown config key %r" % (what, dotted))
        node[parts[-1]] = copy.deepcopy(value)
    out, problems = settings_from_dict(data, what)
    if problems:
        raise ConfigError(problems, what)
    return out


def describe(variants: Sequence[Variant]) -> str:
    return "\n".join("%-13s %s" % (v.name, v.doc) for v in variants)


__all__ = ["Variant", "VARIANTS", "ABLATIONS", "BASELINES", "get_variant", "parse_variants",
           "apply_overrides", "describe"]
