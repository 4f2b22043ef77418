"""A tuning's files: the tuned parameters as a scenario-file fragment, its record, its figure.

The fragment (``NAME.toml``) holds the ``[controller]`` table (with its ``kind``) and, where
the controller runs one, the ``[estimator]`` table, each with only the fields the tuning set,
written as scenario files write them.  :func:`apply_fragment` sets them on any scenario whose
controller is of that kind; ``quadeso compare --tuned DIR`` applies every fragment of a
folder.  ``NAME.json`` records the tuning (training, objective, search, history, costs, the
version), ``NAME_history.csv`` the history and ``NAME_convergence.png`` its figure.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from quadeso.errors import ConfigError
from quadeso.scenario import Scenario

TABLES = ("controller", "estimator")
"""The scenario-file tables a fragment may hold."""


def fragment(result: Any) -> dict[str, dict[str, Any]]:
    """The fields of the controller and estimator tables that tuning changed (with ``kind``)."""
    from quadeso.scenario_file import scenario_to_dict

    before, after = scenario_to_dict(result.untuned), scenario_to_dict(result.scenario)
    out: dict[str, dict[str, Any]] = {}
    for table in TABLES:
        old, new = before.get(table), after.get(table)
        if not isinstance(new, dict):
            continue
        changed = {k: v for k, v in new.items() if not isinstance(old, dict) or old.get(k) != v}
        if changed:
            out[table] = {"kind": new["kind"], **changed} if "kind" in new else changed
    return out


def fragment_text(result: Any, note: str) -> str:
    """The fragment as TOML, with a comment naming what it was tuned on."""
    import tomli_w

    head = "".join(f"# {line}\n" for line in note.splitlines())
    return head + tomli_w.dumps(fragment(result))


def load_fragment(path: str | Path) -> dict[str, dict[str, Any]]:
    """The tables of the fragment file ``path`` (ConfigError naming the file)."""
    from quadeso.scenario_file import parse_toml, read_text

    path = Path(path)
    data = parse_toml(read_text(path, "tuned fragment"), str(path))
    for key, value in data.items():
        if key not in TABLES or not isinstance(value, dict):
            raise ConfigError(f"{path}: a tuned fragment holds only the tables "
                              f"{', '.join(TABLES)}, got {key!r}")
    if "controller" in data and "kind" not in data["controller"]:
        raise ConfigError(f"{path}: [controller] needs its kind")
    return data


def apply_fragment(scenario: Scenario, tables: Mapping[str, Mapping[str, Any]],
                   name: str = "<fragment>") -> Scenario:
    """``scenario`` with the fragment's fields set (checked as a scenario file is).

    ConfigError when the fragment tunes another kind of controller or estimator.
    """
    from quadeso.scenario_file import Source, scenario_from_dict, scenario_to_dict

    data = scenario_to_dict(scenario)
    for table, fields in tables.items():
        own = data.get(table)
        if not isinstance(own, dict):
            raise ConfigError(f"{name}: tunes an {table}, and the scenario has none")
        kind = fields.get("kind", own.get("kind"))
        if kind != own.get("kind"):
            raise ConfigError(f"{name}: tunes a {table} of kind {kind!r}, and the scenario's "
                              f"is {own.get('kind')!r}")
        data[table] = {**own, **fields}
    return scenario_from_dict(data, Source(name))


def write_tuning(result: Any, out: Path, figure: bool = True,
                 shown: str | None = None) -> list[Path]:
    """Write NAME.toml, NAME.json, NAME_history.csv (and NAME_convergence.png) into ``out``.

    ``shown``: the folder as the user named it (default ``out``), for the fragment's comment.
    """
    from quadeso import __version__
    from quadeso.export import write_json
    from quadeso.output import atomic_write_text

    name = result.controller
    note = (f"{name} tuned by quadeso {__version__}: cost {result.cost:.6g} (defaults "
            f"{result.start_cost:.6g}) on {', '.join(result.spec['training']['cases'])}, "
            f"{result.spec['training']['draws']['n']} training draws each\n"
            f"apply with: quadeso compare --tuned {shown or out}")
    paths = [atomic_write_text(out / f"{name}.toml", fragment_text(result, note))]
    record = {"quadeso_version": __version__, **result.spec, "values": result.values,
              "cost": result.cost, "start_cost": result.start_cost, "runs": result.runs,
              "seconds": result.seconds, "runs_per_second": result.runs_per_second,
              "complete": result.complete,
              "history": [vars(g) for g in result.history]}
    paths.append(write_json(record, out / f"{name}.json"))
    keys = list(result.values)
    lines = ["generation,evaluations,best,median,seconds," + ",".join(keys)]
    for g in result.history:
        lines.append(",".join([str(g.number), str(g.evaluations), repr(g.best),
                               repr(g.median), f"{g.seconds:.3f}",
                               *(repr(g.values[k]) for k in keys)]))
    paths.append(atomic_write_text(out / f"{name}_history.csv", "\n".join(lines) + "\n"))
    if figure:
        paths.append(_convergence_figure(result, out / f"{name}_convergence.png"))
    return paths


def _convergence_figure(result: Any, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    from quadeso.output import atomic_write

    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    gens = [g.number for g in result.history]
    ax.semilogy(gens, [g.median for g in result.history], "o-", color="0.6",
                label="median of the generation")
    best, so_far = [], result.start_cost
    for g in result.history:
        so_far = min(so_far, g.best)
        best.append(so_far)
    ax.semilogy(gens, best, "o-", color="C0", label="best so far")
    ax.axhline(result.start_cost, color="C3", ls="--", label="defaults")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("generation")
    ax.set_ylabel("objective (mean cost per run)")
    ax.set_title(f"tuning {result.controller}")
    ax.legend()
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    plt.close(fig)
    return path


def read_record(path: Path) -> dict[str, Any]:
    """A tuning's ``NAME.json`` (ConfigError naming the file)."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise ConfigError(f"{path}: cannot be read as a tuning record: {err}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: not a tuning record")
    return data
