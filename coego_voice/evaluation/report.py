"""What a researcher reads: the figures per prompt x model, and which prompt to use.

`answers.csv` has every answer; `summary.md` the table; `report.html` the table, bar charts
(matplotlib) and each frame with its answers. The recommended prompt is the most often right
about the obstacle among those never wrong about where it is, the faster one on a tie.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import math
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

COLUMNS = ["prompt", "model", "describer", "frame", "true_label", "true_side", "true_band",
           "true_distance_m", "triggered", "measured_distance_m", "measured_side",
           "measured_band", "prompt_text", "answer", "error", "named", "label_ok", "similarity",
           "claimed_side", "side_agrees", "side_matches_truth", "claimed_distance_m",
           "claimed_band", "wrong_position", "invented_position", "empty_or_refusal", "words",
           "spoken", "spoken_words", "spoken_s", "preprocess_ms", "generate_ms", "total_ms"]
SUMMARY = [("prompt", "prompt"), ("model", "model"), ("describer", "describer"),
           ("frames", "frames"), ("triggered", "triggered"),
           ("label_accuracy", "label acc."), ("similarity", "similarity"),
           ("side_agreement", "side vs geometry"), ("side_claims", "side claims"),
           ("side_vs_truth", "side vs truth"), ("wrong_position_rate", "wrong pos."),
           ("invented_position_rate", "invented pos."), ("empty_or_refusal_rate", "empty/refusal"),
           ("words_mean", "words"), ("spoken_words_mean", "spoken words"),
           ("spoken_s_mean", "spoken s"), ("preprocess_ms_p50", "pre p50 ms"),
           ("preprocess_ms_p95", "pre p95"), ("generate_ms_p50", "gen p50 ms"),
           ("generate_ms_p95", "gen p95"), ("total_ms_p50", "total p50 ms"),
           ("total_ms_p95", "total p95")]


def _mean(values) -> float | None:
    values = [float(v) for v in values if v is not None and not _nan(v)]
    return round(sum(values) / len(values), 4) if values else None


def _nan(v) -> bool:
    return isinstance(v, float) and math.isnan(v)


def _pct(values, q: float) -> float | None:
    values = [float(v) for v in values if v is not None and not _nan(v)]
    return round(float(np.percentile(values, q)), 3) if values else None


def summarize(rows: list[dict]) -> list[dict]:
    """One dict per (prompt, model): rates over triggered frames, latency percentiles."""
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        groups[(r["prompt"], r["model"], r["describer"])].append(r)
    out = []
    for (prompt, model, describer), rs in groups.items():
        t = [r for r in rs if r["triggered"]]
        sided = [r for r in t if r.get("side_agrees") is not None]
        s = {"prompt": prompt, "model": model, "describer": describer, "frames": len(rs),
             "triggered": len(t),
             "label_accuracy": _mean([r["label_ok"] for r in t]),
             "similarity": _mean([r.get("similarity") for r in t]),
             "side_agreement": _mean([r["side_agrees"] for r in sided]),
             "side_claims": len(sided),
             "side_vs_truth": _mean([r["side_matches_truth"] for r in sided]),
             "wrong_position_rate": _mean([r["wrong_position"] for r in t]),
             "invented_position_rate": _mean([r["invented_position"] for r in t]),
             "empty_or_refusal_rate": _mean([r["empty_or_refusal"] for r in t]),
             "words_mean": _mean([r["words"] for r in t]),
             "spoken_words_mean": _mean([r["spoken_words"] for r in t]),
             "spoken_s_mean": _mean([r["spoken_s"] for r in t])}
        for col in ("preprocess_ms", "generate_ms", "total_ms"):
            s[f"{col}_p50"] = _pct([r.get(col) for r in t], 50)
            s[f"{col}_p95"] = _pct([r.get(col) for r in t], 95)
        out.append(s)
    return out


def recommend(summary: list[dict]) -> dict | None:
    """Never wrong about where, then most often right about what (at least once), then the
    fastest, the shortest."""
    safe = [s for s in summary if s["triggered"] and not s["wrong_position_rate"]
            and s["label_accuracy"]]
    if not safe:
        return None
    return min(safe, key=lambda s: (-(s["label_accuracy"] or 0), s["total_ms_p50"] or 0,
                                    s["words_mean"] or 0))


def _fmt(v) -> str:
    if v is None or _nan(v):
        return "-"
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
    return str(v)


def markdown(summary: list[dict], set_name: str, notes: list[str]) -> str:
    head = [title for _, title in SUMMARY]
    lines = [f"# Prompt evaluation on `{set_name}`", "",
             "Rates are over the frames where the sentinel triggered; side agreement over the "
             "answers that claim a side. Latencies in ms.", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in summary:
        lines.append("| " + " | ".join(_fmt(s[key]) for key, _ in SUMMARY) + " |")
    best = recommend(summary)
    lines += ["", "**Recommended**: " + (
        f"`{best['prompt']}` with `{best['model']}` (label accuracy "
        f"{_fmt(best['label_accuracy'])}, no wrong position, total p50 "
        f"{_fmt(best['total_ms_p50'])} ms)" if best else
        "none: no prompt named the obstacle right at least once without ever being wrong "
        "about where it is")]
    lines += [""] + [f"- {n}" for n in notes]
    return "\n".join(lines) + "\n"


def write_csv(path: Path, rows: list[dict]) -> None:
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, COLUMNS, extrasaction="ignore")
        writer.writeheader()
        for r in rows:
            writer.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in COLUMNS})


def _png(fig) -> str:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode()


def charts(summary: list[dict]) -> list[str]:
    """Bar charts, base64 PNG: what is right, how fast, how long, how often wrong."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [f"{s['prompt']}\n{s['model']}" for s in summary]
    x = np.arange(len(summary))
    out = []
    for title, keys in (("label accuracy", ["label_accuracy"]),
                        ("total latency p50 / p95 (ms)", ["total_ms_p50", "total_ms_p95"]),
                        ("words (answer, spoken)", ["words_mean", "spoken_words_mean"]),
                        ("position errors (rate)", ["wrong_position_rate",
                                                    "invented_position_rate"])):
        fig, ax = plt.subplots(figsize=(max(4.0, 1.2 * len(summary) + 1.5), 3.0))
        width = 0.8 / len(keys)
        for i, key in enumerate(keys):
            ax.bar(x + i * width, [s[key] or 0 for s in summary], width, label=key)
        ax.set_xticks(x + width * (len(keys) - 1) / 2, names, fontsize=7)
        ax.set_title(title)
        if len(keys) > 1:
            ax.legend(fontsize=7)
        out.append(_png(fig))
    return out


