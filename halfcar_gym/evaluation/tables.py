"""The tables of a benchmark folder, from its cell records: J and every metric, paired ratios,
shares of the attainable improvement, robustness over scenarios.

Paired statistics use the roads on which every policy compared ran to the end (common random
numbers); a cell that lost roads is marked with :data:`DIVERGED_MARK` and the tables say how many.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from halfcar_gym import MR_ENV
from halfcar_gym.evaluation.scenarios import NOMINAL
from halfcar_gym.physics.metrics import COMFORT_METRIC_NAMES, METRIC_NAMES
from halfcar_gym.support.files import write_atomic, write_csv

from .cells import BOUND_POLICY, Cell, read_cell, record_scenario

__all__ = ["DIVERGED_MARK", "write_table", "paired_table", "SHARE_REFERENCE", "share_of_improvement", "bound_cells",
           "share_table", "ROBUSTNESS_METRICS", "robustness_tables"]


DIVERGED_MARK = "†"      # marks a cell that lost roads in the Markdown tables


def _lost_roads(rec: dict[str, Any]) -> str | None:
    """The footnote of a cell in which the car diverged on some roads, else None."""
    if not rec.get("diverged"):
        return None
    c = rec["cell"]
    return (f"{DIVERGED_MARK} `{c['policy']}` at {c['speed']:g} m/s: the car diverged on {rec['diverged']} of "
            f"{c['realizations']} roads; its J and rms are over the other {rec['realizations']} only "
            "(the milder roads), not over the roads of the other cells")


def write_table(records: Sequence[dict[str, Any]], out: str | os.PathLike) -> tuple[Path, Path]:
    """``benchmark.csv`` and ``benchmark.md``: J and every rms with 95 % half-widths.

    Both give each cell's roads and how many of them diverged (left out of its statistics); in
    the Markdown table such a cell's J carries :data:`DIVERGED_MARK` and a line under the table."""
    out = Path(out)
    names = METRIC_NAMES + COMFORT_METRIC_NAMES
    cols = ["J", *names]
    rows = sorted(records, key=lambda r: (r["cell"]["speed"], r["J"]))
    header = ["policy", "speed", "roads", "diverged", *[f"{c}{x}" for c in cols for x in ("", "_ci95")]]
    csv_rows = []
    md = ["| speed [m/s] | policy | J | " + " | ".join(names) + " |",
          "|---|---|---|" + "---|" * len(names)]
    notes = []
    for r in rows:
        # cells written before the comfort metrics existed have none: left blank
        vals = [(r["J"], r["J_ci95"])] + [(r["rms"].get(k), r["ci95"].get(k)) for k in names]
        texts = [x for v, h in vals for x in (("", "") if v is None else (f"{v:.6g}", f"{h:.3g}"))]
        csv_rows.append(dict(zip(header, [r["cell"]["policy"], f"{r['cell']['speed']:g}", r["cell"]["realizations"],
                                          r.get("diverged", 0), *texts])))
        texts = ["" if v is None else f"{v:.4g} ± {h:.2g}" for v, h in vals]
        note = _lost_roads(r)
        if note is not None:
            texts[0] += f" {DIVERGED_MARK}"
            notes.append(note)
        md.append(f"| {r['cell']['speed']:g} | {r['cell']['policy']} | " + " | ".join(texts) + " |")
    if notes:
        md += ["", *notes]
    return (write_csv(out / "benchmark.csv", csv_rows, header),
            _write_text(out / "benchmark.md", "\n".join(md) + "\n"))


def _per_road(rec: dict[str, Any]) -> np.ndarray:
    """(R,) J of a cell on each road, NaN where the car diverged."""
    if "J_per_road" not in rec:
        c = rec["cell"]
        raise ValueError(f"cell {c['policy']}@{c['speed']:g} has no per-road J (written by an older "
                         "version); delete it from cells/ to recompute")
    return np.array([np.nan if j is None else j for j in rec["J_per_road"]], dtype=float)


