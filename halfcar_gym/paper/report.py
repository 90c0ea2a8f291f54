"""The reproduction's report: report.md, report.html (figures embedded), reproduction.json,
sensitivity.csv and paper_choices.md, each written atomically."""

from __future__ import annotations

import base64
import csv
import html
import io
import json
import math
import os
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from halfcar_gym.paper.claims import (
    CHOICES,
    SCHEMES,
    Choices,
    Claim,
    Reproduction,
    claims,
    linearization_errors,
    percent_range,
    sensitivity_summary,
)
from halfcar_gym.physics.metrics import METRIC_NAMES, METRIC_UNITS
from halfcar_gym.physics.params import MRDamperParams
from halfcar_gym.support.files import write_atomic

__all__ = ["write_report", "write_sensitivity_csv", "usage_notes", "findings", "noise_share_table",
           "solvability_lines", "choices_markdown", "summary_markdown", "counts_line", "verdict_counts"]


def write_sensitivity_csv(rows: list[dict[str, Any]], path: str | os.PathLike) -> Path:
    """The sensitivity table as CSV (header row; readable by pandas.read_csv without arguments)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    path = Path(path)
    _write_text(path, buf.getvalue())
    return path


def _write_text(path: Path, text: str) -> None:
    write_atomic(path, text)


def _table(rep: Reproduction, speeds_shown) -> list[str]:
    keys = ["J", *METRIC_NAMES]
    lines = ["| V [m/s] | scheme | " + " | ".join(keys) + " |", "|---|---|" + "---|" * len(keys)]
    for v in speeds_shown:
        i = int(np.argmin(np.abs(rep.speeds - v)))
        for s, label in SCHEMES.items():
            vals = [rep.J[s][i]] + [rep.rms[s][k][i] for k in METRIC_NAMES]
            lines.append(f"| {rep.speeds[i]:g} | {label} | " + " | ".join(f"{x:.4g}" for x in vals) + " |")
    return lines


_CODE = {"reproduced": "R", "partly": "P", "not reproduced": "N"}


def usage_notes(rep: Reproduction) -> list[str]:
    """What the verdicts mean for a user of the package, with this run's numbers."""
    r, J = rep.rms, rep.J
    cf = r["c"]["combined_front"] / r["b"]["combined_front"] - 1
    ed = J["e"] / J["d"] - 1
    da = J["d"] / J["a"] - 1
    return [
        "The MR damper model, its equivalent linearization and the covariance analysis are checked against "
        "Monte-Carlo simulation of the nonlinear car (the two linearization claims); use them with confidence.",
        f"The mean-square-equivalent constant currents of schemes (d) and (e) are a weak semi-active scheme: one "
        f"current per speed, clipped where the H-infinity force is out of the damper's reach; here J(d) is "
        f"{percent_range(da)} from passive. For control use the package's semi-active policies and benchmarks.",
        f"The paper's preview claims for MR dampers do not hold with the printed model and weights: with preview "
        f"the rms front combined H-infinity force changes by {percent_range(cf)}, so the equivalent currents drop, and "
        f"J(e)/J(d) - 1 is only {percent_range(ed)}. H-infinity itself gains from preview (claims on (c) vs (b)).",
        "Verdicts that hinge on an unstated choice (sensitivity table) are a property of the paper's gaps, not "
        "of the package; name the choice whenever quoting one of them.",
    ]


def _speed_list(speeds) -> str:
    return ", ".join(f"{v:g}" for v in speeds) + " m/s" if len(speeds) else "no speed"


def _span(x, unit: str, digits: int = 2) -> str:
    """``x``'s range as "lo-hi unit" (one value if they agree at that precision)."""
    lo, hi = f"{np.min(x):.{digits}f}", f"{np.max(x):.{digits}f}"
    return f"{lo} {unit}" if lo == hi else f"{lo}-{hi} {unit}"