def _thumb(rgb: np.ndarray, width: int = 200) -> str:
    h = max(1, int(rgb.shape[0] * width / rgb.shape[1]))
    small = cv2.resize(rgb, (width, h), interpolation=cv2.INTER_AREA)
    ok, jpg = cv2.imencode(".jpg", cv2.cvtColor(small, cv2.COLOR_RGB2BGR))
    return base64.b64encode(jpg.tobytes()).decode() if ok else ""


def _where(row: dict) -> str:
    if not row.get("triggered"):
        return "no trigger"
    return f"{row['measured_distance_m']} m, {row['measured_side']}, {row['measured_band']}"


def html_report(summary: list[dict], rows: list[dict], eval_set, notes: list[str]) -> str:
    e = html.escape
    parts = [f"<!doctype html><meta charset=utf-8><title>Prompt evaluation: {e(eval_set.name)}"
             "</title><style>body{font-family:sans-serif;margin:1.5em}table{border-collapse:"
             "collapse;font-size:12px}td,th{border:1px solid #ccc;padding:3px 6px}"
             ".bad{color:#b00}.ok{color:#070}</style>",
             f"<h1>Prompt evaluation on {e(eval_set.name)}</h1>",
             "<table><tr>" + "".join(f"<th>{e(t)}</th>" for _, t in SUMMARY) + "</tr>"]
    for s in summary:
        parts.append("<tr>" + "".join(f"<td>{e(_fmt(s[k]))}</td>" for k, _ in SUMMARY) +
                     "</tr>")
    parts.append("</table>")
    best = recommend(summary)
    parts.append(f"<p><b>Recommended:</b> {e(best['prompt'] + ' with ' + best['model'])}</p>"
                 if best else "<p><b>Recommended:</b> none (no prompt named the obstacle "
                              "right without being wrong about where it is)</p>")
    parts += [f"<p>{e(n)}</p>" for n in notes]
    parts += [f'<img src="data:image/png;base64,{c}">' for c in charts(summary)]
    parts.append("<h2>Frames</h2>")
    by_frame: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        by_frame[r["frame"]].append(r)
    for frame in eval_set.frames:
        t = frame.label
        rs = by_frame.get(frame.frame_id, [])
        measured = rs[0] if rs else {}
        parts.append(f'<h3>{e(frame.frame_id)}: {e(t.label)}, {e(t.side)}, {e(t.band)}, '
                     f'{t.distance_m:.2f} m</h3><img src="data:image/jpeg;base64,'
                     f'{_thumb(frame.color())}"><p>sentinel: {e(_where(measured))}</p>')
        parts.append("<table><tr><th>prompt</th><th>model</th><th>answer</th><th>spoken</th>"
                     "<th>label</th><th>position</th><th>ms</th></tr>")
        for r in rs:
            if not r["triggered"]:
                continue
            pos_bad = r["wrong_position"] or r["invented_position"]
            parts.append(
                f"<tr><td>{e(r['prompt'])}</td><td>{e(r['model'])}</td>"
                f"<td>{e(r['answer'] or r['error'] or '(empty)')}</td><td>{e(r['spoken'])}</td>"
                f"<td class={'ok' if r['label_ok'] else 'bad'}>"
                f"{'right' if r['label_ok'] else 'wrong'}</td>"
                f"<td class={'bad' if pos_bad else 'ok'}>{'wrong' if pos_bad else 'ok'}</td>"
                f"<td>{_fmt(r['total_ms'])}</td></tr>")
        parts.append("</table>")
    return "\n".join(parts)
