"""From rows to the paper's numbers and tables.

Per (suite, configuration), as in the paper: success rate SR = solved / problems, where a
problem is solved only by a valid plan within the timeout; mean planning time over the solved
problems; mean plan length over the solved problems. The median time, objects per stage and the
failure classes are reported beside them.

Tables (Markdown):

* ``main`` — the paper's Table "main": for each task, Manual vs LLM rules (``flax-manual`` vs
  ``llm-flax`` unless another pair is asked for), SR, ΔSR = SR(LLM) − SR(Manual), time and length,
  the better value of each pair in bold, and an average row. A configuration's average time and
  length skip the tasks where it solved nothing, marked †, as the paper does.
* ``baselines`` — the paper's Table "baselines": every configuration per task (Pure FD / PLOI /
  Manual / LLM-Flax, and any others run), best SR and best time in bold.
* ``detail`` — everything per (task, configuration).
* ``common`` — times on the problems *every* configuration shown solved: the median per
  configuration, the ratio of medians to the reference configuration (the first one), and the
  geometric mean of the per-problem ratios; means over different solved sets compare nothing.
* ``wins`` — per task, each configuration against each peer, problem by problem: a win is a
  problem it solved and the peer did not, or solved more than 10 % faster (``W–T–L``).
* ``provenance`` — per configuration, the code and the rule artifact and model its rows
  measured (by content); a task whose rows mix them is flagged.
"""

from __future__ import annotations

import json
import math
import statistics
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..errors import BenchError

COST_FIELDS = ("attempts", "ground_operators", "translate_seconds", "search_seconds")
STAGE_FIELDS = ("step1_objects", "step2_objects", "step3_objects", "fallback_objects", "ploi_objects",
                "recovery_objects")


