"""Chain every trial's gestures with ``--blend rest`` and ``--blend smooth`` and measure the hand-offs.

Run: ``python scripts/dmp_chains.py DEMOS.parquet LIBRARY.json [--plot docs/img/dmp_chain.png]``
(``DEMOS`` the ingested JIGSAWS Suturing trials, ``LIBRARY`` learned from their
annotated gestures). Prints the numbers ``docs/dmp.md`` quotes.

Measured from the output positions alone: positions smoothed over 0.17 s
(centred moving average), differentiated twice (``numpy.gradient``); the peak
acceleration within ``WINDOW`` s of every hand-off is compared with the
95th-percentile acceleration of the demonstration (smoothed the same way).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from surgcli import dmp, tables  # noqa: E402
from surgcli.library import read_library  # noqa: E402

SMOOTH_S = 0.17
WINDOW = 0.2


def _smoothed(pos: np.ndarray, dt: float) -> np.ndarray:
    """Positions ``(n, 3)`` smoothed over SMOOTH_S s (centred moving average)."""
    w = max(1, int(round(SMOOTH_S / dt)))
    w += (w + 1) % 2
    k = np.ones(w) / w
    pad = np.pad(pos, ((w // 2, w // 2), (0, 0)), mode="edge")
    return np.stack([np.convolve(pad[:, i], k, mode="valid") for i in range(3)], axis=1)


def smoothed_acc(pos: np.ndarray, dt: float) -> np.ndarray:
    """|acceleration| (m/s²) of positions ``(n, 3)`` smoothed over SMOOTH_S s, differentiated twice."""
    acc = np.gradient(np.gradient(_smoothed(pos, dt), dt, axis=0), dt, axis=0)
    return np.linalg.norm(acc, axis=1)


def trial_chains(lib, demos) -> dict[str, list]:
    by: dict[str, list] = {}
    for a in lib.actions:
        by.setdefault(a.source["demo"], []).append(a)
    return {d: sorted(v, key=lambda a: a.source["start"]) for d, v in by.items() if len(v) > 1}


def demo_at(acts, demo_df, arm):
    """Per junction: the demonstration's own peak smoothed acceleration near the boundary, and whether it rests."""
    p = demo_df[[f"{arm}_{c}" for c in "xyz"]].to_numpy()
    dt = float(np.median(np.diff(demo_df["t"])))
    acc = smoothed_acc(p, dt)
    speed = np.linalg.norm(np.gradient(p, dt, axis=0), axis=1)
    fr = demo_df["frame"].to_numpy()
    w = int(round(WINDOW / dt))
    out = []
    for prev, a in zip(acts[:-1], acts[1:], strict=True):
        k = int(np.searchsorted(fr, a.source["start"]))
        i0, i1 = int(np.searchsorted(fr, prev.source["start"])), int(np.searchsorted(fr, a.source["stop"]))
        peak = speed[i0:i1].max()
        rests = speed[max(0, k - 3):k + 3].min() < 0.05 * peak
        out.append((float(acc[max(0, k - w):k + w + 1].max()), bool(rests)))
    return out