def _paired(recs: Sequence[dict[str, Any]], ignore: tuple[str, ...] = ("policy",),
            per_road: Callable[[dict[str, Any]], np.ndarray] | None = None) -> tuple[list[np.ndarray], np.ndarray]:
    """The per-road J (or ``per_road(record)``) of cells that ran the same roads and settings (but
    for the ``ignore`` keys of their cells), and the mask of the roads on which every one of them
    ran to the end (ValueError if the cells' roads differ)."""
    first = {k: x for k, x in recs[0]["cell"].items() if k not in ignore}
    for r in recs[1:]:
        if {k: x for k, x in r["cell"].items() if k not in ignore} != first:
            c = r["cell"]
            raise ValueError(f"cells {recs[0]['cell']['policy']}@{c['speed']:g} and {c['policy']}@{c['speed']:g} "
                             "ran on different roads or settings")
    js = [(per_road or _per_road)(r) for r in recs]
    return js, np.logical_and.reduce([np.isfinite(j) for j in js])


def _write_text(path: Path, text: str) -> Path:
    return write_atomic(path, text)


def paired_table(records: Sequence[dict[str, Any]], reference: str, out: str | os.PathLike) -> Path:
    """``paired.md``: every policy against ``reference`` on the same roads.

    The table gives ``J_policy / J_reference - 1`` in %, J being the mean over the roads on
    which both cars ran to the end (the benchmark table's J, an estimate of the stationary
    index of Eq. 26), with the 95 % half-width of :func:`~halfcar_gym.analysis.montecarlo.ratio_with_ci`.
    Common random numbers make it far narrower than either J's interval.
    """
    from halfcar_gym.analysis.montecarlo import ratio_with_ci

    cells = {(r["cell"]["policy"], r["cell"]["speed"]): r for r in records}
    speeds = sorted({r["cell"]["speed"] for r in records})
    policies = sorted({r["cell"]["policy"] for r in records} - {reference},
                      key=lambda p: np.mean([cells[p, v]["J"] for v in speeds if (p, v) in cells]))
    if not any(p == reference for p, _ in cells):
        raise ValueError(f"reference {reference!r} is not among the benchmarked policies")

    lines = [f"J ratio to `{reference}` minus 1 (J over the same roads; ± 95 % half-width)", "",
             "| policy | " + " | ".join(f"{v:g} m/s" for v in speeds) + " |",
             "|---|" + "---|" * len(speeds)]
    notes = []
    for p in policies:
        row = []
        for v in speeds:
            a, b = cells.get((p, v)), cells.get((reference, v))
            if a is None or b is None:
                row.append("")
                continue
            (ja, jb), both = _paired([a, b])
            kept, dropped = int(both.sum()), int(both.size - both.sum())
            if kept < 2:
                row.append(f"– {DIVERGED_MARK}")
                notes.append(f"{DIVERGED_MARK} `{p}` at {v:g} m/s: only {kept} of {both.size} road pairs ran to "
                             "the end in both cars, too few for a ratio with an interval")
                continue
            ratio, h = ratio_with_ci(ja[both], jb[both])
            text = f"{100 * (ratio - 1):+.2f} ± {100 * h:.2f} %"
            if dropped:
                text += f" {DIVERGED_MARK}"
                notes.append(f"{DIVERGED_MARK} `{p}` at {v:g} m/s: {dropped} of {both.size} road pairs dropped "
                             f"(a car diverged); the ratio is over the other {kept} pairs")
            row.append(text)
        lines.append(f"| `{p}` | " + " | ".join(row) + " |")
    if notes:
        lines += ["", *notes]
    return _write_text(Path(out) / "paired.md", "\n".join(lines) + "\n")


SHARE_REFERENCE = "el-optimal"     # the best constant currents: 0 % of the attainable improvement




