#!/usr/bin/python3
"""Plots of `dynamem lab` experiments, in the thesis' style: estimate solid, truth dashed,
prediction interval shaded. Run by the dynamem binary as
    /usr/bin/python3 dynamem_plot.py EXPERIMENT DIR
(EXPERIMENT: llr-1d, two-link, model-study or pendulum); reads DIR/*.csv, writes DIR/*.png
and prints the path of every PNG it writes. Needs Debian's python3-matplotlib and python3-numpy."""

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


# --- pendulum (thesis Chapter 4) ---------------------------------------------------------------

ALGO_TITLES = {"sarsa": "SARSA", "qlearning": "Q-learning", "dyna": "Dyna", "ps": "PS",
               "ladyna": "LA Dyna", "dyna-exact": "Dyna (exact model)"}
LIMIT_TITLES = {"tight": "[0.001, 0.01]", "resolution": "[0.01, 0.1]",
                "tile": "[0.2094, 2.0944]", "none": "[inf, inf]"}
LIMIT_ORDER = ("tight", "resolution", "tile", "none")
LINE_COLORS = ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange", "0.3")


def load_grouped(d, name, value_columns):
    """Rows of a CSV with text columns algo and limit: {(algo, limit): {column: array}}."""
    import csv
    groups = {}
    with open(os.path.join(d, name)) as f:
        for row in csv.DictReader(f):
            g = groups.setdefault((row["algo"], row["limit"]), {c: [] for c in value_columns})
            for c in value_columns:
                g[c].append(float(row[c]))
    return {k: {c: np.array(v) for c, v in g.items()} for k, g in groups.items()}


def config_title(key):
    algo, limit = key
    return ALGO_TITLES.get(algo, algo) + (" " + LIMIT_TITLES.get(limit, limit) if limit else "")


def spread_plot(ax, c, title):
    """The thesis' form: mean solid, standard deviation shaded, min and max dashed."""
    x = c["minutes"]
    ax.fill_between(x, c["mean"] - c["sd"], c["mean"] + c["sd"], label="standard deviation",
                    **BAND)
    ax.plot(x, c["mean"], label="mean", **EST)
    ax.plot(x, c["min"], label="min / max", **TRUTH)
    ax.plot(x, c["max"], **TRUTH)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("learning time [min]")
    ax.set_ylabel("reward per trial")


def means_plot(ax, curves, keys, title):
    for key, color in zip(keys, LINE_COLORS):
        ax.plot(curves[key]["minutes"], curves[key]["mean"], color=color, lw=1.1,
                label=config_title(key))
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("learning time [min]")
    ax.set_ylabel("mean reward per trial")
    ax.legend(fontsize=7, loc="lower right")


def best_limit(curves, algo):
    """The limit whose mean reward over all trials is highest (the area under the curve)."""
    keys = [k for k in curves if k[0] == algo]
    return max(keys, key=lambda k: curves[k]["mean"].mean()) if keys else None