def measure(acts, demo_df, arm, blend):
    ch = dmp.chain(acts, blend=blend)
    df = ch.table
    dt = float(np.median(np.diff(df["t"])))
    pos = df[[f"{arm}_{c}" for c in "xyz"]].to_numpy()
    acc = smoothed_acc(pos, dt)
    d = demo_df[[f"{arm}_{c}" for c in "xyz"]].to_numpy()
    ddt = float(np.median(np.diff(demo_df["t"])))
    p95 = float(np.percentile(smoothed_acc(d, ddt), 95))
    w = int(round(WINDOW / dt))
    t = df["t"].to_numpy()
    quat = df[[f"{arm}_{c}" for c in ("qx", "qy", "qz", "qw")]].to_numpy()
    rows = []
    for i, (j, (dpk, rests)) in enumerate(zip(ch.junctions, demo_at(acts, demo_df, arm), strict=True)):
        k = int(np.searchsorted(t, j["t"] - 1e-9))
        # the junction against the end of the previous action's own rollout from where it started in the chain
        k0 = 0 if i == 0 else int(np.searchsorted(t, ch.junctions[i - 1]["t"] - 1e-9))
        own = dmp.rollout(acts[i], start=np.concatenate([pos[k0], quat[k0]]))
        cut_err = float(np.linalg.norm(pos[k] - own[[f"{arm}_{c}" for c in "xyz"]].to_numpy()[-1]))
        rows.append({**j, "peak_acc_smoothed": float(acc[max(0, k - w):k + w + 1].max()), "demo_p95": p95,
                     "demo_peak": dpk, "demo_rests": rests,
                     "junction_vs_own_end_m": cut_err})
    return rows, df


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("demos")
    ap.add_argument("library")
    ap.add_argument("--arm", default="psmr")
    ap.add_argument("--plot")
    ap.add_argument("--trials", type=int, default=0)
    ap.add_argument("--plot-trial", default="Suturing_B002")
    args = ap.parse_args()
    lib = read_library(args.library)
    demos = tables.read_table(args.demos).df
    chains = trial_chains(lib, demos)
    names = sorted(chains)[: args.trials or None]
    out = {}
    ends: dict[str, list[np.ndarray]] = {}
    for blend in ("rest", "smooth"):
        rows = []
        for d in names:
            r, df = measure(chains[d], demos[demos["demo"] == d], args.arm, blend)
            rows += r
            ends.setdefault(blend, []).append(df[[f"{args.arm}_{c}" for c in "xyz"]].to_numpy()[-1])
        out[blend] = rows
        vj = np.array([r["velocity_jump_m_s"] / r["peak_speed_m_s"] for r in rows])
        aj = np.array([r["acceleration_jump_m_s2"] / r["peak_acceleration_m_s2"] for r in rows])
        pk = np.array([r["peak_acc_smoothed"] / r["demo_p95"] for r in rows])
        slow = np.array([r["slow_s"] for r in rows])
        rests = np.array([r["demo_rests"] for r in rows])
        dpk = np.array([r["demo_peak"] / r["demo_p95"] for r in rows])
        cut = np.array([r["junction_vs_own_end_m"] for r in rows])
        print(f"{blend}: hand-offs above 2x: {(pk > 2).sum()} (of which the demonstration itself is above 2x: "
              f"{((pk > 2) & (dpk > 2)).sum()}); the demonstration's own peak / p95: median {np.median(dpk):.3g}, "
              f"max {dpk.max():.3g}; slow junctions where the demonstration does not rest: "
              f"{((slow > 0) & ~rests).sum()} (the demonstration rests at {rests.sum()}); "
              f"junction vs the previous action's own end: median {np.median(cut) * 1e3:.3g} mm, "
              f"max {cut.max() * 1e3:.3g} mm, {(cut > 0.002).sum()} above 2 mm")
        print(f"{blend}: {len(names)} trials, {len(rows)} junctions; velocity jump / peak speed: median "
              f"{np.median(vj):.3g}, max {vj.max():.3g}; acceleration jump / peak acceleration: median "
              f"{np.median(aj):.3g}, max {aj.max():.3g}; peak smoothed acceleration around hand-offs / demo p95: "
              f"median {np.median(pk):.3g}, p95 {np.percentile(pk, 95):.3g}, max {pk.max():.3g}; "
              f"junctions with slow time: {(slow > 0).sum()}")
    last = np.linalg.norm(np.array(ends["smooth"]) - np.array(ends["rest"]), axis=1)
    print(f"every trial's last sample, smooth against rest: max {last.max() * 1e3:.3g} mm")
    if args.plot:
        name = args.plot_trial if args.plot_trial in chains else names[0]
        plot(chains[name], demos[demos["demo"] == name], args.arm, args.plot)


def plot(acts, demo_df, arm, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for blend, c in (("rest", "tab:red"), ("smooth", "tab:blue")):
        rows, df = measure(acts, demo_df, arm, blend)
        t = df["t"].to_numpy()
        dt = float(np.median(np.diff(t)))
        v = np.linalg.norm(df[[f"{arm}_v{c_}" for c_ in "xyz"]].to_numpy(), axis=1)
        ax[0].plot(t, v * 1e3, color=c, lw=1, label=f"--blend {blend}")
        pos = df[[f"{arm}_{c_}" for c_ in "xyz"]].to_numpy()
        ax[1].plot(t, smoothed_acc(pos, dt), color=c, lw=1)
    ax[1].axhline(rows[0]["demo_p95"], color="k", ls=":", label="demonstration p95")
    for r in rows:
        for a_ in ax:
            a_.axvline(r["t"], color="0.8", lw=0.5)
    ax[0].set_ylabel("speed, mm/s")
    ax[1].set_ylabel("|acceleration| (0.17 s smoothed), m/s²")
    ax[1].set_xlabel("t, s")
    ax[0].legend()
    ax[1].legend()
    ax[0].set_title(f"{demo_df['demo'].iloc[0]}: its gestures chained (junctions in grey)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)


if __name__ == "__main__":
    main()
