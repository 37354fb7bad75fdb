"""ARcube skills in the contact simulation (Sec. 5.2.1; issue 13): ORBIT so far.

Seeded ORBIT trials (7 angles x square/diagonal start x --trials; random cube of the |M| = 30
set 1.1-1.3 m away, +-12 deg of start jitter, floor friction 0.6-1.2) executed by the balancing
uBot-6 on wheel odometry.  Per skill: success rate (no fall, no timeout), the rate of landing in
the commanded bin (the hand-built row's most likely outcome, 0.6), the outcome distribution,
median simulated duration (the action cost the thesis sets at 20 + 10 k s) and wall time,
real-time factor, KL(learned || hand-built) of each learned row, the worst balance pitch
error, and how often the camera's aspect after the skill equals the ground truth's.
ORBIT only is uniform-mass here (mass does not enter an orbit).  PUSH, LIFT and FLIP are not
built yet.  Goal: success >= 95%, the commanded bin the most likely outcome.
"""

from __future__ import annotations

import math

import numpy as np
from tqdm import tqdm

from . import BenchResult

DESCRIPTION = __doc__
KEYS = {
    "trials": "ORBIT trials (all angles and starts)",
    "success_rate_min": "lowest success rate over the skills built (ORBIT)",
    "orbit_uniform_success_rate": "ORBIT: fraction without fall or timeout (goal >= 0.95)",
    "orbit_uniform_expected_outcome_rate": "ORBIT: fraction landing in the commanded 45 deg bin (hand-built: 0.6)",
    "orbit_unmodelled_rate": "ORBIT: fraction whose end node is not on the orbit's circle of bins",
    "orbit_duration_median_s": "ORBIT: median simulated duration [s] (thesis cost: 20 + 10 k s)",
    "orbit_wall_median_s": "ORBIT: median wall time per trial [s]",
    "rtf_median": "median real-time factor (simulated / wall), camera at 1 Hz included",
    "kl_learned_vs_handbuilt_max": "largest KL(learned row || hand-built row) [nats] over the ORBIT angles",
    "balance_pitch_max_deg": "worst |pitch - set-point| while acting [deg]",
    "camera_agreement_rate": "fraction of trials whose camera aspect after the skill equals the true node's",
}


def add_arguments(parser) -> None:
    parser.add_argument("--trials", type=int, default=1, help="trials per (angle, start view) (default 1: 14 trials)")
    parser.add_argument("--seed", type=int, default=7, help="base seed (default 7; learn-transitions uses 0)")


def run(args) -> BenchResult:
    from ..belief.learned import hand_built_row, posterior_row
    from ..diagrams.skill_trials import orbit_jobs, orbit_summary, orbit_trial

    if args.trials < 1:
        raise ValueError(f"--trials = {args.trials} must be >= 1")
    jobs = orbit_jobs(args.trials, args.seed)
    recs = [orbit_trial(c, s) for c, s in tqdm(jobs, desc="bench skills: ORBIT trials", unit="trial")]
    ok = [r for r in recs if r["ok"]]
    rows, kls = [], []
    counts, _, _, _ = orbit_summary(recs)
    for k in range(1, 8):
        a = f"ORBIT+{45 * k}"
        mine = [r for r in recs if r["skill"] == a]
        c = counts.get(a, {})
        learned = posterior_row(a, c, 2.0)
        hand = hand_built_row(a)
        kl = float(sum(p * math.log(p / hand[lab]) for lab, p in learned.items() if p > 0))
        kls.append(kl)
        n_ok = sum(r["ok"] for r in mine)
        hits = sum(1 for r in mine if r["ok"] and r["offset"] == 0)
        dist = " ".join(f"{lab[2:]}:{n}" for lab, n in sorted(c.items(), key=lambda kv: int(kv[0][2:])))
        dur = np.median([r["duration_s"] for r in mine if r["ok"]]) if n_ok else math.nan
        rows.append([a, len(mine), n_ok / len(mine), hits / len(mine), dist or "-", float(dur), 20.0 + 10 * k, kl])
    succ = len(ok) / len(recs)
    figures = {
        "trials": float(len(recs)),
        "orbit_uniform_success_rate": succ,
        "success_rate_min": succ,
        "orbit_uniform_expected_outcome_rate": sum(1 for r in ok if r["offset"] == 0) / len(recs),
        "orbit_unmodelled_rate": sum(1 for r in ok if r["offset"] is None) / len(recs),
        "orbit_duration_median_s": float(np.median([r["duration_s"] for r in ok])) if ok else 0.0,
        "orbit_wall_median_s": float(np.median([r["wall_s"] for r in recs])),
        "rtf_median": float(np.median([r["duration_s"] / r["wall_s"] for r in ok])) if ok else 0.0,
        "kl_learned_vs_handbuilt_max": float(max(kls)),
        "balance_pitch_max_deg": float(max(r["max_pitch_error_deg"] for r in recs)),
        "camera_agreement_rate": float(np.mean([r["aspect_after_camera"] == r["aspect_after_truth"] for r in ok]))
        if ok else 0.0,
    }
    notes = [f"success {succ:.0%} (goal >= 95%); commanded bin reached in "
             f"{figures['orbit_uniform_expected_outcome_rate']:.0%} (hand-built row: 60%); camera agreed with the "
             f"poses after {figures['camera_agreement_rate']:.0%} of orbits; worst pitch error "
             f"{figures['balance_pitch_max_deg']:.1f} deg",
             "outcome column: bin offset d:count (d = 0 is the commanded bin)"]
    return BenchResult(["action", "trials", "success", "commanded bin", "outcomes", "median sim [s]",
                        "thesis cost [s]", "KL(learned||hand)"], rows, figures, notes)
