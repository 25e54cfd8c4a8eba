"""Results of the simulated study: per-condition summary (mean +- std, as the paper's table),
CSV / JSON / Markdown, a top-down plot per trial and a figure comparing conditions.

matplotlib is imported inside the plotting functions only (Agg back-end, no display).

Example:
    >>> rows = [{"condition": "coego", "user_collisions": 1, "completion_s": 40.0},
    ...         {"condition": "coego", "user_collisions": 3, "completion_s": 50.0}]
    >>> summarize(rows)["coego"]["user_collisions_mean"]
    2.0
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from coego_nav.sim.scene import PALETTE, PERSON_ONLY, Box, Cylinder, Scene

FIGURES = ("user_collisions", "head_collisions", "chest_collisions", "robot_collisions",
           "wall_contacts", "completion_s", "stopped_s", "overrides", "min_clearance_user",
           "messages", "words", "airtime_fraction", "earcon_count", "speech_words_per_min",
           "speech_messages_per_min", "safety_cues_cut", "contradictions")


def summarize(rows: list[dict]) -> dict:
    """{condition: {trials, <figure>_mean, <figure>_std, completed_rate}} over the rows."""
    out: dict[str, dict] = {}
    for cond in dict.fromkeys(r["condition"] for r in rows):
        group = [r for r in rows if r["condition"] == cond]
        entry: dict = {"trials": len(group)}
        for name in FIGURES:
            values = [float(r[name]) for r in group if name in r and r[name] is not None
                      and math.isfinite(float(r[name]))]
            if values:
                entry[f"{name}_mean"] = round(float(np.mean(values)), 3)
                entry[f"{name}_std"] = round(float(np.std(values, ddof=1)) if len(values) > 1
                                             else 0.0, 3)
        if group and "completed" in group[0]:
            entry["completed_rate"] = round(sum(bool(r["completed"]) for r in group)
                                            / len(group), 3)
        near = sum(int(r.get("hazards_near", 0)) for r in group)
        if near:  # pooled over the trials: of every body-height hazard the user came near
            entry["warned_in_time_rate"] = round(
                sum(int(r.get("hazards_warned", 0)) for r in group) / near, 3)
            entry["hazards_near"] = near
        out[cond] = entry
    return out


def markdown_table(summary: dict) -> str:
    """The paper's table, one row per condition."""
    head = ("| condition | trials | user collisions | head | robot collisions | completion (s) "
            "| stopped (s) | completed |\n|---|---|---|---|---|---|---|---|")
    lines = [head]
    for cond, s in summary.items():
        def pm(name):
            return f"{s.get(name + '_mean', float('nan')):.2f} ± {s.get(name + '_std', 0):.2f}"
        lines.append(f"| {cond} | {s['trials']} | {pm('user_collisions')} | "
                     f"{s.get('head_collisions_mean', 0):.2f} | {pm('robot_collisions')} | "
                     f"{pm('completion_s')} | {s.get('stopped_s_mean', 0):.1f} | "
                     f"{100 * s.get('completed_rate', 0):.0f}% |")
    if not any("airtime_fraction_mean" in s for s in summary.values()):
        return "\n".join(lines)
    lines += ["", "| condition | airtime | words/min | messages/min | earcons | safety cues cut "
              "| contradictions | warned in time |", "|---|---|---|---|---|---|---|---|"]
    for cond, s in summary.items():
        warned = s.get("warned_in_time_rate")
        warned_text = "-" if warned is None else f"{warned:.2f} of {s['hazards_near']}"
        lines.append(f"| {cond} | {s.get('airtime_fraction_mean', 0):.3f} | "
                     f"{s.get('speech_words_per_min_mean', 0):.1f} | "
                     f"{s.get('speech_messages_per_min_mean', 0):.1f} | "
                     f"{s.get('earcon_count_mean', 0):.1f} | "
                     f"{s.get('safety_cues_cut_mean', 0):.2f} | "
                     f"{s.get('contradictions_mean', 0):.2f} | {warned_text} |")
    return "\n".join(lines)


