"""Does the filter's model learn as the participant does? Its learning path with the participant's
own parameters, and where the likelihood of one parameter peaks (a diagnosis of the model, not
of the sampling).

One session of ``--preset`` (random curriculum, session seed ``--seed``) is recorded with the
participant's true W_hat after every trial. The co-adapted kernel
(:func:`core.filter.coadapt_kernels.coadapt_trial`) then runs one particle per point of a grid of
``--param`` around the participant's true value (``--span`` log units either side, ``--points``
points), every other parameter at the truth (``--param gauge``: a grid of log c along the gauge,
eta -> c eta, mu -> mu / c, k_P -> k_P / sqrt c and W_hat -> W_hat / sqrt c, which the command
law cannot see and only learning tells apart), all of them starting at the true W_hat after trial
1 (trials 2 on): no trial drift, no resampling, expected learning, and G held at the truth's
(so each particle's likelihood is its own). Each particle's W_hat is then the path the filter's
model predicts for those parameters, and its accumulated log weight is their log likelihood.

Printed at chosen trials: the participant's true FME, the FME of the path at the true
parameters, and the likelihood's mean and SD of ``--param`` in log units relative to the truth
(flat prior over the grid). A model that learns as the participant does has its path on the true
FME and the likelihood's mean within about one SD of 0.

    python benchmarks/learning_path.py [--preset kamboj2024-s03] [--seed 1] [--trials 480]
        [--param k_P|gauge] [--span 0.5] [--points 41]
"""
from __future__ import annotations

import argparse

import numpy as np

from core.filter import FilterSettings
from core.filter.coadapt import PARAM_NAMES
from core.filter.coadapt_kernels import GAUGE, coadapt_trial
from core.filter.particle import sample_steps
from core.model import fme
from sessions.resources import load_preset

from coadapt_accuracy import record_with_w_hat  # noqa: E402  (benchmarks/ is on sys.path)

SHOWN = (2, 5, 10, 20, 40, 80, 160, 240, 320, 400, 479)  #: trials printed (0-based)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="kamboj2024-s03")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--trials", type=int, default=480)
    ap.add_argument("--param", default="k_P", choices=PARAM_NAMES + ("gauge",))
    ap.add_argument("--span", type=float, default=0.5, help="log units either side of the truth")
    ap.add_argument("--points", type=int, default=41)
    args = ap.parse_args()
    preset = load_preset(args.preset)
    mapping, trials, truth, w_true = record_with_w_hat(args.preset, args.seed, args.trials)
    p = preset.params.as_array()
    W, D, phi = mapping.W, mapping.D, mapping.phi
    offsets = np.linspace(-args.span, args.span, args.points)
    centre = int(np.argmin(np.abs(offsets)))
    theta = np.tile(np.log(p[:6]), (args.points, 1))
    w_hat = np.tile(w_true[0], (args.points, 1, 1))
    if args.param == "gauge":
        theta += offsets[:, None] * GAUGE[None, :] * 1.5  # GAUGE is the unit vector (0, 1, -1, -1/2, 0, 0) / 1.5
        w_hat *= np.exp(-offsets / 2)[:, None, None]
    else:
        theta[:, PARAM_NAMES.index(args.param)] += offsets
    logw = np.zeros(args.points)
    sigma_rad = FilterSettings().sigma_rad
    truth_of = "log c = 0" if args.param == "gauge" else f"{p[PARAM_NAMES.index(args.param)]:.4g}"
    print(f"{args.preset} seed {args.seed}: {args.param} = {truth_of} (true), grid of {args.points} "
          f"over +-{args.span} log units; the path from the true W_hat after trial 1")
    print("trial | true FME | path FME at the truth | likelihood of log " + args.param + " - truth: mean (SD)")
    for k in range(1, len(trials)):
        t, q, x, target = trials[k]
        x = np.ascontiguousarray(x, dtype=float)
        z_obs = np.ascontiguousarray(q @ phi.T)
        steps = sample_steps(np.asarray(t, dtype=float), p[-1], FilterSettings().max_gap_steps)
        ew = np.sqrt(p[1]) * w_true[k - 1]  # G of the truth at the trial's start (sqrt(eta) W_hat)
        g = np.sum(ew * ew, axis=0)
        coadapt_trial(p, W, D, sigma_rad, 0.0, 1.0, z_obs, x, steps, np.asarray(target, dtype=float), w_hat,
                      theta, logw, np.uint64(k), 0.0, 0.0, 0.0, 0.0, 0.9, np.zeros(6), 0.0, False, 0.0,
                      w_true[0].reshape(8), True, False, g, np.zeros(1))
        if k in SHOWN or k == len(trials) - 1:
            w = np.exp(logw - logw.max())
            w /= w.sum()
            mean = float(w @ offsets)
            sd = float(np.sqrt(w @ (offsets - mean) ** 2))
            path = fme(mapping.C, w_hat[centre], phi)
            print(f"{k:5d} | {truth[k]:.3f} | {path:.3f} | {mean:+.3f} ({sd:.3f})")


if __name__ == "__main__":
    main()
