"""The co-adapted filter's tempered start (core.filter.tempered_start) against an independent
posterior: the same likelihood evaluated on a grid, normalised by quadrature."""
from __future__ import annotations

import numpy as np
import pytest

from core.errors import EstimatorError
from core.filter import FilterSettings
from core.filter.coadapt import PARAM_NAMES, CoadaptSettings, CoadaptiveFilter, ParamPrior
from core.filter.coadapt_kernels import coadapt_trial
from core.filter.particle import scaled_rotations, trial_seed
from tests.core.test_filter import PARAMS, W_HAT0, simulated_session

LEARN = ("mu", "sigma_u")  #: what the first trial informs from a near-zero W_hat(0)
SD = 0.3  #: the prior's SD of both logs


@pytest.fixture(scope="module")
def session():
    return simulated_session(1, seed=3)


def make(session, n, start_trials, seed=1, settings=None):
    phi, W, C, _, _ = session
    prior = ParamPrior(tuple(np.log(PARAMS.as_array()[:6])), tuple(SD if p in LEARN else 0.0 for p in PARAM_NAMES))
    settings = settings or FilterSettings(n_particles=n, prior="preset", prior_std=0.0)
    return CoadaptiveFilter(PARAMS, W_HAT0, phi, W, C, prior, settings,
                            CoadaptSettings(learn=LEARN, start_trials=start_trials), seed=seed)


def grid_posterior(f, trial, size=41, centre=None, half=None):
    """The posterior of the two LEARN logs after the trial on a size x size grid: every grid
    point's likelihood by one pass of the kernel (all share W_hat(0) and eta, so no particle's
    likelihood depends on the others'), times the prior. Returns (axes, probabilities)."""
    a, b = (PARAM_NAMES.index(n) for n in LEARN)
    own = np.log(PARAMS.as_array()[:6])
    centre = own[[a, b]] if centre is None else centre
    half = np.array([4 * SD, 4 * SD]) if half is None else half
    axes = [np.linspace(c - h, c + h, size) for c, h in zip(centre, half)]
    ka, kb = np.meshgrid(*axes, indexing="ij")
    theta = np.tile(own, (ka.size, 1))
    theta[:, a], theta[:, b] = ka.ravel(), kb.ravel()
    x, z, steps = f.observations(0, *trial[:3])
    w_hat = np.ascontiguousarray(np.broadcast_to(W_HAT0, (len(theta), 2, 4)))
    logw = np.zeros(len(theta))
    st, co = f.settings, f.coadapt
    coadapt_trial(f._p, f.W, f.D, st.sigma_rad, co.outlier_prob, co.outlier_rad, z, x, steps,
                  np.asarray(trial[3], dtype=float), w_hat, np.ascontiguousarray(theta), logw,
                  np.uint64(trial_seed(f.seed, 0)), 0.0, 0.0, 0.0, 0.0, 1.0, np.zeros(6), 0.0, False, 0.0, np.zeros(8),
                  True, False, np.full(4, np.nan), np.zeros(1))
    logp = logw - 0.5 * (((theta[:, a] - own[a]) / SD) ** 2 + ((theta[:, b] - own[b]) / SD) ** 2)
    p = np.exp(logp - logp.max()).reshape(ka.shape)
    return axes, p / p.sum()


def marginal_summary(axis, p):
    """Mean, 5 % and 95 % quantile of a marginal on a grid (linear interpolation of the CDF)."""
    cdf = np.cumsum(p) - 0.5 * p
    return float(axis @ p), float(np.interp(0.05, cdf, axis)), float(np.interp(0.95, cdf, axis))


def test_the_start_samples_the_posterior_of_the_first_trial(session):
    """After the first trial, the tempered start's cloud of (mu, sigma_u) has the grid
    posterior's mean and 5 % / 95 % quantiles of each log, within a fifth of the posterior SD
    (the Monte Carlo error of 2000 particles moved by Metropolis-Hastings), for each of three
    seeds."""
    trial = session[3][0]
    f = make(session, 2000, 1)
    axes, p = grid_posterior(f, trial)
    # refine the grid around the posterior (the first grid only finds it)
    means = [axes[0] @ p.sum(1), axes[1] @ p.sum(0)]
    sds = [np.sqrt((axes[0] - means[0]) ** 2 @ p.sum(1)), np.sqrt((axes[1] - means[1]) ** 2 @ p.sum(0))]
    axes, p = grid_posterior(f, trial, size=81, centre=np.array(means), half=6 * np.array(sds))
    ref = [marginal_summary(axes[0], p.sum(1)), marginal_summary(axes[1], p.sum(0))]
    sds = [np.sqrt((axes[0] - ref[0][0]) ** 2 @ p.sum(1)), np.sqrt((axes[1] - ref[1][0]) ** 2 @ p.sum(0))]
    assert max(sds) < 0.7 * SD, "the trial must inform the parameters for the test to mean something"
    cols = [PARAM_NAMES.index(n) for n in LEARN]
    for seed in (1, 2, 3):
        f = make(session, 2000, 1, seed=seed)
        est = f.update(0, *trial)
        assert est.resampled >= 2, "the start must temper in more than one step"
        _, values, weights = f.params_cloud()
        logs = np.log(values[:, cols])
        for k in range(2):
            got = (weights @ logs[:, k], *np.quantile(logs[:, k], [0.05, 0.95]))
            np.testing.assert_allclose(got, ref[k], atol=0.2 * sds[k], err_msg=f"seed {seed}, {LEARN[k]}")


def test_the_start_lasts_its_trials_and_hands_its_cloud_to_the_sequential_filter():
    """start_trials = 2: the first two estimates come from the start (equal weights, ESS = N),
    the third from the sequential kernel; the rotation prior's latents are the uniform scale
    and angle of prior_cloud (W_hat(0) = s R(theta) W plus the offsets)."""
    session = simulated_session(3, seed=4)
    phi, W, C, data, _ = session
    f = make(session, 400, 2, settings=FilterSettings(n_particles=400))
    start = f._start
    radius, angle = np.hypot(start.lat[:, 0], start.lat[:, 1]), np.arctan2(start.lat[:, 1], start.lat[:, 0])
    assert 0 < radius.min() and radius.max() < f.settings.prior_scale_max
    np.testing.assert_allclose(start.w_hat0(start.lat), scaled_rotations(W, radius, angle)
                               + start.lat[:, 2:].reshape(-1, 2, 4))
    assert np.std(start.lat[:, 2:]) == pytest.approx(f.settings.prior_std, rel=0.1)
    ests = [f.update(k, *data[k]) for k in range(3)]
    assert ests[0].ess == ests[1].ess == 400 and f._start is None
    assert ests[2].ess < 400  # weighted by the sequential kernel
    w_hat, _, weights = f.params_cloud()
    assert np.all(np.isfinite(w_hat)) and weights.sum() == pytest.approx(1.0)


def test_bad_start_settings_raise():
    with pytest.raises(EstimatorError, match="start_trials"):
        CoadaptSettings(start_trials=-1)
    with pytest.raises(EstimatorError, match="start_moves"):
        CoadaptSettings(start_moves=0)
    with pytest.raises(EstimatorError, match="start_trials"):
        CoadaptSettings(start_trials=1.5)
    with pytest.raises(EstimatorError, match="expected_learning"):
        CoadaptSettings(expected_learning=False, start_trials=1)
    assert CoadaptSettings(expected_learning=False).start_trials == 0  # off by default