def write_results(out: Path, rows: list[dict], summary: dict) -> dict[str, Path]:
    """trials.csv, trials.json, summary.json, summary.md under `out`."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {"csv": out / "trials.csv", "json": out / "trials.json",
             "summary": out / "summary.json", "markdown": out / "summary.md"}
    with paths["csv"].open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        writer.writeheader()
        writer.writerows(rows)
    paths["json"].write_text(json.dumps(rows, indent=1))
    paths["summary"].write_text(json.dumps(summary, indent=1))
    paths["markdown"].write_text(markdown_table(summary) + "\n")
    return paths


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_trial(result, path: Path) -> Path:
    """Top-down view: obstacles (person-only ones hatched), the robot's path coloured by the
    arbiter's source, the user's path, contacts, and where narration was spoken."""
    plt = _pyplot()
    from matplotlib.patches import Circle, Polygon

    scene = Scene.from_dict(result.scene)
    fig, ax = plt.subplots(figsize=(11, 3.2), dpi=110)
    for s in scene.solids:
        color = np.array(PALETTE.get(s.label, (128, 128, 128))) / 255
        hatch = "//" if s.label in PERSON_ONLY else None
        if isinstance(s, Cylinder):
            ax.add_patch(Circle((s.x, s.y), s.radius, facecolor=color, edgecolor="k",
                                hatch=hatch, alpha=0.8, lw=0.5))
        elif isinstance(s, Box):
            ax.add_patch(Polygon(s.corners()[[0, 2, 6, 4], :2], closed=True, facecolor=color,
                                 edgecolor="k", hatch=hatch, alpha=0.8, lw=0.5))
        if s.label != "wall":
            lo = s.corners().min(axis=0)
            ax.text(float(lo[0]), float(lo[1]) - 0.12, s.name or s.label, fontsize=6)
    trace = np.array([(t, rx, ry, ux, uy) for t, rx, ry, _, ux, uy, _ in result.trace]) \
        if result.trace else np.zeros((0, 5))
    if len(trace):
        sources = [src for *_, src in result.trace]
        colors = {"apf": "tab:blue", "phone": "tab:red", "stop": "k", "idle": "grey",
                  "estop": "k"}
        for src in set(sources):
            sel = np.array([s == src for s in sources])
            ax.scatter(trace[sel, 1], trace[sel, 2], s=2, color=colors.get(src, "m"),
                       label=f"robot ({src})")
        ax.plot(trace[:, 3], trace[:, 4], color="tab:green", lw=1, label="user")
    for c in result.collisions:
        if c["label"] == "wall":
            continue
        ax.scatter([c["x"]], [c["y"]], marker="x", s=60, color="red" if c["body"] == "user"
                   else "black", zorder=5)
    for t, x, y, text in result.spoken:
        ax.scatter([x], [y], marker="o", s=14, facecolors="none", edgecolors="orange", zorder=4)
    ax.set_aspect("equal")
    ax.set_xlim(-0.7, max(13.0, scene.goal[0] + 1))
    ax.set_ylim(-1.4, 1.4)
    ax.set_title(f"{result.condition}, seed {result.seed}: user collisions "
                 f"{result.user_collisions} (head {result.head_collisions}), robot "
                 f"{result.robot_collisions}, {result.completion_s:.1f} s"
                 f"{'' if result.completed else ' (timed out)'}", fontsize=8)
    ax.legend(fontsize=6, loc="upper right", markerscale=3, ncol=5)
    ax.tick_params(labelsize=6)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_summary(summary: dict, path: Path) -> Path:
    """Bars (mean +- std) of user collisions, head collisions and completion time."""
    plt = _pyplot()
    conds = list(summary)
    fig, axes = plt.subplots(1, 3, figsize=(10, 3.2), dpi=110)
    for ax, (name, title) in zip(axes, (("user_collisions", "user collisions"),
                                        ("head_collisions", "head-height collisions"),
                                        ("completion_s", "completion time (s)")), strict=True):
        means = [summary[c].get(f"{name}_mean", 0) for c in conds]
        stds = [summary[c].get(f"{name}_std", 0) for c in conds]
        ax.bar(conds, means, yerr=stds, capsize=4,
               color=["tab:grey", "tab:orange", "tab:blue"][:len(conds)])
        ax.set_title(title, fontsize=9)
        ax.tick_params(labelsize=7)
    trials = ", ".join(f"{c}: {summary[c]['trials']}" for c in conds)
    fig.suptitle(f"Simulated hallway study (trials {trials})", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