def _bands(mask, f) -> str:
    """The frequency bands [Hz] where ``mask`` holds, as text ("4.1-8.7 Hz, above 15 Hz")."""
    out, i, n = [], 0, len(mask)
    while i < n:
        if not mask[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and mask[j + 1]:
            j += 1
        out.append(f"above {f[i]:.3g} Hz" if j == n - 1 else f"{f[i]:.3g}-{f[j]:.3g} Hz")
        i = j + 1
    return ", ".join(out) or "no band"


def _alternative(rep: Reproduction, fld: str, value) -> dict[str, np.ndarray] | None:
    """The currents and clips of (d), (e) under the alternative ``fld = value`` (None if not judged)."""
    for f, _, _, alts in CHOICES:
        if f == fld:
            for label, v in alts:
                if v == value:
                    return rep.alternatives.get(label)
    return None


def findings(rep: Reproduction) -> list[str]:
    """Why the verdicts differ from the paper: the main differences and their causes, with this
    run's numbers (the texts of Markdown bullets)."""
    v, r, J = rep.speeds, rep.rms, rep.J
    cl = {c.text: c for c in claims(rep)}
    ch = rep.settings.get("choices", asdict(Choices()))
    span = f"{v.min():g}-{v.max():g} m/s"
    out = []
    d, e = rep.currents["d"], rep.currents["e"]
    cf = r["c"]["combined_front"] / r["b"]["combined_front"] - 1
    lower = e[:, 0] < d[:, 0]
    way = ("lower, not higher" if lower.all() else "higher, as in the paper" if not lower.any()
           else f"lower at {int(lower.sum())} of {len(v)} speeds")
    better = v[J["e"] < J["d"]]
    out.append(f"**Currents with preview are {way}** (Figs. 7-8). The preview changes the rms H-infinity combined "
               f"front force by {percent_range(cf)}, and the mean-square-equivalent front current follows it: "
               f"{_span(e[:, 0], 'A')} with preview against {_span(d[:, 0], 'A')} without ({span}). So the MR "
               f"scheme with preview gains little over the one without: J(e)/J(d) - 1 is "
               f"{percent_range(J['e'] / J['d'] - 1)}, below 0 at {_speed_list(better)}, and its front road "
               f"holding changes by {percent_range(r['e']['tire_front'] / r['d']['tire_front'] - 1)}.")
    imax = MRDamperParams().current_max
    high = {s: v[rep.clipped[s][:, 1] & (rep.currents[s][:, 1] >= imax - 1e-12)] for s in ("d", "e")}
    text = (f"**The rear force is out of the damper's reach at {len(high['d'])} (d) and {len(high['e'])} (e) of "
            f"{len(v)} speeds**: there the rear current is clipped at {imax:g} A, so Figs. 9-10's agreement holds at "
            f"the front only. ")
    if rep.noise_share:
        text += (f"The filter's measurement noise (R = {ch['noise']:g}, read in SI units) makes "
                 f"{_span(100 * rep.noise_share['b'][:, 1], '%', 0)} of the rear combined force's mean square in "
                 f"(b) and {_span(100 * rep.noise_share['c'][:, 1], '%', 0)} in (c)")
        road = _alternative(rep, "matched_share", "road")
        if road is not None:
            text += (f"; matching only the road-driven share gives (d) a rear current of "
                     f"{_span(road['currents_d'][:, 1], 'A')} instead of {_span(d[:, 1], 'A')}")
        text += " (table below)."
    out.append(text)
    printed = _alternative(rep, "combined_sign", "printed")
    if printed is not None:
        zero = printed["clipped_d"][:, 0] & (printed["currents_d"][:, 0] <= 1e-12)
        out.append(f"**Under the printed sign of the combined force** (CF = U + C x stroke rate) design (d)'s front "
                   f"current is clipped at 0 A at {int(zero.sum())} of {len(v)} speeds; there Fig. 7's I(e) > I(d) "
                   "holds for any I(e) > 0 and says nothing of the force matching.")
    lin = ", ".join(f"{100 * errs.max():.1f} % for {g} (tolerance {tol:.0%} plus the interval)"
                    for g, (errs, _, tol) in linearization_errors(rep).items())
    def rel(x, y):
        return f"J({x})/J({y}) - 1: {percent_range(J[x] / J[y] - 1)}"

    key = [("H-inf with preview much better than without (c vs b)", rel("c", "b")),
           ("MR with ms-equivalent currents performs much better than passive (d, e vs a)",
            f"{rel('d', 'a')}, {rel('e', 'a')}"),
           ("MR does not measure up to H-inf (d worse than b, e worse than c)", "")]
    out.append("**The main comparisons**: " + "; ".join(
        f"{t} is {cl[t].verdict}" + (f" ({x})" if x else "") for t, x in key if t in cl) +
        f"; the linearization's largest error against Monte-Carlo is {lin}.")
    f = rep.omega / (2 * math.pi)
    pa = rep.psd["a"]["heave_acc"]
    above = np.all([rep.psd[s]["heave_acc"] >= pa for s in "bcde"], axis=0)
    psd = [c for c in cl.values() if c.where in ("Fig. 18", "Fig. 19")]
    out.append(f"**The PSD claims** (Figs. 18-19, {rep.psd_speed:g} m/s): " +
               "; ".join(f"{c.where} {c.verdict}" for c in psd) +
               f". Every controlled car's heave acceleration PSD lies at or above the passive one at "
               f"{_bands(above, f)} (0.1-30 Hz); {psd[0].reason}.")
    return out


def noise_share_table(rep: Reproduction) -> list[str]:
    """Per speed: the measurement noise's share of the combined force's mean square in (b), (c),
    and (d)'s currents matched to all of it and to its road-driven share only (Markdown lines)."""
    if not rep.noise_share:
        return []
    road = _alternative(rep, "matched_share", "road")
    head = "| V [m/s] | noise share (b) front | (b) rear | (c) front | (c) rear |"
    rule = "|---|---|---|---|---|"
    if road is not None:
        head += " I(d) front, all / road-driven [A] | I(d) rear, all / road-driven [A] |"
        rule += "---|---|"
    lines = [head, rule]
    for i, sp in enumerate(rep.speeds):
        nb, nc = rep.noise_share["b"][i], rep.noise_share["c"][i]
        row = f"| {sp:g} | {nb[0]:.0%} | {nb[1]:.0%} | {nc[0]:.0%} | {nc[1]:.0%} |"
        if road is not None:
            row += "".join(f" {rep.currents['d'][i, k]:.2f} / {road['currents_d'][i, k]:.2f} |" for k in (0, 1))
        lines.append(row)
    return lines


def solvability_lines(rep: Reproduction) -> list[str]:
    """Where the filter Riccati equation (35) has no stabilising solution, per noise R (Markdown lines)."""
    bad = rep.settings.get("filter_unsolvable")
    if bad is None:
        return []
    ch = rep.settings.get("choices", asdict(Choices()))
    return [f"The H-infinity filter (Eq. 35, noise term `{ch['filter_noise']}`) exists only where its Riccati "
            "equation has a stabilising solution; where it has none, its Hamiltonian has eigenvalues on the "
            "imaginary axis at every bound Gamma (even Gamma = inf), so no design exists and smaller readings of "
            "R cannot be judged there:", "", "| R [SI] | speeds without a filter |", "|---|---|",
            *[f"| {r} | {_speed_list(sp) if sp else 'none'} |" for r, sp in bad.items()]]


def choices_markdown(rep: Reproduction) -> list[str]:
    """The unstated choices, the sensitivity table of the verdicts and its summary (Markdown lines)."""
    ch = rep.settings.get("choices", asdict(Choices()))
    lines = ["## The paper's unstated choices", "",
             "| choice | value used (default) | alternatives judged |", "|---|---|---|"]
    printed = _alternative(rep, "combined_sign", "printed")
    for fld, what, default, alts in CHOICES:
        judged = "; ".join(a for a, _ in alts)
        if fld == "combined_sign" and printed is not None:
            zero = printed["clipped_d"][:, 0] & (printed["currents_d"][:, 0] <= 1e-12)
            judged += (f" (under it (d)'s front current is clipped at 0 A at {int(zero.sum())} of {len(rep.speeds)} "
                       "speeds, where Fig. 7's I(e) > I(d) holds trivially)")
        lines.append(f"| {what} (`{fld}`) | {default} (`{ch[fld]}`) | {judged} |")
    bad = rep.settings.get("appendix_c_unsolvable")
    if bad is not None:
        where = (f"at {_speed_list(bad)} ({len(bad)} of the {len(rep.speeds)} analysis speeds)"
                 if bad else "at none of the analysis speeds")
        lines.append(f"| Appendix C's P1, P2 terms in Eq. (35), the preview's share of the filter noise "
                     f"(`filter_noise=\"appendix-c\"`) | left out | not judged: with them (P_D = "
                     f"{ch['preview_distance']:g} m, R = {ch['noise']:g}) the filter Riccati equation has no "
                     f"stabilising solution {where} |")
    lines += ["", *solvability_lines(rep)]
    fav = rep.settings.get("favourable_choices")
    if fav:
        diff = ", ".join(f"{k} = {v}" for k, v in fav.items() if v != ch[k]) or "the defaults"
        lines += ["", f"Combination most favourable to the paper (per choice the value with the most reproduced "
                  f"verdicts, one at a time): {diff}."]
    if not rep.sensitivity:
        return lines
    names = list(dict.fromkeys(r["variant"] for r in rep.sensitivity))
    lines += ["", "## Sensitivity of the verdicts to the choices", "",
              "R reproduced, P partly, N not reproduced. Columns: " +
              "; ".join(f"{i}: {n}" for i, n in enumerate(names)) + ". "
              "The Monte-Carlo claims are recomputed only for the road generator (the other choices move the "
              "currents of (d), (e), not the model checked there).", "",
              "| # | where | claim | " + " | ".join(str(i) for i in range(len(names))) + " | robustness |",
              "|---|---|---|" + "---|" * len(names) + "---|"]
    claims_ = {}
    for r in rep.sensitivity:
        claims_.setdefault(r["claim_id"], []).append(r)
    for cid, rs in claims_.items():
        lines.append(f"| {cid} | {rs[0]['where']} | {rs[0]['claim']} | " +
                     " | ".join(_CODE[r["verdict"]] for r in rs) + f" | {rs[0]['robustness']} |")
    lines += ["", "### Summary", "", *sensitivity_summary(rep.sensitivity)]
    return lines


def _why(rep: Reproduction) -> list[str]:
    lines = [f"- {t}" for t in findings(rep)]
    table = noise_share_table(rep)
    if table:
        lines += ["", "The measurement noise's share of the mean-square combined force, and design (d)'s currents "
                  "matched to all of it or to its road-driven share only:", "", *table]
    return lines


def counts_line(counts: dict[str, int]) -> str:
    """"13 reproduced, 16 partly, 9 not reproduced of 38 claims"."""
    return (f"{counts['reproduced']} reproduced, {counts['partly']} partly, {counts['not reproduced']} not "
            f"reproduced of {sum(counts.values())} claims")


def verdict_counts(cl: list[Claim]) -> dict[str, int]:
    """How many claims have each verdict."""
    return {v: sum(c.verdict == v for c in cl) for v in ("reproduced", "partly", "not reproduced")}


def summary_markdown(rep: Reproduction) -> list[str]:
    """The reproduction in short (the docs' page on the paper): the verdicts counted, which claims
    stand, depend on the choices or fall, and why they differ from the paper (Markdown lines)."""
    st = rep.settings
    lines = [f"Verdicts ({st.get('mode', 'custom')} mode, analysis at {_speed_list(rep.speeds)}, Monte-Carlo at "
             f"{_speed_list(rep.mc_speeds)}): {counts_line(verdict_counts(claims(rep)))}.", ""]
    if rep.sensitivity:
        lines += [f"- {t}" for t in sensitivity_summary(rep.sensitivity)] + [""]
    return lines + ["### Why the verdicts differ from the paper", "", *_why(rep)]


def _header(rep: Reproduction, counts: dict[str, int]) -> list[str]:
    st = rep.settings
    mode = st.get("mode", "custom")
    return [
        f"Mode: **{mode}** (`halfcar-gym reproduce{' --quick' if mode == 'quick' else ''}`). Analysis at "
        f"{', '.join(f'{v:g}' for v in rep.speeds)} m/s; Monte-Carlo of the nonlinear car at "
        f"{', '.join(f'{v:g}' for v in rep.mc_speeds)} m/s on {st['realizations']} random roads of "
        f"{st['duration']:g} s (after {st['transient']:g} s start-up), ISO 8608 class D road "
        f"(alpha_r = 0.45 rad/m, sigma^2 = 3e-4 m^2), seed {st['seed']}.",
        "",
        f"Verdicts: {counts_line(counts)}. A claim is *reproduced* when it holds at every speed judged, *partly* "
        "when at some speeds only (the reason names them), *not reproduced* when at none. The quick mode judges "
        "the same analysis speeds as the default; only the Monte-Carlo claims (linearization against "
        "simulation) can change with its fewer, shorter roads.",
    ]


def _md_to_html(lines: list[str]) -> str:
    """The few Markdown forms of :func:`choices_markdown` (headings, tables, paragraphs) as HTML."""
    out, in_table = [], False
    for line in lines:
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            if set("".join(cells)) <= set("-"):
                continue
            if not in_table:
                out.append("<table border=1 cellpadding=3>")
                in_table = True
            out.append("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in cells) + "</tr>")
            continue
        if in_table:
            out.append("</table>")
            in_table = False
        if line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            out.append(f"<h{level}>{html.escape(line.lstrip('#').strip())}</h{level}>")
        elif line:
            out.append(f"<p>{html.escape(line)}</p>")
    if in_table:
        out.append("</table>")
    return "\n".join(out)


def write_report(rep: Reproduction, out: str | os.PathLike, figures: list[Path]) -> tuple[Path, Path, Path]:
    """``report.md``, ``report.html`` (figures embedded), ``reproduction.json``,
    ``sensitivity.csv`` and ``paper_choices.md`` in ``out``."""
    out = Path(out)
    cl = claims(rep)
    units = ", ".join(f"{k} [{u}]" for k, u in METRIC_UNITS.items())
    counts = verdict_counts(cl)
    g = rep.gamma
    ch = rep.settings.get("choices", asdict(Choices()))
    head = _header(rep, counts)
    choice_md = choices_markdown(rep)
    md = [
        "# Reproduction of the paper's results (section 8)", "", *head, "",
        f"Schemes: {'; '.join(SCHEMES.values())}. Preview distance P_D = {rep.settings['preview_distance']:g} m "
        "(not printed in the paper); (b) has P_D = 0 and " +
        ("keeps the rear's wheelbase preview (Eq. 42 with t_p = 0)" if ch["rear_preview_at_zero"] else
         "no rear preview") + "; (c) adds the look-ahead. H-infinity bound Gamma = "
        f"{ch['margin']:g} Gamma_min (Gamma_min {g[:, 0].min():.3g}-{g[:, 0].max():.3g} over the speeds). "
        "Every other choice the paper leaves open is listed below with the alternatives judged.", "",
        "## What this means when you use the package", "", *[f"- {t}" for t in usage_notes(rep)], "",
        "## Why the verdicts differ from the paper", "", *_why(rep), "",
        "## Verdicts", "",
        "| where | paper's claim | verdict | reason |", "|---|---|---|---|",
        *[f"| {c.where} | {c.text} | **{c.verdict}** | {c.reason}. |" for c in cl], "",
        *choice_md, "",
        f"## rms responses ({units})", "",
        *_table(rep, [v for v in (5, 10, 15, 20) if np.min(np.abs(rep.speeds - v)) < 1.01]), "",
        "## MR currents of schemes (d) and (e) [A]", "",
        "| V [m/s] | (d) front | (d) rear | (e) front | (e) rear |", "|---|---|---|---|---|",
        *[f"| {v:g} | {rep.currents['d'][i, 0]:.3f} | {rep.currents['d'][i, 1]:.3f} | "
          f"{rep.currents['e'][i, 0]:.3f} | {rep.currents['e'][i, 1]:.3f} |" for i, v in enumerate(rep.speeds)],
        "", "## Figures", "", *[f"![{p.stem}]({p.name})" for p in figures], "",
    ]
    if rep.sensitivity:
        write_sensitivity_csv(rep.sensitivity, out / "sensitivity.csv")
    _write_text(out / "paper_choices.md", "\n".join(
        ["# The paper's unstated choices and the verdicts that hinge on them", "",
         "Generated by `halfcar-gym reproduce` (out/reproduce/paper_choices.md; per-variant reasons in "
         "sensitivity.csv).", "", *head, "", *choice_md, ""]))
    _write_text(out / "summary.md", "\n".join(summary_markdown(rep)) + "\n")
    md_path = out / "report.md"
    _write_text(md_path, "\n".join(md))
    body = ["<h1>Reproduction of the paper's results (section 8)</h1>",
            *[f"<p>{html.escape(t)}</p>" for t in (*head, md[2 + len(head) + 1]) if t],
            "<h2>What this means when you use the package</h2><ul>",
            *[f"<li>{html.escape(t)}</li>" for t in usage_notes(rep)],
            "</ul><h2>Why the verdicts differ from the paper</h2><ul>",
            *[f"<li>{html.escape(t.replace('**', ''))}</li>" for t in findings(rep)],
            "</ul>", _md_to_html(noise_share_table(rep)),
            "<h2>Verdicts</h2><table border=1 cellpadding=3><tr><th>where</th><th>paper's claim</th>"
            "<th>verdict</th><th>reason</th></tr>",
            *[f"<tr><td>{html.escape(c.where)}</td><td>{html.escape(c.text)}</td><td><b>{c.verdict}</b></td>"
              f"<td>{html.escape(c.reason)}.</td></tr>" for c in cl], "</table>", _md_to_html(choice_md)]
    mime = {".png": "image/png", ".svg": "image/svg+xml"}
    for p in figures:
        if p.suffix in mime:
            data = base64.b64encode(p.read_bytes()).decode()
            body.append(f'<figure><img src="data:{mime[p.suffix]};base64,{data}"><figcaption>{p.stem}</figcaption>'
                        "</figure>")
        else:                               # a PDF: linked beside the report
            body.append(f'<p><a href="{html.escape(p.name)}">{html.escape(p.stem)}</a></p>')
    html_path = out / "report.html"
    _write_text(html_path, "<!doctype html><html><head><meta charset='utf-8'><title>halfcar-gym reproduction"
                "</title></head><body>" + "\n".join(body) + "</body></html>")

    def plain(x):
        if isinstance(x, np.ndarray):
            return x.tolist()
        if isinstance(x, dict):
            return {k: plain(v) for k, v in x.items()}
        return x

    data = {k: plain(v) for k, v in rep.__dict__.items() if k not in ("psd", "road_psd")}
    data["claims"] = [asdict(c) for c in cl]
    data["sensitivity_summary"] = sensitivity_summary(rep.sensitivity) if rep.sensitivity else []
    json_path = out / "reproduction.json"
    _write_text(json_path, json.dumps(data))
    return md_path, html_path, json_path
