"""ARcube skills in the contact simulation (Sec. 5.2.1; issue 13): ORBIT, PUSH, LIFT and FLIP.

Seeded ORBIT trials (7 angles x square/diagonal start x --trials; random cube of the |M| = 30
set 1.1-1.3 m away, +-12 deg of start jitter, floor friction 0.6-1.2) executed by the balancing
uBot-6 on wheel odometry.  Per skill: success rate (no fall, no timeout), the rate of landing in
the commanded bin (the hand-built row's most likely outcome, 0.6), the outcome distribution,
median simulated duration (the action cost the thesis sets at 20 + 10 k s) and wall time,
real-time factor, KL(learned || hand-built) of each learned row, the worst balance pitch
error, how far PUSH / LIFT / FLIP moved the cube, and how often the camera's aspect after the
skill equals the ground truth's.
ORBIT only is uniform-mass here (mass does not enter an orbit).

PICK-AND-PLACE (Sec. 5.4.3): --place-trials carries of a uniform cube to a second table; placement error
and tilt from the poses.

PUSH, LIFT and FLIP: --manual-trials per (skill, mass class) of :func:`ubot.diagrams.skill_trials.manual_trial`
(uniform; a face insert: top for LIFT and FLIP, a side for PUSH; an edge insert beside it), a
cube on the low table.  The expected outcome is Sec. 5.2.1's (the hand-built row's most likely
node; a side-heavy PUSH: either pivot).  Goal: success >= 95%, the expected outcome the most likely.
"""

from __future__ import annotations

import math

import numpy as np
from tqdm import tqdm

from . import BenchResult

DESCRIPTION = __doc__
KEYS = {
    "trials": "ORBIT trials (all angles and starts)",
    "success_rate_min": "lowest success rate over the skills x mass classes run",
    "orbit_uniform_success_rate": "ORBIT: fraction without fall or timeout (goal >= 0.95)",
    "orbit_uniform_expected_outcome_rate": "ORBIT: fraction landing in the commanded 45 deg bin (hand-built: 0.6)",
    "orbit_unmodelled_rate": "ORBIT: fraction whose end node is not on the orbit's circle of bins",
    "orbit_duration_median_s": "ORBIT: median simulated duration [s] (thesis cost: 20 + 10 k s)",
    "orbit_wall_median_s": "ORBIT: median wall time per trial [s]",
    "rtf_median": "median real-time factor (simulated / wall), camera at 1 Hz included",
    "kl_learned_vs_handbuilt_max": "largest KL(learned row || hand-built row) [nats] over the ORBIT angles and "
                                   "the PUSH / LIFT / FLIP rows by mass position",
    "balance_pitch_max_deg": "worst |pitch - set-point| while acting [deg]",
    "camera_agreement_rate": "fraction of trials whose camera aspect after the skill equals the true node's",
    "manual_trials": "PUSH / LIFT / FLIP trials (all skills and mass classes)",
    **{f"{a}_{m}_{k}": f"{a.upper()} on a {m} cube: {d}" for a in ("push", "lift", "flip")
       for m in ("uniform", "face", "edge")
       for k, d in (("success_rate", "fraction done (no fall, drop, stall)"),
                    ("expected_outcome_rate", "fraction ending in the outcome Sec. 5.2.1 describes"))},
    **{f"{a}_cube_moved_{k}_cm": f"{a.upper()}: {k} horizontal distance the cube's centre moved over all its "
       f"trials, failed ones included [cm] ({'by design 10-15 cm' if a == 'push' else 'put back where grasped: ideally 0'})"
       for a in ("push", "lift", "flip") for k in ("median", "max")},
    "manual_duration_median_s": "PUSH / LIFT / FLIP: median simulated duration [s] (thesis costs 30 / 45 / 45 s)",
    "pick_and_place_trials": "PICK-AND-PLACE trials (a uniform cube carried to a second table 0.6-0.7 m aside)",
    "pick_and_place_success_rate": "PICK-AND-PLACE: fraction done (no fall, drop, stall)",
    "pick_and_place_error_median_m": "PICK-AND-PLACE: median distance of the placed cube's centre from the target [m]",
    "pick_and_place_error_max_m": "PICK-AND-PLACE: largest placement error [m] over the trials done",
    "pick_and_place_upright_rate": "PICK-AND-PLACE: fraction put down on the face it stood on (tilt < 10 deg)",
}
MANUAL_KEYS = {k for k in KEYS if k.split("_")[0] in ("push", "lift", "flip")} | {"manual_trials",
                                                                                 "manual_duration_median_s"}
PLACE_KEYS = {k for k in KEYS if k.startswith("pick_and_place")}


def optional_keys(args) -> set:
    return (set() if args.manual_trials else MANUAL_KEYS) | (set() if args.place_trials else PLACE_KEYS)


