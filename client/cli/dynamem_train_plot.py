#!/usr/bin/python3
"""The learning curve of `dynamem train`, in the style of the lab's plots (dynamem_plot.py, which
lies in the same folder). Run by the dynamem binary as
    /usr/bin/python3 dynamem_train_plot.py DIR TITLE
reads DIR/curve.csv, writes DIR/curve.png and prints its path."""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import dynamem_plot as style  # noqa: E402


def main():
    if len(sys.argv) != 3:
        sys.exit("usage: dynamem_train_plot.py DIR TITLE")
    d, title = sys.argv[1], sys.argv[2]
    curve = style.load(d, "curve.csv")
    trial = style.np.atleast_1d(curve["trial"])
    reward = style.np.atleast_1d(curve["reward"])
    goal = style.np.atleast_1d(curve["reached_goal"]) > 0
    fig, ax = style.plt.subplots(figsize=(6, 3.8))
    ax.plot(trial, reward, label="reward per trial", **style.EST)
    if goal.any():
        ax.plot(trial[goal], reward[goal], "o", ms=3, color="black", label="goal reached")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("trial")
    ax.set_ylabel("reward per trial")
    ax.legend(fontsize=7, loc="lower right")
    style.save(fig, d, "curve.png")


if __name__ == "__main__":
    main()