def share_of_improvement(records: Sequence[dict[str, Any]], *, reference: str = SHARE_REFERENCE,
                         bound: str = BOUND_POLICY) -> list[dict[str, Any]]:
    """Each policy's share of the attainable improvement, road by road paired, per speed.

    ``share = (J_ref - J) / (J_ref - J_bound)`` with J the mean over the roads on which the
    policy, the reference (the best constant currents) and the clairvoyant bound all ran to the
    end: 0 for the reference, 1 for the bound (an upper estimate of the optimum, so the share of
    the true attainable improvement is at most this).  The 95 % half-width is the delta method's
    of :func:`~halfcar_gym.analysis.montecarlo.ratio_with_ci` on the paired differences.  Records with the
    MR car only (the active car's J is not bounded by the MR optimum).  Returns one row per
    (policy, speed): ``policy``, ``speed``, ``share``, ``share_ci95``, ``J``, ``roads``, ``dropped``.
    """
    from halfcar_gym.analysis.montecarlo import ratio_with_ci

    cells = {(r["cell"]["policy"], r["cell"]["speed"]): r for r in records}
    rows = []
    for (p, v), rec in sorted(cells.items(), key=lambda kv: (kv[0][1], kv[1]["J"])):
        ref, low = cells.get((reference, v)), cells.get((bound, v))
        if ref is None or low is None or rec.get("env_id", MR_ENV) != MR_ENV:
            continue
        (j, jr, jb), ok = _paired([rec, ref, low])
        kept = int(ok.sum())
        share, half = (ratio_with_ci(jr[ok] - j[ok], jr[ok] - jb[ok]) if kept >= 2 else (math.nan, math.nan))
        rows.append({"policy": p, "speed": v, "share": share, "share_ci95": half, "J": float(j[ok].mean()),
                     "roads": kept, "dropped": int(ok.size - kept)})
    return rows