@dataclass(frozen=True)
class Summary:
    suite: str
    label: str
    config: str
    config_label: str
    n: int
    solved: int
    mean_seconds: float | None   # over solved problems
    median_seconds: float | None
    mean_length: float | None
    statuses: dict[str, int] = field(default_factory=dict)
    #: per stage, the mean share of the problem's objects its last attempt kept (over the problems
    #: that reached the stage, each against its own total)
    stages: dict[str, float] = field(default_factory=dict)
    total_objects: float | None = None
    llm_share: float | None = None  # mean LLM seconds / timeout
    peak_rss_mb: float | None = None
    #: means per run of what the sub-task planner calls cost (over the runs that report them)
    costs: dict[str, float] = field(default_factory=dict)

    @property
    def sr(self) -> float:
        return self.solved / self.n if self.n else float("nan")

    def to_json(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["sr"] = self.sr
        return d


def _num(v: Any) -> float | None:
    if v in (None, "", "-"):
        return None
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return None if math.isnan(x) else x


def _mean(xs: Sequence[float]) -> float | None:
    return statistics.fmean(xs) if xs else None


def summarize(rows: Iterable[dict[str, Any]]) -> list[Summary]:
    """One :class:`Summary` per (suite, configuration), in the order they first appear."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["suite"], r["config"]), []).append(r)
    out = []
    for (suite, config), rs in groups.items():
        ok = [r for r in rs if r.get("solved") in (True, "True", "true", 1)]
        secs = [float(r["seconds"]) for r in ok]
        lens = [float(r["plan_length"]) for r in ok if _num(r.get("plan_length")) is not None]
        statuses: dict[str, int] = {}
        for r in rs:
            statuses[str(r.get("status"))] = statuses.get(str(r.get("status")), 0) + 1
        stages = {}
        for k in STAGE_FIELDS:
            vals = [_num(r.get(k)) / _num(r.get("total_objects")) for r in rs
                    if _num(r.get(k)) is not None and _num(r.get("total_objects"))]
            if vals:
                stages[k.removesuffix("_objects")] = statistics.fmean(vals)
        llm = [(_num(r.get("llm_seconds")) or 0.0) / float(r["timeout"]) for r in rs if float(r["timeout"]) > 0]
        totals = [_num(r.get("total_objects")) for r in rs if _num(r.get("total_objects")) is not None]
        rss = [_num(r.get("max_rss_mb")) for r in rs if _num(r.get("max_rss_mb")) is not None]
        costs = {}
        for k in COST_FIELDS:
            vals = [_num(r.get(k)) for r in rs if _num(r.get(k)) is not None]
            if vals:
                costs[k] = statistics.fmean(vals)
        out.append(Summary(suite, rs[0].get("suite_label") or suite, config, rs[0].get("config_label") or config,
                           len(rs), len(ok), _mean(secs), statistics.median(secs) if secs else None,
                           _mean(lens), statuses, stages, _mean(totals), _mean(llm) if any(llm) else None,
                           max(rss) if rss else None, costs))
    return out


def _f(x: float | None, digits: int = 3) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def _bold(text: str, on: bool) -> str:
    return f"**{text}**" if on and text != "—" else text


def _index(summaries: Sequence[Summary]):
    by = {(s.suite, s.config): s for s in summaries}
    suites = list(dict.fromkeys(s.suite for s in summaries))
    configs = list(dict.fromkeys(s.config for s in summaries))
    labels = {s.suite: s.label for s in summaries}
    return by, suites, configs, labels


def delta(sr_new: float, sr_old: float) -> str:
    d = sr_new - sr_old
    return "±0.000" if abs(d) < 5e-4 else f"{d:+.3f}"


def main_table(summaries: Sequence[Summary], manual: str = "flax-manual", llm: str = "llm-flax") -> str:
    """The paper's Table "main" (Manual vs LLM rules with ΔSR); empty if either configuration is missing."""
    by, suites, _, labels = _index(summaries)
    suites = [s for s in suites if (s, manual) in by and (s, llm) in by]
    if not suites:
        return ""
    lines = ["| Task | Rules | SR | ΔSR | Time (s) | Len |", "|---|---|---|---|---|---|"]
    for suite in suites:
        a, b = by[(suite, manual)], by[(suite, llm)]
        lines += _pair_rows(labels[suite], a, b)
    # averages over tasks; time and length over the tasks a configuration solved something in
    avg = {}
    for c in (manual, llm):
        ss = [by[(s, c)] for s in suites]
        solved = [s for s in ss if s.mean_seconds is not None]
        avg[c] = (ss[0].config_label, statistics.fmean(s.sr for s in ss), _mean([s.mean_seconds for s in solved]),
                  _mean([s.mean_length for s in solved]), [s.label for s in ss if s.mean_seconds is None])
    sra, srb = avg[manual][1], avg[llm][1]
    for i, c in enumerate((manual, llm)):
        label, sr, t, ln, skipped = avg[c]
        dag = "†" if skipped else ""
        lines.append(f"| {f'Average ({len(suites)} tasks)' if i == 0 else ''} | {label} | "
                     f"{_bold(f'{sr:.3f}', sr >= (srb if i == 0 else sra))} | {delta(srb, sra) if i == 0 else ''} | "
                     f"{_f(t)}{dag} | {_f(ln, 1)}{dag} |")
    notes = [f"† {avg[c][0]}'s average time and length exclude {', '.join(avg[c][4])} (no solved problems)."
             for c in (manual, llm) if avg[c][4]]
    return "\n".join(lines + ([""] + notes if notes else [])) + "\n"


def _pair_rows(label: str, a: Summary, b: Summary) -> list[str]:
    better_sr = (a.sr >= b.sr, b.sr >= a.sr)
    ta, tb = a.mean_seconds, b.mean_seconds
    better_t = ((ta is not None and (tb is None or ta <= tb)), (tb is not None and (ta is None or tb <= ta)))
    first = (f"| {label} | {a.config_label} | {_bold(f'{a.sr:.3f}', better_sr[0])} | {delta(b.sr, a.sr)} | "
             f"{_bold(_f(ta), better_t[0])} | {_f(a.mean_length, 1)} |")
    second = (f"| | {b.config_label} | {_bold(f'{b.sr:.3f}', better_sr[1])} | | "
              f"{_bold(_f(tb), better_t[1])} | {_f(b.mean_length, 1)} |")
    return [first, second]


def baselines_table(summaries: Sequence[Summary], order: Sequence[str] | None = None) -> str:
    """The paper's Table "baselines": every configuration per task, best SR and best time in bold."""
    by, suites, configs, labels = _index(summaries)
    configs = [c for c in (order or configs) if any((s, c) in by for s in suites)]
    lines = ["| Task | Config | SR | Time (s) | Len |", "|---|---|---|---|---|"]
    for suite in suites:
        ss = [by[(suite, c)] for c in configs if (suite, c) in by]
        best_sr = max(s.sr for s in ss)
        times = [s.mean_seconds for s in ss if s.mean_seconds is not None]
        best_t = min(times) if times else None
        for i, s in enumerate(ss):
            lines.append(f"| {labels[suite] if i == 0 else ''} | {s.config_label} | "
                         f"{_bold(f'{s.sr:.3f}', s.sr == best_sr)} | "
                         f"{_bold(_f(s.mean_seconds), s.mean_seconds is not None and s.mean_seconds == best_t)} | "
                         f"{_f(s.mean_length, 1)} |")
    return "\n".join(lines) + "\n"


def detail_table(summaries: Sequence[Summary]) -> str:
    lines = [("| Task | Config | SR (solved/n) | mean s (solved) | median s | Len | objects kept per stage (last attempt) "
              "| LLM share of T | peak MB | outcomes |"), "|---|---|---|---|---|---|---|---|---|---|"]
    for s in summaries:
        stages = ", ".join(f"{k} {v:.0%}" for k, v in s.stages.items()) or "—"
        if s.total_objects is not None:
            stages += f" (of {s.total_objects:.0f} objects)"
        outcomes = ", ".join(f"{k} {v}" for k, v in sorted(s.statuses.items()))
        lines.append(f"| {s.label} | {s.config_label} | {s.sr:.2f} ({s.solved}/{s.n}) | {_f(s.mean_seconds, 2)} | "
                     f"{_f(s.median_seconds, 2)} | {_f(s.mean_length, 1)} | {stages} | "
                     f"{'—' if s.llm_share is None else f'{s.llm_share:.0%}'} | {_f(s.peak_rss_mb, 0)} | {outcomes} |")
    return "\n".join(lines) + "\n"


def cost_table(summaries: Sequence[Summary]) -> str:
    """Where the time went: planner calls per run, ground operators, translator and search seconds
    (means per run over all runs, solved or not); empty when no configuration reports them."""
    rows = [s for s in summaries if s.costs]
    if not rows:
        return ""
    lines = ["| Task | Config | planner calls | ground operators | translate s | search s |", "|---|---|---|---|---|---|"]
    for s in rows:
        c = s.costs
        lines.append(f"| {s.label} | {s.config_label} | {_f(c.get('attempts'), 1)} | "
                     f"{_f(c.get('ground_operators'), 0)} | {_f(c.get('translate_seconds'), 2)} | "
                     f"{_f(c.get('search_seconds'), 2)} |")
    return "\n".join(lines) + "\n"


#: the order stages are shown in (others follow in the order met)
STAGE_ORDER = ("pure", "scoring", "step1", "recovery", "step2", "step3", "fallback", "ploi", "parallel")


def _stage_costs(row: dict[str, Any]) -> dict[str, dict[str, float]]:
    """A row's per-stage costs (a dict in rows.jsonl, JSON text in rows.csv; {} when absent)."""
    value = row.get("stage_costs")
    if isinstance(value, str):
        try:
            value = json.loads(value) if value else {}
        except ValueError as exc:
            raise BenchError(f"stage_costs of the row {row.get('suite')}/{row.get('problem')}/{row.get('config')} "
                             f"is not JSON: {value[:80]!r} ({exc})") from exc
    return value if isinstance(value, dict) else {}


def stage_cost_table(rows: Sequence[dict[str, Any]], order: Sequence[str] | None = None) -> str:
    """Per task, configuration and stage: planner calls, ground operators, translator and search
    seconds, means per run over all the configuration's runs on the task (a run that never reached
    a stage counts 0 for it); empty when no row reports them."""
    configs = _configs(rows, order)
    labels = {r["config"]: r.get("config_label") or r["config"] for r in rows}
    lines = []
    for suite, per in _by_problem(rows).items():
        here = [c for c in configs if c in per]
        label = next(iter(per[here[0]].values())).get("suite_label") or suite
        for c in here:
            runs = [_stage_costs(r) for r in per[c].values()]
            stages = list(dict.fromkeys(st for run in runs for st in run))
            stages.sort(key=lambda st: STAGE_ORDER.index(st) if st in STAGE_ORDER else len(STAGE_ORDER))
            for i, st in enumerate(stages):
                mean = {k: statistics.fmean(run.get(st, {}).get(k, 0.0) for run in runs)
                        for k in ("calls", "ground_operators", "translate_seconds", "search_seconds")}
                task = label if i == 0 and c == here[0] else ""  # each name once, as in the other tables
                lines.append(f"| {task} | {labels[c] if i == 0 else ''} | {st} | {mean['calls']:.1f} | "
                             f"{mean['ground_operators']:.0f} | {mean['translate_seconds']:.2f} | "
                             f"{mean['search_seconds']:.2f} |")
    if not lines:
        return ""
    head = ["| Task | Config | stage | planner calls | ground operators | translate s | search s |",
            "|---|---|---|---|---|---|---|"]
    return "\n".join(head + lines) + "\n"


#: a time within this factor of the other counts as a tie in the win/loss count
TIE = 1.1


def _solved(r: dict[str, Any]) -> bool:
    return r.get("solved") in (True, "True", "true", 1)


def _by_problem(rows: Iterable[dict[str, Any]]) -> dict[str, dict[str, dict[str, dict]]]:
    """suite -> config -> problem -> row."""
    out: dict[str, dict[str, dict[str, dict]]] = {}
    for r in rows:
        out.setdefault(r["suite"], {}).setdefault(r["config"], {})[str(r["problem"])] = r
    return out


def _configs(rows: Sequence[dict[str, Any]], order: Sequence[str] | None) -> list[str]:
    seen = list(dict.fromkeys(r["config"] for r in rows))
    return [c for c in (order or seen) if c in seen] + [c for c in seen if order and c not in order]


def common_table(rows: Sequence[dict[str, Any]], order: Sequence[str] | None = None) -> str:
    """Times on the problems solved by every configuration of the task (see the module docstring)."""
    configs = _configs(rows, order)
    if len(configs) < 2:
        return ""
    ref = configs[0]
    labels = {r["config"]: r.get("config_label") or r["config"] for r in rows}
    lines = [f"| Task | common solved | Config | median s | ratio of medians to {labels[ref]} | "
             f"geo. mean of per-problem ratios |", "|---|---|---|---|---|---|"]
    for suite, per in _by_problem(rows).items():
        here = [c for c in configs if c in per]
        if ref not in here or len(here) < 2:
            continue
        problems = set.intersection(*({p for p, r in per[c].items() if _solved(r)} for c in here))
        label = next(iter(per[ref].values())).get("suite_label") or suite
        if not problems:
            lines.append(f"| {label} | 0 | — | — | — | — |")
            continue
        base = {p: max(float(per[ref][p]["seconds"]), 1e-3) for p in problems}
        ref_median = statistics.median(base.values())
        for i, c in enumerate(here):
            t = {p: max(float(per[c][p]["seconds"]), 1e-3) for p in problems}
            med = statistics.median(t.values())
            geo = math.exp(statistics.fmean(math.log(t[p] / base[p]) for p in problems))
            lines.append(f"| {label if i == 0 else ''} | {len(problems) if i == 0 else ''} | {labels[c]} | {med:.3f} | "
                         f"{med / ref_median:.2f} | {geo:.2f} |")
    return "\n".join(lines) + "\n" if len(lines) > 2 else ""


def _versus(a: dict | None, b: dict | None) -> int:
    """+1 if ``a`` beats ``b`` on a problem, -1 if it loses, 0 for a tie (see :data:`TIE`)."""
    sa, sb = bool(a) and _solved(a), bool(b) and _solved(b)
    if sa != sb:
        return 1 if sa else -1
    if not sa:
        return 0
    ta, tb = max(float(a["seconds"]), 1e-3), max(float(b["seconds"]), 1e-3)
    return 1 if ta * TIE < tb else -1 if tb * TIE < ta else 0


def wins_table(rows: Sequence[dict[str, Any]], order: Sequence[str] | None = None) -> str:
    """Per task, W–T–L of each configuration against each peer, problem by problem."""
    configs = _configs(rows, order)
    if len(configs) < 2:
        return ""
    labels = {r["config"]: r.get("config_label") or r["config"] for r in rows}
    lines = ["| Task | Config | " + " | ".join(f"vs {labels[c]}" for c in configs) + " |",
             "|---|---|" + "---|" * len(configs)]
    for suite, per in _by_problem(rows).items():
        problems = sorted(set().union(*(per[c].keys() for c in per)))
        label = next(iter(next(iter(per.values())).values())).get("suite_label") or suite
        for i, a in enumerate(c for c in configs if c in per):
            cells = []
            for b in configs:
                if b == a or b not in per:
                    cells.append("")
                    continue
                v = [_versus(per[a].get(p), per[b].get(p)) for p in problems]
                cells.append(f"{v.count(1)}–{v.count(0)}–{v.count(-1)}")
            lines.append(f"| {label if i == 0 else ''} | {labels[a]} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def provenance_table(rows: Sequence[dict[str, Any]]) -> tuple[str, list[str]]:
    """(table, warnings): per configuration the code and artifacts its rows measured; a warning
    for every task where one configuration's rows mix several."""
    per: dict[str, dict[str, set]] = {}
    mixed = []
    cells: dict[tuple[str, str], set] = {}
    for r in rows:
        content = r.get("content") or {}
        what = (r.get("code_version") or content.get("code") or "?", content.get("rules", "-"),
                content.get("model", "-"))
        d = per.setdefault(r["config"], {"code": set(), "rules": set(), "model": set(), "commit": set()})
        d["code"].add(what[0])
        d["rules"].add(what[1])
        d["model"].add(what[2])
        d["commit"].add(r.get("commit") or "-")
        cells.setdefault((r["suite"], r["config"]), set()).add(what)
    for (suite, config), whats in cells.items():
        if len(whats) > 1:
            mixed.append(f"**Mixed rows:** {config} on {suite} has rows of {len(whats)} different code versions or "
                         f"artifacts; its numbers do not describe one system.")
    lines = ["| Config | code (source digest) | commit | rules | model |", "|---|---|---|---|---|"]
    for c, d in per.items():
        lines.append(f"| {c} | {', '.join(sorted(d['code']))} | {', '.join(sorted(d['commit']))} | "
                     f"{', '.join(sorted(d['rules']))} | {', '.join(sorted(d['model']))} |")
    return "\n".join(lines) + "\n", mixed


def report(rows: Sequence[dict[str, Any]], order: Sequence[str] | None = None, header: str = "",
           pair: tuple[str, str] = ("flax-manual", "llm-flax")) -> str:
    """The Markdown report: header, Table main (if both configurations ran), baselines, common
    solved, wins, detail, costs, provenance."""
    summaries = summarize(rows)
    if order:
        rank = {c: i for i, c in enumerate(order)}
        suites = {suite: i for i, suite in enumerate(dict.fromkeys(r["suite"] for r in rows))}
        summaries.sort(key=lambda s: (suites[s.suite], rank.get(s.config, len(rank))))
    provenance, mixed = provenance_table(rows)
    parts = [header] if header else []
    parts += mixed + ([""] if mixed else [])
    main = main_table(summaries, *pair)
    if main:
        parts += ["## Table main: manual vs LLM rules", "", main]
    parts += ["## Table baselines", "", baselines_table(summaries, order)]
    common = common_table(rows, order)
    if common:
        parts += ["## Times on the problems every configuration solved", "", common]
    wins = wins_table(rows, order)
    if wins:
        parts += [f"## Wins, ties and losses per problem (W–T–L; a tie is within {TIE:g}× in time)", "", wins]
    parts += ["## Detail", "", detail_table(summaries)]
    costs = cost_table(summaries)
    if costs:
        parts += ["## Cost: what the planner calls cost (means per run)", "", costs]
    per_stage = stage_cost_table(rows, order)
    if per_stage:
        parts += ["## Cost per stage (means per run)", "", per_stage]
    parts += ["## Provenance: what the rows measured", "", provenance]
    return "\n".join(parts)
