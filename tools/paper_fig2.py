"""The paper's Fig. 2 study: one aircraft on a line with noisy estimates, for λ = 5, 10, 15.

    python tools/paper_fig2.py [--out DIR]

Runs mission_configs/paper_fig2.yaml three times (λ_v = λ_φ = λ), prints the cross-track RMS
after settling and the settle time for each, and draws DIR/paper_fig2.png (trajectories and
cross-track error of the three runs).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from cpf_guidance.mission import load_mission  # noqa: E402
from cpf_guidance.session.inprocess import run_inprocess  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="runs/paper_fig2")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 7), constrained_layout=True)
    print(f"{'lambda':>6s} {'cross-track RMS (m)':>20s} {'settle (s)':>10s}")
    for lam in (5, 10, 15):
        m = load_mission(ROOT / "mission_configs/paper_fig2.yaml",
                         [f"model.unicycle.lambda_v={lam}", f"model.unicycle.lambda_phi={lam}"])
        s, log = run_inprocess(m, plots=False)
        a = s["aircraft"][0]
        print(f"{lam:6d} {a['cross_track_rms_m']:20.4f} {a['cross_track_settle_s']:10.2f}")
        a1.plot(log.column(1, "east_m"), log.column(1, "north_m"), label=f"λ = {lam}")
        a2.plot(log.column(1, "t_s"), log.column(1, "cross_track_m"), lw=0.8, label=f"λ = {lam}")
    a1.axvline(0.0, color="0.6", ls="--", lw=0.8)
    a1.set_xlabel("east (m)")
    a1.set_ylabel("north (m)")
    a1.legend()
    a2.set_xlabel("t (s)")
    a2.set_ylabel("cross-track error (m)")
    a2.legend()
    fig.savefig(out / "paper_fig2.png", dpi=110)
    print(f"figure: {out / 'paper_fig2.png'}")


if __name__ == "__main__":
    main()