def pendulum(d):
    curves = load_grouped(d, "curve_stats.csv", ("minutes", "mean", "sd", "min", "max"))
    algos = []
    for algo, _ in curves:
        if algo not in algos:
            algos.append(algo)
    if ("sarsa", "") in curves:
        both = ("qlearning", "") in curves
        fig, ax = plt.subplots(1, 2 if both else 1, figsize=(11 if both else 6, 3.8),
                               squeeze=False)
        spread_plot(ax[0, 0], curves[("sarsa", "")], "(a) SARSA")
        ax[0, 0].legend(fontsize=7, loc="lower right")
        if both:
            means_plot(ax[0, 1], curves, [("sarsa", ""), ("qlearning", "")],
                       "(b) SARSA and Q-learning")
        save(fig, d, "fig_4_4.png")
    for algo, spread_name, compare_name in (("dyna", "fig_4_5.png", "fig_4_7.png"),
                                            ("ps", "fig_4_9.png", "fig_4_10.png"),
                                            ("ladyna", "fig_4_11.png", "fig_4_12.png")):
        keys = [(algo, l) for l in LIMIT_ORDER if (algo, l) in curves]
        if not keys:
            continue
        fig, ax = plt.subplots(1, len(keys), figsize=(3.4 * len(keys), 3.4), squeeze=False,
                               sharey=True)
        for i, key in enumerate(keys):
            spread_plot(ax[0, i], curves[key], "(%s) %s" % ("abcd"[i], config_title(key)))
        ax[0, 0].legend(fontsize=6, loc="lower right")
        save(fig, d, spread_name)
        # Fig. 4-7 adds SARSA to Dyna's limits; Figs. 4-10 and 4-12 add (b), the best settings.
        base = [("sarsa", "")] if ("sarsa", "") in curves else []
        if algo == "dyna":
            fig, ax = plt.subplots(figsize=(6, 3.8))
            means_plot(ax, curves, base + keys, "SARSA and Dyna for each interval limit")
        else:
            fig, ax = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
            means_plot(ax[0], curves, keys, "(a) %s for each interval limit" % ALGO_TITLES[algo])
            order = ["sarsa", "dyna", "ps"] + (["ladyna"] if algo == "ladyna" else [])
            best = [("sarsa", "")] if ("sarsa", "") in curves else []
            best += [best_limit(curves, a) for a in order[1:] if best_limit(curves, a)]
            means_plot(ax[1], curves, best, "(b) the best setting of each algorithm")
        save(fig, d, compare_name)
    if ("dyna-exact", "") in curves:
        keys = [("dyna", "tile")] if ("dyna", "tile") in curves else []
        keys.append(("dyna-exact", ""))
        fig, ax = plt.subplots(1, len(keys), figsize=(5.5 * len(keys), 3.6), squeeze=False,
                               sharey=True)
        for i, key in enumerate(keys):
            spread_plot(ax[0, i], curves[key], config_title(key))
        save(fig, d, "fig_4_8.png")

    policies = load_grouped(d, "policy.csv", ("theta", "omega", "voltage"))
    raster_figure(d, policies, "voltage", "policy.png",
                  "final greedy policy of run 0: white +3 V, gray 0, black -3 V", policy=True)
    density = load_grouped(d, "density.csv", ("theta", "omega", "model_updates"))
    for algo, name in (("dyna", "fig_4_6.png"), ("ladyna", "fig_4_13.png"),
                       ("ps", "density_ps.png")):
        sub = {k: v for k, v in density.items() if k[0] == algo}
        raster_figure(d, sub, "model_updates", name,
                      "model updates per cell, mean per run (log colour scale)", policy=False)


def raster_figure(d, groups, column, name, title, policy):
    if not groups:
        return
    keys = sorted(groups, key=lambda k: (list(ALGO_TITLES).index(k[0])
                                         if k[0] in ALGO_TITLES else 99,
                                         LIMIT_ORDER.index(k[1]) if k[1] in LIMIT_ORDER else -1))
    cols = min(4, len(keys))
    rows = (len(keys) + cols - 1) // cols
    # One panel gets room for the title, which is a line of its own above the panels.
    width = 3.2 * cols if cols > 1 else 5.0
    fig, ax = plt.subplots(rows, cols, figsize=(width, (width / cols) * 0.9 * rows + 0.3),
                           squeeze=False)
    for a in ax.flat[len(keys):]:
        a.axis("off")
    for a, key in zip(ax.flat, keys):
        g = groups[key]
        thetas, omegas = np.unique(g["theta"]), np.unique(g["omega"])
        z = g[column].reshape(len(omegas), len(thetas))
        extent = (thetas[0], thetas[-1], omegas[0], omegas[-1])
        if policy:
            a.imshow(z, origin="lower", aspect="auto", extent=extent, cmap="gray", vmin=-3,
                     vmax=3, interpolation="nearest")
        else:
            from matplotlib.colors import LogNorm
            positive = z[z > 0]
            norm = LogNorm(vmin=max(positive.min(), 1e-3), vmax=positive.max()) \
                if positive.size else None
            im = a.imshow(np.where(z > 0, z, np.nan), origin="lower", aspect="auto",
                          extent=extent, cmap="viridis", norm=norm, interpolation="nearest")
            fig.colorbar(im, ax=a, fraction=0.05)
        a.set_title(config_title(key), fontsize=8)
        a.set_xlabel("theta [rad]", fontsize=7)
        a.set_ylabel("omega [rad/s]", fontsize=7)
        a.tick_params(labelsize=6)
    fig.suptitle(title, fontsize=9)
    save(fig, d, name)


def main():
    kinds = {"llr-1d": llr_1d, "two-link": two_link, "model-study": model_study,
             "pendulum": pendulum}
    if len(sys.argv) != 3 or sys.argv[1] not in kinds:
        sys.exit("usage: dynamem_plot.py %s DIR" % "|".join(kinds))
    kinds[sys.argv[1]](sys.argv[2])


if __name__ == "__main__":
    main()