def bound_cells(out: str | os.PathLike, records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The clairvoyant cells (``halfcar-gym bound``) in ``out/cells`` that ran the same roads and
    settings as some cell of ``records``."""
    settings = [{k: x for k, x in r["cell"].items() if k != "policy"} for r in records
                if "scenario" not in r["cell"]]       # the bound runs on the nominal roads only
    found = []
    for s in {json.dumps(x, sort_keys=True): x for x in settings}.values():
        path = Path(out) / "cells" / Cell(BOUND_POLICY, **s).filename
        if path.exists():
            rec = read_cell(path)
            if {k: x for k, x in rec["cell"].items() if k != "policy"} == s:
                found.append(rec)
    return found


def share_table(records: Sequence[dict[str, Any]], out: str | os.PathLike, **kw) -> tuple[Path, Path]:
    """``share.md`` (policies x speeds, in %) and ``share.csv`` (one row per policy and speed) of
    :func:`share_of_improvement`."""
    rows = share_of_improvement(records, **kw)
    if not rows:
        raise ValueError(f"share of improvement needs cells of {kw.get('reference', SHARE_REFERENCE)!r} and "
                         f"{kw.get('bound', BOUND_POLICY)!r} at a common speed")
    speeds = sorted({r["speed"] for r in rows})
    by = {(r["policy"], r["speed"]): r for r in rows}
    policies = sorted({r["policy"] for r in rows}, key=lambda p: -np.nanmean([by[p, v]["share"] for v in speeds
                                                                              if (p, v) in by]))
    md = [f"Share of the attainable improvement, (J_ref - J) / (J_ref - J_bound) in %, with J_ref the "
          f"best constant currents (`{kw.get('reference', SHARE_REFERENCE)}`) and J_bound the clairvoyant "
          f"optimum (`{kw.get('bound', BOUND_POLICY)}`, an upper estimate), on the same roads; ± 95 % half-width",
          "", "| policy | " + " | ".join(f"{v:g} m/s" for v in speeds) + " |", "|---|" + "---|" * len(speeds)]
    notes = []
    for p in policies:
        cols = []
        for v in speeds:
            r = by.get((p, v))
            if r is None:
                cols.append("")
                continue
            text = "–" if math.isnan(r["share"]) else f"{100 * r['share']:.1f} ± {100 * r['share_ci95']:.1f}"
            if r["dropped"]:
                text += f" {DIVERGED_MARK}"
                notes.append(f"{DIVERGED_MARK} `{p}` at {v:g} m/s: {r['dropped']} roads dropped (a car diverged); "
                             f"the share is over the other {r['roads']}")
            cols.append(text)
        md.append(f"| `{p}` | " + " | ".join(cols) + " |")
    if notes:
        md += ["", *notes]
    csv = [{"policy": r["policy"], "speed": f"{r['speed']:g}", "share": f"{r['share']:.6g}",
            "share_ci95": f"{r['share_ci95']:.3g}", "J": f"{r['J']:.6g}", "roads": r["roads"],
            "dropped": r["dropped"]} for r in rows]
    out = Path(out)
    return (_write_text(out / "share.md", "\n".join(md) + "\n"),
            write_csv(out / "share.csv", csv, ["policy", "speed", "share", "share_ci95", "J", "roads", "dropped"]))


ROBUSTNESS_METRICS = ("J", "heave_acc_wk")     # what the robustness tables and figure compare


def _comfort_per_road(key: str) -> Callable[[dict[str, Any]], np.ndarray]:
    def per_road(rec: dict[str, Any]) -> np.ndarray:
        c = rec["cell"]
        vals = rec.get("comfort_mean_squares_per_road", {}).get(key)
        if vals is None:
            raise ValueError(f"cell {c['policy']}@{c['speed']:g} has no per-road {key} (written by an older "
                             "version); delete it from cells/ to recompute")
        return np.array([np.nan if x is None else x for x in vals], dtype=float)
    return per_road


def _paired_change(rec: dict[str, Any], ref: dict[str, Any], key: str) -> tuple[float, float, int]:
    """``key``'s relative change of ``rec`` against ``ref`` (the same policy, speed and roads in
    another scenario), its 95 % half-width and the number of road pairs dropped.

    J: ratio of the mean per-road J minus 1 (:func:`~halfcar_gym.analysis.montecarlo.ratio_with_ci`);
    an rms: square root of the ratio of the mean per-road mean squares minus 1, the half-width
    carried by the delta method (``h / (2 sqrt(q))``).  NaN where fewer than 2 pairs ran to the end.
    """
    from halfcar_gym.analysis.montecarlo import ratio_with_ci

    (a, b), both = _paired([rec, ref], ignore=("scenario",),
                           per_road=None if key == "J" else _comfort_per_road(key))
    dropped = int(both.size - both.sum())
    if both.sum() < 2:
        return math.nan, math.nan, dropped
    q, h = ratio_with_ci(a[both], b[both])
    if key == "J":
        return q - 1.0, h, dropped
    return math.sqrt(q) - 1.0, h / (2.0 * math.sqrt(q)), dropped


def robustness_tables(records: Sequence[dict[str, Any]], out: str | os.PathLike) -> tuple[Path, Path, Path | None]:
    """``robustness.md`` / ``robustness.csv``: J and the rms of heave_acc_wk of every policy in every
    scenario and speed (± 95 % half-widths) and each one's paired change against the policy's own
    ``nominal`` cell on the same roads (± 95 % half-width); ``robustness_transient.md`` (None if no
    scenario has road events): the transient measures over the events, mean over the roads."""
    from halfcar_gym.analysis.transient import TRANSIENT_MEASURES

    cells = {(r["cell"]["policy"], r["cell"]["speed"], record_scenario(r)): r for r in records}
    speeds = sorted({k[1] for k in cells})
    scen = sorted({k[2] for k in cells}, key=lambda n: (n != NOMINAL, n))
    policies = sorted({k[0] for k in cells})
    md = ["J of Eq. (26) and rms heave_acc_wk [m/s^2] (ISO 2631-1 Wk) per policy and scenario (± 95 % "
          "half-width), and in brackets the paired change against the same policy's `nominal` cell on the same "
          "roads, in % (± 95 % half-width)", ""]
    header = ["scenario", "policy", "speed", "roads", "diverged",
              *[f"{k}{x}" for k in ROBUSTNESS_METRICS for x in ("", "_ci95", "_change", "_change_ci95")]]
    csv = []
    notes = []
    for v in speeds:
        md += [f"### {v:g} m/s", "", "| policy | " + " | ".join(f"{s} J | {s} heave_acc_wk" for s in scen) + " |",
               "|---|" + "---|---|" * len(scen)]
        for p in policies:
            row = []
            for sc in scen:
                r, ref = cells.get((p, v, sc)), cells.get((p, v, NOMINAL))
                if r is None:
                    row += ["", ""]
                    continue
                vals = []
                for key in ROBUSTNESS_METRICS:
                    val = r["J"] if key == "J" else r["rms"].get(key, math.nan)
                    half = r["J_ci95"] if key == "J" else r["ci95"].get(key, math.nan)
                    text = f"{val:.4g} ± {half:.2g}"
                    ch = hc = math.nan
                    if sc != NOMINAL and ref is not None:
                        ch, hc, dropped = _paired_change(r, ref, key)
                        text += f" ({100 * ch:+.1f} ± {100 * hc:.1f} %)" if math.isfinite(ch) else " (–)"
                        if dropped:
                            text += f" {DIVERGED_MARK}"
                            notes.append(f"{DIVERGED_MARK} `{p}` at {v:g} m/s in {sc}: {dropped} road pairs dropped "
                                         "(a car diverged); the change is over the other pairs")
                    row.append(text)
                    vals += [f"{val:.6g}", f"{half:.3g}", f"{ch:.6g}", f"{hc:.3g}"]
                csv.append(dict(zip(header, [sc, p, f"{v:g}", r["cell"]["realizations"], r.get("diverged", 0), *vals])))
            md.append(f"| `{p}` | " + " | ".join(row) + " |")
        md.append("")
    if notes:
        md += sorted(set(notes))
    out = Path(out)
    paths = (_write_text(out / "robustness.md", "\n".join(md).rstrip() + "\n"),
             write_csv(out / "robustness.csv", csv, header))
    events = [r for r in records if "transient_measures" in r]
    if not events:
        return (*paths, None)
    measures = [k for k in TRANSIENT_MEASURES if k != "settling_time"]
    tm = ["Transient measures (analysis/transient.py) of the drives with road events, mean over the roads "
          "(± 95 % half-width), over the whole drive: the random road under the event counts too (the peaks "
          "and lift-off times of the same policy's `nominal` cells are those of the road alone).  The settling "
          "time is left out: on top of the random road the body never stays below 5 % of the peak.", ""]
    for sc in sorted({record_scenario(r) for r in events}):
        for v in speeds:
            rows = sorted((r for r in events if record_scenario(r) == sc and r["cell"]["speed"] == v),
                          key=lambda r: r["cell"]["policy"])
            if not rows:
                continue
            tm += [f"### {sc}, {v:g} m/s", "", "| policy | " + " | ".join(measures) + " |",
                   "|---|" + "---|" * len(measures)]
            for r in rows:
                m, h = r["transient_measures"], r["transient_measures_ci95"]
                tm.append(f"| `{r['cell']['policy']}` | " + " | ".join(
                    "–" if m[k] is None else (f"{m[k]:.4g}" + ("" if h[k] is None else f" ± {h[k]:.2g}"))
                    for k in measures) + " |")
            tm.append("")
    return (*paths, _write_text(out / "robustness_transient.md", "\n".join(tm).rstrip() + "\n"))
