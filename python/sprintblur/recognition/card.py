"""The measured sections of the lidar40 model card, written from the training log and the
measures (`sprintblur evaluate --measures`): `python -m sprintblur.recognition.card LOG MEASURES`
prints Markdown."""
from __future__ import annotations

import json
import sys
from pathlib import Path


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.1f} %"


def training_section(log_path) -> str:
    rows = [json.loads(line) for line in Path(log_path).read_text().splitlines() if line.strip()]
    if not rows:
        raise ValueError(f"{log_path}: no epochs logged")
    key = rows[0].get("selected_on", "test")
    best = max(rows, key=lambda r: (r[f"{key}_acc"], -r["epoch"]))
    lines = ["| epoch | lr | train loss | train acc (single views) | val single views | val full surfaces | s/step |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        mark = " **(selected)**" if r is best else ""
        lines.append(f"| {r['epoch']}{mark} | {r['lr']:.2e} | {r['train_loss']:.3f} | {_pct(r['train_acc'])} | "
                     f"{_pct(r.get('val_single_acc'))} | {_pct(r.get('val_full_acc'))} | {r['seconds_per_step']:.2f} |")
    minutes = sum(r["epoch_seconds"] for r in rows) / 60
    head = (f"{len(rows)} epochs in {minutes:.1f} min (training and per-epoch validation), "
            f"selected: epoch {best['epoch']} by validation {key.replace('val_', '').replace('_', ' ')} "
            f"accuracy {_pct(best[f'{key}_acc'])}.\n\n")
    return head + "\n".join(lines) + "\n"


def measures_section(measures_path) -> str:
    m = json.loads(Path(measures_path).read_text())
    out = []
    mn = m.get("modelnet", {}).get("lidar40")
    if mn:
        f, s = mn["full"], mn["single"]
        out.append("### ModelNet40 test split (2,468 shapes, forty classes, seed 0)\n")
        out.append("| input | overall | class mean | person recall | person precision | ROC AUC (person vs 39) | "
                   "recall at precision >= 0.90 |\n|---|---|---|---|---|---|---|")
        for name, r in (("full surfaces", f), ("single views", s)):
            pr = r["person_vs_rest"]
            best = pr["best_recall_at_precision_0.90"]
            out.append(f"| {name} | {_pct(r['overall'])} | {_pct(r['class_mean'])} | {pr['recall']:.2f} | "
                       f"{pr['precision']:.2f} | {pr['roc_auc']:.3f} | {best['recall']:.2f} |")
        out.append(f"\nSingle views held {s['mean_points_seen']:.0f} points on average. Per class "
                   "(single views): " + ", ".join(f"{c} {100 * a:.0f}" for c, a in s["per_class"].items()) + " %.\n")
    p5 = m.get("modelnet", {}).get("paper5_on_5class")
    if p5:
        out.append(f"The paper5 instrument on its five-class test split: full surfaces {_pct(p5['full']['overall'])}, "
                   f"single views {_pct(p5['single']['overall'])} (person recall {p5['single']['person_vs_rest']['recall']:.2f}, "
                   f"precision {p5['single']['person_vs_rest']['precision']:.2f}).\n")
    if "yaw" in m:
        out.append("### Yaw stability (20 person test shapes at 8 yaws, 45 degrees apart; 2 sampling repeats)\n")
        out.append("| instrument | full surfaces: person at all 8 yaws | single view (fixed viewpoint behind): person at all 8 yaws |\n|---|---|---|")
        for inst, y in m["yaw"].items():
            out.append(f"| {inst} | {_pct(y['full']['person_at_all_yaws'])} | {_pct(y['single']['person_at_all_yaws'])} |")
        out.append("")
    if "synthetic" in m:
        out.append("### Synthetic shapes (near side as a LiDAR sees it, 500 points)\n")
        out.append("| shape | lidar40 | p(person) | paper5 | p(person) |\n|---|---|---|---|---|")
        for k in ("pole", "board", "blob"):
            a, b = m["synthetic"].get("lidar40", {}).get(k), m["synthetic"].get("paper5", {}).get(k)
            out.append(f"| {k} | {a['class'] if a else '-'} | {a['p_person']:.2f} | {b['class'] if b else '-'} | "
                       f"{b['p_person']:.2f} |" if a and b else f"| {k} | {a and a['class']} | - | - | - |")
        out.append("")
    if "blur" in m:
        b = m["blur"]
        out.append("### Blur curve (rolling scan over 50 ms, x += v t; mean p(person), lidar40)\n")
        for src, d in b["sources"].items():
            out.append(f"{src.replace('_', ' ')} ({d['sequences']} sequences of {d['frames_per_sequence']} frames):\n")
            out.append("| method | " + " | ".join(f"v {v:g}" for v in b["speeds"]) + " |")
            out.append("|---|" + "---|" * len(b["speeds"]))
            for meth, row in d["curve"].items():
                out.append(f"| {meth} | " + " | ".join(f"{p:.2f} ({100 * s:.0f} %)" for p, s in
                                                       zip(row["p_person"], row["share_person"])) + " |")
            out.append("\n(in brackets: the share of frames called person)\n")
    if "tables" in m:
        out.append("### Table I on the default recording, by both instruments (share of frames called person)\n")
        out.append("| method | " + " | ".join(m["tables"]) + " |\n|---|" + "---|" * len(m["tables"]))
        methods = [r["method"] for r in next(iter(m["tables"].values()))]
        for i, meth in enumerate(methods):
            out.append(f"| {meth} | " + " | ".join(
                f"{t[i]['acc_all_mean']:.1f} ± {t[i]['acc_all_std']:.1f} %" for t in m["tables"].values()) + " |")
        out.append("")
    return "\n".join(out)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2:
        print("usage: python -m sprintblur.recognition.card LOG.jsonl MEASURES.json", file=sys.stderr)
        return 2
    sys.stdout.write("## Training\n\n" + training_section(argv[0]) + "\n## Measures\n\n" + measures_section(argv[1]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