def add_arguments(parser) -> None:
    parser.add_argument("--trials", type=int, default=1, help="trials per (angle, start view) (default 1: 14 trials)")
    parser.add_argument("--seed", type=int, default=7, help="base seed (default 7; learn-transitions uses 0)")
    parser.add_argument("--manual-trials", type=int, default=1,
                        help="trials per (PUSH | LIFT | FLIP, mass class) (default 1: 9 trials; 0: none)")
    parser.add_argument("--place-trials", type=int, default=1,
                        help="PICK-AND-PLACE trials (default 1; 0: none)")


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
        rows.append([a, len(mine), n_ok / len(mine), hits / len(mine), dist or "-", float(dur), 20.0 + 10 * k, kl, math.nan])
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
    if args.manual_trials < 0:
        raise ValueError(f"--manual-trials = {args.manual_trials} must be >= 0")
    manual = []
    if args.manual_trials:
        from ..diagrams.skill_trials import manual_jobs, manual_trial

        jobs = manual_jobs(args.manual_trials, args.seed)
        manual = [manual_trial(c, s) for c, s in tqdm(jobs, desc="bench skills: PUSH/LIFT/FLIP trials", unit="trial")]
    for a in ("PUSH", "LIFT", "FLIP"):
        for m in ("uniform", "face", "edge"):
            mine = [r for r in manual if r["skill"] == a and r["mass"] == m]
            if not mine:
                continue
            sr = sum(r["ok"] for r in mine) / len(mine)
            er = sum(r["expected"] for r in mine) / len(mine)
            figures[f"{a.lower()}_{m}_success_rate"] = sr
            figures[f"{a.lower()}_{m}_expected_outcome_rate"] = er
            figures["success_rate_min"] = min(figures["success_rate_min"], sr)
            outs = {}
            for r in mine:
                key = "failed" if not r["ok"] else ("expected" if r["expected"] else f"node {r['node_after']}")
                outs[key] = outs.get(key, 0) + 1
            dur = np.median([r["duration_s"] for r in mine if r["ok"]]) if any(r["ok"] for r in mine) else math.nan
            thesis = 30.0 if a == "PUSH" else 45.0
            moved = [100 * r["cube_moved_m"] for r in mine]
            rows.append([f"{a} ({m})", len(mine), sr, er, " ".join(f"{k}:{n}" for k, n in outs.items()), float(dur),
                         thesis, math.nan, float(np.median(moved)) if moved else math.nan])
        moved = [100 * r["cube_moved_m"] for r in manual if r["skill"] == a]
        if moved:
            figures[f"{a.lower()}_cube_moved_median_cm"] = float(np.median(moved))
            figures[f"{a.lower()}_cube_moved_max_cm"] = float(max(moved))
    if manual:
        from ..diagrams.skill_trials import manual_summary

        m_counts, _, _, _ = manual_summary(manual)
        for key, c in sorted(m_counts.items()):
            learned = posterior_row(key, c, 2.0)
            hand = hand_built_row(key)
            kl = float(sum(p * math.log(p / hand[lab]) for lab, p in learned.items() if p > 0))
            kls.append(kl)
            rows.append([f"  row {key}", sum(c.values()), math.nan, math.nan,
                         " ".join(f"{lab}:{n}" for lab, n in sorted(c.items())) or "-", math.nan, math.nan, kl, math.nan])
        figures["kl_learned_vs_handbuilt_max"] = float(max(kls))
        figures["manual_trials"] = float(len(manual))
        ok_m = [r for r in manual if r["ok"]]
        figures["manual_duration_median_s"] = float(np.median([r["duration_s"] for r in ok_m])) if ok_m else 0.0
        figures["balance_pitch_max_deg"] = float(max(figures["balance_pitch_max_deg"],
                                                     *(r["max_pitch_error_deg"] for r in manual)))
        figures["rtf_median"] = float(np.median([r["duration_s"] / r["wall_s"] for r in ok + ok_m
                                                 if r["wall_s"] > 0])) if ok + ok_m else 0.0
    if args.place_trials < 0:
        raise ValueError(f"--place-trials = {args.place_trials} must be >= 0")
    if args.place_trials:
        from ..diagrams.skill_trials import place_jobs, place_trial

        places = [place_trial(c, s) for c, s in tqdm(place_jobs(args.place_trials, args.seed),
                                                     desc="bench skills: PICK-AND-PLACE trials", unit="trial")]
        done = [r for r in places if r["ok"]]
        sr = len(done) / len(places)
        errors = [r["place_error_m"] for r in done]
        figures.update({"pick_and_place_trials": float(len(places)), "pick_and_place_success_rate": sr,
                        "pick_and_place_error_median_m": float(np.median(errors)) if errors else 0.0,
                        "pick_and_place_error_max_m": float(max(errors)) if errors else 0.0,
                        "pick_and_place_upright_rate": sum(r["tilt_deg"] < 10 for r in done) / len(places)})
        figures["success_rate_min"] = min(figures["success_rate_min"], sr)
        figures["balance_pitch_max_deg"] = float(max(figures["balance_pitch_max_deg"],
                                                     *(r["max_pitch_error_deg"] for r in places)))
        rows.append(["PICK-AND-PLACE", len(places), sr, math.nan,
                     " ".join(f"{100 * r['place_error_m']:.0f}cm/{r['tilt_deg']:.0f}deg" if r["ok"] else "failed"
                              for r in places),
                     float(np.median([r["duration_s"] for r in done])) if done else math.nan, math.nan, math.nan,
                     math.nan])
    notes = [f"ORBIT success {succ:.0%}, lowest success of any skill x mass class "
             f"{figures['success_rate_min']:.0%} (goal >= 95%); ORBIT's commanded bin reached in "
             f"{figures['orbit_uniform_expected_outcome_rate']:.0%} (hand-built row: 60%); camera agreed with the "
             f"poses after {figures['camera_agreement_rate']:.0%} of orbits; worst pitch error "
             f"{figures['balance_pitch_max_deg']:.1f} deg",
             "outcome column: bin offset d:count (d = 0 is the commanded bin); for PUSH/LIFT/FLIP: expected "
             "(Sec. 5.2.1's outcome), node N (another outcome), failed; PICK-AND-PLACE: placement error / tilt",
             "rows 'SKILL|mass position': the outcomes of the learnable trials (uniform, face insert) and "
             "KL(posterior row || hand-built row)"]
    return BenchResult(["action", "trials", "success", "expected outcome", "outcomes", "median sim [s]",
                        "thesis cost [s]", "KL(learned||hand)", "median cube moved [cm]"], rows, figures, notes)
