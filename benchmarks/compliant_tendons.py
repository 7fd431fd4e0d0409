"""Rigid against compliant tendons for the ankle plantarflexors, from the lab's force plates.

    python benchmarks/compliant_tendons.py [--data ../shared/data] [--trials STS1 squats1 walking1]

The same inputs as benchmarks/muscles_vs_opensim.py (IK of the markers, filtered once at 6 Hz,
`drakecap id` with the force plates, the same windows). `drakecap muscles` then runs with every
tendon rigid and with the soleus and gastrocnemii tendons compliant (De Groote's tendon curve,
4.9 % strain at the maximum isometric force), with and without the fibres' passive forces.
Printed per trial: the plantarflexor groups' peak forces (BW), the soleus and gastrocnemius
fibre lengths (normalised by the optimal length: where on the force-length curve they work),
the tendons' peak stretch, the ankle reserves' share of the ankle moment, the fixed-point
iterations and the wall time.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import lab_validation_arguments  # noqa: E402
from muscles_vs_opensim import prepare_trial  # noqa: E402

from drakecap.muscles import run_muscles  # noqa: E402

PLANTARFLEXORS = ("soleus", "gasmed", "gaslat")


def main() -> int:
    args, subject = lab_validation_arguments(__doc__.splitlines()[0])
    if subject is None:
        return 1
    work = Path(tempfile.mkdtemp(prefix="tendons_bench_"))
    for trial in args.trials:
        out = work / trial
        _, t0, t1 = prepare_trial(subject, trial, out)
        print(f"\n== {trial}: {t0:.2f}-{t1:.2f} s")
        print(f"{'tendons':9s} {'passive':7s} {'soleus BW r/l':>14s} {'gastroc BW r/l':>15s} "
              f"{'soleus_r l/l_opt':>17s} {'gasmed_r l/l_opt':>17s} {'stretch mm sol/gm':>18s} "
              f"{'ankle res.':>10s} {'iter':>4s} {'s':>5s}")
        for passive in (False, True):
            for compliant in (False, True):
                label = f"{'compliant' if compliant else 'rigid'}_{passive}"
                config = work / f"{label}.yaml"
                tendons = "[" + ", ".join(PLANTARFLEXORS) + "]" if compliant else "[]"
                config.write_text(f"muscles:\n  passive_forces: {str(passive).lower()}\n"
                                  f"  compliant_tendons: {tendons}\n")
                begin = time.perf_counter()
                report = run_muscles(out / "id", out / label, config_path=config, quiet=True).report
                wall = time.perf_counter() - begin
                peaks = report["peak_forces_bw"]
                lengths = report["fiber_length_range"]
                stretch = report["tendons"].get("peak_stretch_mm", {})
                ankle = max(report["reserves"][f"ankle_angle_{side}"]["share_of_peak_moment"] for side in "rl")
                print(f"{'compliant' if compliant else 'rigid':9s} {str(passive):7s} "
                      f"{peaks['soleus_r']:6.2f} {peaks['soleus_l']:6.2f}  "
                      f"{peaks['gastrocnemius_r']:6.2f} {peaks['gastrocnemius_l']:6.2f}  "
                      f"{lengths['soleus_r'][0]:7.2f}-{lengths['soleus_r'][1]:4.2f}    "
                      f"{lengths['gasmed_r'][0]:7.2f}-{lengths['gasmed_r'][1]:4.2f}    "
                      f"{stretch.get('soleus_r', 0.0):8.1f} {stretch.get('gasmed_r', 0.0):6.1f}   "
                      f"{100 * ankle:8.1f}% {report['tendons']['iterations']:4d} {wall:5.1f}"
                      + ("" if report["tendons"]["converged"] else "  not converged"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
