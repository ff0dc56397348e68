#!/usr/bin/python3
"""Plots of `dynamem lab` experiments, in the thesis' style: estimate solid, truth dashed,
prediction interval shaded. Run by the dynamem binary as
    /usr/bin/python3 dynamem_plot.py EXPERIMENT DIR
(EXPERIMENT: llr-1d, two-link or model-study); reads DIR/*.csv, writes DIR/*.png and prints the
path of every PNG it writes. Needs Debian's python3-matplotlib and python3-numpy."""

import io
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402

EST = dict(color="tab:red", lw=1.4)                 # estimate: solid red
TRUTH = dict(color="black", ls="--", lw=1.0)        # truth / measured: dashed black
BAND = dict(color="tab:red", alpha=0.18, lw=0)      # prediction interval: shaded
NEAREST = dict(color="0.45", ls=":", lw=1.3)        # nearest neighbour: dotted gray
MEAN = dict(color="0.45", ls="--", lw=1.1)          # K-NN average: dashed gray
DPI = 72


def load(d, name):
    return np.genfromtxt(os.path.join(d, name), delimiter=",", names=True)


def save(fig, d, name):
    """Writes a palette PNG (python3-pil comes with python3-matplotlib): a third of the size of
    matplotlib's RGBA output, which keeps the figures committed under docs/ small."""
    path = os.path.join(d, name)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=DPI)
    plt.close(fig)
    buffer.seek(0)
    Image.open(buffer).convert("RGB").quantize(colors=128).save(path, optimize=True)
    print("wrote " + path)


def band(ax, x, y, pi, label="prediction interval"):
    ax.fill_between(x, y - pi, y + pi, label=label, **BAND)


def llr_1d(d):
    data = load(d, "fig_3_6_data.csv")
    f36 = load(d, "fig_3_6.csv")
    xs = f36["x"]
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.6))
    ax[0].plot(xs, f36["f"], label="f(x)", **TRUTH)
    ax[0].plot(data["x"], data["y"], "k.", ms=4, label="samples")
    ax[0].set_title("(a) 100 noisy samples")
    band(ax[1], xs, f36["y_hat"], f36["pi"])
    ax[1].plot(xs, f36["f"], label="f(x)", **TRUTH)
    ax[1].plot(xs, f36["y_hat"], label="LLR, K = 4", **EST)
    ax[1].set_title("(b) LLR estimate, K = 4")
    ax[2].fill_between(xs, 0, f36["pi"], label="interval half-width I", **BAND)
    ax[2].plot(xs, f36["abs_error"], label="|y_hat - y|", **EST)
    ax[2].set_title("(c) error against prediction interval")
    for a in ax:
        a.set_xlabel("x")
        a.legend(fontsize=7)
    save(fig, d, "fig_3_6.png")

    f37 = load(d, "fig_3_7.csv")
    d37 = load(d, "fig_3_7_data.csv")
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
    for a, suffix, title in ((ax[0], "", "(a) outliers used"),
                             (ax[1], "_press", "(b) outliers detected (PRESS) and left out")):
        band(a, xs, f37["y_hat" + suffix], f37["pi" + suffix])
        a.plot(xs, f37["f"], label="f(x)", **TRUTH)
        a.plot(xs, f37["y_hat" + suffix], label="LLR, K = 4", **EST)
        a.plot(d37["x"], d37["y"], "k.", ms=4, label="samples")
        planted = d37["planted"] > 0
        a.plot(d37["x"][planted], d37["y"][planted], "kx", ms=7, label="planted outliers")
        a.set_title(title)
        a.set_xlabel("x")
    detected = d37["detected"] > 0
    ax[1].plot(d37["x"][detected], d37["y"][detected], "o", mfc="none", mec="tab:blue", ms=8,
               label="detected outliers")
    ax[0].set_ylim(-1.2, 2.2)
    for a in ax:
        a.legend(fontsize=7, loc="upper left")
    save(fig, d, "fig_3_7.png")

    f39 = load(d, "fig_3_9.csv")
    f310 = load(d, "fig_3_10.csv")
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.6))
    ax[0].plot(f39["k"], f39["rms_grid"], "o-", color="tab:red", ms=3,
               label="on the query grid, against f")
    ax[0].plot(f39["k"], f39["rms_loo"], "s--", color="0.4", ms=3,
               label="leave-one-out, against the samples")
    ax[0].set_xlabel("K")
    ax[0].set_ylabel("RMS error")
    ax[0].set_title("(a) RMS error against K")
    ax[0].legend(fontsize=7)
    ax[1].step(f310["x"], f310["k_local"], where="mid", color="tab:red")
    ax[1].set_xlabel("x")
    ax[1].set_ylabel("K")
    ax[1].set_title("(b) locally optimal K (smallest interval)")
    save(fig, d, "fig_3_9.png")

    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
    for a, suffix, title in ((ax[0], "_global", "(a) global K = 4"),
                             (ax[1], "_local", "(b) locally optimal K")):
        band(a, xs, f310["y_hat" + suffix], f310["pi" + suffix])
        a.plot(xs, f310["f"], label="f(x)", **TRUTH)
        a.plot(xs, f310["y_hat" + suffix], label="LLR", **EST)
        a.set_title(title)
        a.set_xlabel("x")
        a.legend(fontsize=7, loc="upper left")
    save(fig, d, "fig_3_10.png")


