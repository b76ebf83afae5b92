"""The figures' PNG: a row of two panels (success rate, discounted return against env steps per seed) per task,
each curve's mean +- std over seeds, the sampled policy's training success dotted, experts' levels as lines."""

from __future__ import annotations

from pathlib import Path

__all__ = ["plot_rows"]


def plot_rows(rows: list[dict], path: Path, title: str) -> None:
    """A row per panel, success rate and discounted return against env steps per seed. Each row: {"title",
    "curves": [(label, summary entry, start {metric: value} or None)], "lines": [(label, {metric: value}, style)]}."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(rows), 2, figsize=(11, 3.6 * len(rows)), squeeze=False)
    for r, row in enumerate(rows):
        for col, key in enumerate(("success_rate", "discounted_return")):
            ax = axes[r][col]
            for label, entry, start in row["curves"]:
                curve = entry.get("curve")
                if not curve or not curve["env_steps"]:
                    continue
                x = [0] + curve["env_steps"]
                mean = [start[key] if start and key in start else float("nan")] + curve[key]["mean"]
                std = [0.0] + curve[key]["std"]
                lo = [m - s for m, s in zip(mean, std, strict=True)]
                hi = [m + s for m, s in zip(mean, std, strict=True)]
                (line,) = ax.plot(x, mean, label=f"{label} ({entry['status']})")
                ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2)
                if key == "success_rate":  # the sampled policy as it trains (the evaluated chunk's finished
                    # training episodes, seeds pooled; a gap where none finished there)
                    train_sr = [float("nan") if v is None else v for v in curve["train_success_rate"]]
                    ax.plot(curve["env_steps"], train_sr, ls=":", marker=".", color=line.get_color())
            for label, values, style in row["lines"]:
                ax.axhline(values[key], color="k", ls=style, lw=1, label=label)
            what = key.replace("_", " ") + (" (solid: mode; dotted: sampled, in training)" if col == 0 else " (mode)")
            ax.set_title(f"{row['title']}: {what}", fontsize=9)
            ax.set_xlabel("env steps per seed")
            ax.grid(alpha=0.3)
            if col == 0:
                ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
