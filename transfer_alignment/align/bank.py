"""``model: auto``: a bank of candidate error models run side by side on one synchronised
stream, weighted by their innovation likelihood (multiple-model adaptive estimation, MMAE).

Each candidate of ``bank_models`` is a full :class:`~.loop.ErrorStateLoop` with its own model
(its own strapdown, filter and feedback), fed the same released slave samples and the same
master pairs.  After every update each weight is multiplied by the Gaussian likelihood of its
innovation, ``w_i <- w_i N(nu_i; 0, S_i)`` with ``S_i = H P_used H^T + R`` (nominal R),
normalised, then mixed with a floor, ``w <- floor + (1 - n floor) w``: no weight falls below
``WEIGHT_FLOOR``, so a candidate that fitted worse for a while can come back.  The likelihoods
are compared on the measurement rows every candidate has (east and north velocity and the
three attitude rows when a 12-state candidate sits beside a full one; all six between full
models): the marginal of the common rows, sub-vector of nu and sub-matrix of S.

Why MMAE and not IMM: the candidates are hypotheses about constant properties of the
installation (is the mount rigid or does it flex), not modes the vehicle switches between;
IMM's Markov switching and state mixing model the latter, and mixing states of different
layouts would need a common state.  The floor is the only "switching" kept: it keeps the bank
responsive if the truth is none of the candidates exactly.

Published (:meth:`ModelBank.output`): the weighted means of the total misalignment, the
biases and the installation states every candidate has, with standard deviations from
``sum w_i (P_i + (x_i - x)^2)`` on the diagonal (the spread of the means included); the slave
navigation, xi, innovation, flexure states and filter counters of the most probable candidate;
the weights in ``AlignmentOutput.model_weights``.  The state machine's ALIGNED criteria read
the blended standard deviations (:meth:`ModelBank.std_si`).  A failed candidate fails the bank
(the aligner restarts every candidate from the master).
"""
from __future__ import annotations

import math

import numpy as np

from . import params as P
from .averaging import observe_all
from .loop import Epoch, ErrorStateLoop
from .stepping import SlaveRows
from .sync import MasterAt
from .types import AlignmentOutput, AlignmentState, ImuSample
from .verdict import Verdict
from ..filters import lapack
from ..nav import attitude as att

#: Lowest weight of a candidate.
WEIGHT_FLOOR = 1e-3

#: (value, std) fields of every candidate's estimates that the bank blends.
_PAIRS = (("phi_enu", "phi_std"), ("gyro_bias_flu", "gyro_bias_std_flu"),
          ("accel_bias_flu", "accel_bias_std_flu"))


def _numbers(v) -> list:
    """The numbers of an estimate (a vector or a scalar) as a flat list of floats."""
    return v.tolist() if type(v) is np.ndarray and v.ndim == 1 else np.ravel(v).tolist()


def candidate_params(params: dict) -> dict[str, dict]:
    """Candidate name -> its parameters (``params`` with ``model`` replaced)."""
    return {name: {**params, "model": name} for name in P.bank_candidates(params)}


def update_weights(w: np.ndarray, log_lik: np.ndarray, floor: float = WEIGHT_FLOOR) -> np.ndarray:
    """Weights ``w`` (sum 1) times the likelihoods exp(``log_lik``), normalised, mixed with
    ``floor``: every weight >= floor, their sum 1."""
    lw = np.log(w) + log_lik
    v = np.exp(lw - lw.max())
    v /= v.sum()
    return floor + (1.0 - len(w) * floor) * v


def gaussian_log_lik(nu: np.ndarray, S: np.ndarray) -> float:
    """log N(nu; 0, S) (LAPACK Cholesky factor and triangular solve: numpy's linalg costs
    more in its checks than in the arithmetic at these sizes)."""
    c, info = lapack.dpotrf(S, lower=1, clean=1)
    if info != 0:
        raise np.linalg.LinAlgError("innovation covariance not positive definite")
    y = lapack.dtrtrs(c, nu, lower=1)[0]
    return float(-0.5 * (y @ y) - np.log(np.diag(c)).sum() - 0.5 * len(nu) * math.log(2 * math.pi))