def rms_plot(ax, rms, prefix="rms_"):
    n = rms["memory_size"]
    ax.plot(n, rms[prefix + "nearest"], label="nearest neighbour (K = 1)", **NEAREST)
    ax.plot(n, rms[prefix + "mean"], label="K-NN average", **MEAN)
    ax.plot(n, rms[prefix + "llr"], label="LLR", **EST)
    ax.set_xlabel("memory size N")
    ax.set_ylabel("RMS error")


def angle_view(name, values):
    """Angles in [0, 2 pi): the arm hangs at theta = +-pi (theta = 0 is upright), so this keeps
    the plots clear of the seam where they would jump between -pi and pi."""
    return np.mod(values, 2 * np.pi) if name.startswith("theta") else values


def two_link(d):
    stream = load(d, "stream.csv")
    rows = stream["row"]
    fig, ax = plt.subplots(2, 2, figsize=(11, 6))
    for r, start in enumerate((200, 4000)):
        window = (rows >= start) & (rows < start + 100)
        if not window.any():
            continue
        t = rows[window] * 0.05
        for c, (name, unit) in enumerate((("theta1", "rad"), ("omega1", "rad/s"))):
            a = ax[r, c]
            y, p, pi = (stream[k + "next_" + name][window] for k in ("", "llr_", "pi_"))
            y, p = angle_view(name, y), angle_view(name, p)
            band(a, t, p, pi)
            a.plot(t, y, label="measured", **TRUTH)
            a.plot(t, p, label="LLR, K = 10", **EST)
            a.set_title("(%s) %s, memory N = %d" % ("ab"[r], name, start))
            a.set_xlabel("t [s]")
            a.set_ylabel("%s [%s]" % (name if unit != "rad" else name + " mod 2 pi", unit))
    ax[0, 0].legend(fontsize=7)
    save(fig, d, "fig_3_12.png")

    rms = load(d, "rms_vs_memory.csv")
    fig, ax = plt.subplots(figsize=(7, 3.8))
    rms_plot(ax, rms)
    ax.plot(rms["memory_size"], rms["rms_true_llr"], color="tab:red", lw=0.8, alpha=0.5,
            label="LLR, against the noise-free state")
    ax.set_title("RMS error per 100 transitions (5 s) against memory size")
    ax.legend(fontsize=7)
    save(fig, d, "fig_3_13.png")

    val = load(d, "validation_stream.csv")
    t = (val["row"] - val["row"][0]) * 0.05
    fig, ax = plt.subplots(2, 2, figsize=(11, 6))
    for a, name in zip(ax.flat, ("theta1", "theta2", "omega1", "omega2")):
        a.plot(t, angle_view(name, val["next_" + name]), color="black", lw=1.2, label="measured")
        a.plot(t, angle_view(name, val["nearest_next_" + name]), label="nearest neighbour",
               **NEAREST)
        a.plot(t, angle_view(name, val["mean_next_" + name]), label="K-NN average", **MEAN)
        a.plot(t, angle_view(name, val["llr_next_" + name]), label="LLR", **EST)
        a.set_title("%s%s, memory N = %d" % (name, " mod 2 pi" if name.startswith("theta") else "",
                                             val["memory_size"][0]))
        a.set_xlabel("t [s]")
    ax[0, 0].legend(fontsize=7)
    save(fig, d, "fig_3_14.png")


def model_study(d):
    rms = load(d, "rms_vs_memory.csv")
    fig, ax = plt.subplots(figsize=(7, 3.8))
    ax.fill_between(rms["memory_size"], 0, rms["rms_pi_llr"], label="RMS LLR interval", **BAND)
    rms_plot(ax, rms)
    ax.set_title("RMS error per window against memory size")
    ax.legend(fontsize=7)
    save(fig, d, "rms_vs_memory.png")


def main():
    if len(sys.argv) != 3 or sys.argv[1] not in ("llr-1d", "two-link", "model-study"):
        sys.exit("usage: dynamem_plot.py llr-1d|two-link|model-study DIR")
    {"llr-1d": llr_1d, "two-link": two_link, "model-study": model_study}[sys.argv[1]](sys.argv[2])


if __name__ == "__main__":
    main()