def blend(w: np.ndarray, means: list, stds: list) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean and std of per-candidate ``means`` and ``stds`` (same shape each):
    x = sum w_i x_i, var = sum w_i (std_i^2 + (x_i - x)^2)."""
    m = np.asarray(means, dtype=float)
    s = np.asarray(stds, dtype=float)
    shape = (-1,) + (1,) * (m.ndim - 1)
    x = (w.reshape(shape) * m).sum(axis=0)
    var = (w.reshape(shape) * (s ** 2 + (m - x) ** 2)).sum(axis=0)
    return x, np.sqrt(var)


class SharedMaster:
    """The master as the candidates read it for master_averaging: they step the same stamps
    with the same delay, so the samples within a step's window are interpolated once for all
    (:meth:`within`, per slave step), and the master rate at a held sample's stamp is read
    once for all (:meth:`rate_at`, per epoch: :meth:`new_epoch`)."""

    def __init__(self):
        self._buffer = self._rate_source = self._window = None
        self._rates: dict = {}

    def new_step(self, buffer, rate_source) -> None:
        """A slave step with the master ``buffer`` (align/sync.py) and the pairing's
        ``master_gyro_at``."""
        self._buffer, self._rate_source, self._window = buffer, rate_source, None

    def new_epoch(self) -> None:
        """Forget the rates read (master rates may have come since)."""
        self._rates.clear()

    def within(self, t0: float, t1: float) -> list:
        """``MasterBuffer.within``, once per window and step."""
        if self._window is None or self._window[0] != (t0, t1):
            self._window = (t0, t1), self._buffer.within(t0, t1)
        return self._window[1]

    def rate_at(self, t: float):
        """``Pairing.master_gyro_at(t)``, once per stamp and epoch."""
        rates = self._rates
        if t not in rates:
            rates[t] = self._rate_source(t)
        return rates[t]


def _common_rows(layouts) -> list[np.ndarray]:
    """Per layout, the indices of the measurement rows every layout has (velocity E, N, and U
    when all are full; the attitude rows)."""
    nv = min(L.meas_velocity.stop - L.meas_velocity.start for L in layouts)
    return [np.r_[np.arange(L.meas_velocity.start, L.meas_velocity.start + nv),
                  np.arange(L.meas_attitude.start, L.meas_attitude.stop)] for L in layouts]


class ModelBank:
    """The candidates of ``bank_models`` as one loop, with the interface of
    :class:`~.loop.ErrorStateLoop` the aligner uses (``params``: validated, ``model`` auto;
    ``s``, ``m``: the first released slave sample and the master read at its stamp)."""

    def __init__(self, params: dict, s: ImuSample, m: MasterAt):
        self.params = params
        cands = candidate_params(params)
        self.names = list(cands)
        #: the slave rows of the epoch, formed once for every candidate (align/stepping.py).
        self._steps = SlaveRows(params["slave_imu_sampling"], s)
        self.loops = [ErrorStateLoop(p, s, m, self._steps) for p in cands.values()]
        #: stamp of the latest epoch (s).
        self._t_epoch = s.t
        self.weights = np.full(len(self.loops), 1.0 / len(self.loops))
        self._rows = _common_rows([lp.layout for lp in self.loops])
        #: per candidate, the index of the common rows' sub-matrix of S (np.ix_).
        self._rows_ix = [np.ix_(r, r) for r in self._rows]
        self._master = SharedMaster()
        #: the candidates' residual averages (align/averaging.py), and whether they read the
        #: master at the same times (no candidate estimates a delay: every delay_s stays 0).
        self._averages = [lp.average for lp in self.loops]
        self._one_delay = all(lp.layout.delay is None for lp in self.loops)
        for lp in self.loops:
            # the shared master rate reader, as ErrorStateLoop.observe_master sets it, also for
            # the samples held for all candidates at once (:meth:`observe_master`).
            lp._gyro_at = self._master.rate_at
        self._best = 0
        #: :meth:`_blended`'s result of this epoch, and whether every candidate was
        #: free-inertial when it was formed (then nothing it reads changes at later epochs:
        #: no predict, no update, no weighing; it is kept until a restore or set_params).
        self._cache: tuple[dict, np.ndarray] | None = None
        self._cache_frozen = False
        #: :meth:`_blend`'s (common extra states, spans of the blended quantities), once.
        self._plan: tuple | None = None

    # ---------------------------------------------------------------- the best candidate's
    @property
    def best(self) -> ErrorStateLoop:
        """The most probable candidate."""
        return self.loops[self._best]

    @property
    def layout(self):
        return self.best.layout

    @property
    def last_diag(self):
        return self.best.last_diag

    @property
    def delay_s(self) -> float:
        return self.loops[self._best].delay_s

    @property
    def t_prev(self) -> float:
        return self._steps.t_prev

    @property
    def t_start(self) -> float:
        return self.best.t_start

    @property
    def last_dt(self) -> float:
        return self._steps.last_dt

    @property
    def free_inertial(self) -> bool:
        return self.loops[self._best].free_inertial

    @property
    def healthy(self):
        return self.best.healthy

    @healthy.setter
    def healthy(self, value) -> None:
        for lp in self.loops:
            lp.healthy = value

    @property
    def filter(self):
        """The most probable candidate's filter."""
        return self.best.filter

    @property
    def noise_sources(self) -> dict[str, str]:
        return self.best.noise_sources

    @property
    def master_gyro_cov(self):
        return self.best.master_gyro_cov

    @master_gyro_cov.setter
    def master_gyro_cov(self, value) -> None:
        """The master rate covariance of the epoch's pairing, for every candidate."""
        for lp in self.loops:
            lp.master_gyro_cov = value

    @property
    def model_weights(self) -> dict[str, float]:
        return dict(zip(self.names, self.weights.tolist()))

    # ---------------------------------------------------------------- the loop's interface
    def master_time(self, t: float) -> float:
        return self.best.master_time(t)

    def step(self, s: ImuSample) -> bool:
        """Every candidate's :meth:`~.loop.ErrorStateLoop.step` (the same epoch schedule: same
        stamps and update rate): the sample's row formed once, integrated by every candidate
        when the epoch is due."""
        steps = self._steps
        if steps.add(s, self._t_epoch, self.params["update_rate_hz"]):
            for lp in self.loops:
                lp.sins                       # the epoch's rows integrated
            steps.restart()
            return True
        return False

    def observe_master(self, master, gyro_at) -> None:
        """Every candidate's :meth:`~.loop.ErrorStateLoop.observe_master`: one step for all
        (averaging.observe_all) when they read the same master samples with the same rows,
        else each on the shared master reads (:class:`SharedMaster`)."""
        shared = self._master
        shared.new_step(master, gyro_at)
        loops = self.loops
        if self._one_delay:
            # The same master samples for all: their MasterAverage.observe in one step
            # (averaging.observe_all) when they have integrated the same rows (j: the row
            # naming the navigation at this stamp, -1 when every row is integrated); else
            # each its own, the window read again (MasterBuffer.within: the same samples).
            avgs = self._averages
            t, d = self._steps.t_prev, loops[0].delay_s
            masters = master.within(avgs[0].t_prev + d, t + d)
            j = -1
            if masters or avgs[0].interpolating:
                unfed = {lp._unfed() for lp in loops}
                j = unfed.pop() - 1 if len(unfed) == 1 else -1
            if observe_all(avgs, masters, d, t, j):
                return
        rate_at = shared.rate_at
        for lp in loops:
            lp.observe_master(shared, rate_at)

    def nav_finite(self) -> bool:
        return all(lp.nav_finite() for lp in self.loops)

    def epoch(self, t: float, m: MasterAt | None, gyro_m, timing=None) -> Epoch:
        """Every candidate's epoch with the same master; the weights updated from the
        likelihoods of their innovations; the most probable candidate's Epoch (the first
        failure, named, when one failed)."""
        if not self._cache_frozen:
            self._cache = None
        self._t_epoch = t
        self._master.new_epoch()
        healthy = [lp.healthy for lp in self.loops]
        eps = [lp.epoch(t, m, gyro_m, timing) for lp in self.loops]
        weigh = m is not None and not self.free_inertial and not any(ep.coasted for ep in eps)
        ll = np.zeros(len(eps))
        for i, (lp, r, ix, ep) in enumerate(zip(self.loops, self._rows, self._rows_ix, eps)):
            if weigh and not ep.failure:
                try:
                    ll[i] = gaussian_log_lik(lp.innovation[r], lp.innovation_cov[ix])
                except np.linalg.LinAlgError as err:     # its P no longer a covariance
                    eps[i] = ep._replace(failure=("filter_failures_numerical", str(err)))
        for name, ep in zip(self.names, eps):
            if ep.failure:
                # The last healthy state is the bank's: the epoch before, for every candidate.
                for lp, h in zip(self.loops, healthy):
                    lp.healthy = h
                key, reason = ep.failure
                return ep._replace(failure=(key, f"{name}: {reason}"))
        if weigh:
            self.weights = update_weights(self.weights, ll)
            self._best = int(np.argmax(self.weights))
        return eps[self._best]

    def end_alignment(self) -> None:
        self._forget()
        for lp in self.loops:
            lp.end_alignment()

    def restore_healthy(self) -> bool:
        self._forget()
        return all([lp.restore_healthy() for lp in self.loops])

    def set_params(self, params: dict) -> None:
        self._forget()
        self.params = params
        for lp, p in zip(self.loops, candidate_params(params).values()):
            lp.set_params(p)

    # ---------------------------------------------------------------- blended outputs
    def _forget(self) -> None:
        """Drop :meth:`_blended`'s result (the candidates' states are about to change)."""
        self._cache, self._cache_frozen = None, False

    def _blended(self) -> tuple[dict, np.ndarray]:
        """The blended estimate fields (:meth:`_blend`) and the best candidate's SI standard
        deviations with the blended attitude, gyro and accelerometer blocks."""
        if self._cache is not None:
            return self._cache
        sds = [lp.std_si() for lp in self.loops]
        ests = [lp.estimates(sd) for lp, sd in zip(self.loops, sds)]
        fields, sd_blocks = self._blend(ests)
        sd = sds[self._best]                  # std_si's copy
        L = self.layout
        for block, value in zip((L.attitude, L.gyro_drift, L.accel_bias), sd_blocks):
            sd[block] = value
        self._cache = fields, sd
        self._cache_frozen = all(lp.free_inertial for lp in self.loops)
        return self._cache

    def _blend(self, ests: list[dict]) -> tuple[dict, tuple]:
        """The blended estimate fields of the candidates' :meth:`~.loop.ErrorStateLoop.
        estimates` ``ests`` (the best candidate's extra states where not every candidate has
        them) and the SI std blocks (attitude, gyro drift, accelerometer bias) in the best
        candidate's layout."""
        if self._plan is None:
            # The extra states every candidate has, and where each blended quantity lies
            # (start, size, shape) in a candidate's row: fixed by the layouts.
            common = sorted(set.intersection(*(set(e["extra"]) for e in ests)))
            first = ests[0]
            spans, i = [], 0
            for m in [first[v] for v, _ in _PAIRS] + [first["extra"][k][0] for k in common]:
                spans.append((i, np.size(m), np.shape(m)))
                i += np.size(m)
            self._plan = common, spans
        common, spans = self._plan
        # (mean, std) of every blended quantity of each candidate, blended in one call laid
        # end to end (element by element the same arithmetic as one call each).
        means, stds = [], []
        for e in ests:
            extra = e["extra"]
            row_m, row_s = [], []
            for m, sd in [(e[v], e[s]) for v, s in _PAIRS] + [extra[k] for k in common]:
                row_m += _numbers(m)
                row_s += _numbers(sd)
            means.append(row_m)
            stds.append(row_s)
        x, sd = blend(self.weights, means, stds)
        blended = [(x[i:i + k].reshape(shape)[()], sd[i:i + k].reshape(shape)[()])
                   for i, k, shape in spans]
        fields = {}
        for (v, s), (mean, std) in zip(_PAIRS, blended):
            fields[v], fields[s] = mean, std
        extra = dict(ests[self._best]["extra"])
        extra.update(zip(common, blended[len(_PAIRS):]))
        fields["extra"] = extra
        L = self.layout
        acc = np.abs(att.flu_to_rfu(fields["accel_bias_std_flu"]))
        return fields, (fields["phi_std"], np.abs(att.flu_to_rfu(fields["gyro_bias_std_flu"])),
                        acc[:L.accel_bias.stop - L.accel_bias.start])

    def std_si(self) -> np.ndarray:
        """Standard deviations (SI) in the best candidate's layout, the attitude, gyro drift
        and accelerometer bias blocks blended (the machine's ALIGNED criteria read these)."""
        return self._blended()[1]

    def output(self, t: float, state: AlignmentState, reason: str, diagnostics: dict,
               verdict: Verdict, sd: np.ndarray) -> AlignmentOutput:
        """The blended output at ``t`` (module docstring) with the caller's state, reason,
        diagnostics and verdict (``sd``: :meth:`std_si`, already in it)."""
        fields = {**self._blended()[0], "model_weights": self.model_weights}
        return self.best.output_with(t, state, reason, diagnostics, verdict, fields)
