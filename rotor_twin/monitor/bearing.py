"""Bearing-fault scoring on one squared-envelope spectrum (pure functions).

For each fault family (outer race at BPFO, inner race at BPFI, ball at 2 x BSF, cage at FTF):

1. **Fundamental**: the strongest local maximum of the spectrum within +-``harmonic_tol``
   (2 %) of the kinematic frequency ``F``, skipping lines that coincide with a shaft
   harmonic ``n x`` (or with a line already explained by a stronger family).
2. **Harmonics** ``k = 2 .. n_harmonics``: the strongest local maximum within +-2 % of
   ``k F`` *and* within a narrow tolerance of ``k f1`` (``f1`` = the fundamental found):
   the lines must form one harmonic series.
3. **Score** ``= min(s1, max_k s_k)``: the fundamental *and* at least one harmonic must
   stand out of the noise floor (``s = 10 log10(P / median floor)`` dB).
4. **Modulation** ``= line amplitude / mean squared envelope`` (0..2): a
   localized defect makes the band's energy arrive in bursts at the fault rate, so its
   lines carry a large fraction of the band's power; a weak periodic ripple does not.
   Like the score, it is taken as ``min(m1, max_k m_k)``: an impulse train has a rich
   harmonic series of comparable lines, a smooth periodic ripple (e.g. the varying
   compliance of a healthy bearing) has a strong fundamental and weak harmonics.
5. **Confirmation**: inner race needs a +-1x sideband around a series line (the defect turns
   with the shaft through the load zone), ball needs a +-FTF sideband (the ball turns with
   the cage); outer race needs *clean* harmonics -- no line of its series explained by a
   stronger family. (+-1x sidebands are reported for the outer race but not held against
   it: a rotating unbalance load legitimately modulates an outer-race defect at 1x.)
   Unconfirmed series stop at ``warn``.

Exclusivity: families are ranked by score; lines (and sidebands) of a detected family
are not available to weaker families (e.g. 3 x BPFO ~ 2 x BPFI for the SKF 6205), and a
detected race family also claims its whole 1x comb ``|m f1 + k fr|``: because
``BPFO + BPFI = N fr`` (N balls), a race defect modulated at 1x puts lines exactly on the
other race's frequencies.
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.ndimage import median_filter

from rotor_twin.monitor.alarm import ERROR, OK, WARN

__all__ = ["Line", "FamilyResult", "noise_floor", "find_line", "analyze_spectrum", "FAMILY_ORDER"]

FAMILY_ORDER = ("outer_race", "inner_race", "ball", "cage")


@dataclass
class Line:
    """A spectral line: frequency (Hz, sub-bin), score over the floor (dB), modulation."""

    freq_hz: float
    score_db: float
    modulation: float
    bin: int

    def as_dict(self) -> dict:
        return {
            "frequency_hz": round(self.freq_hz, 3),
            "score_db": round(self.score_db, 2),
            "modulation": round(self.modulation, 4),
        }


@dataclass
class FamilyResult:
    """Evaluation of one fault family in one band (the evidence of a verdict)."""

    fault: str
    nominal_hz: float
    band: tuple
    fundamental: Line | None = None
    harmonics: list = field(default_factory=list)  # Line or None for k = 2..K
    sidebands: list = field(default_factory=list)  # (label, Line)
    sideband_db: float | None = None
    score_db: float | None = None
    modulation: float = 0.0
    confirmed: bool = False
    note: str = ""
    lost_lines: list = field(default_factory=list)  # frequencies claimed by stronger families
    raise_level: int = OK
    hold_level: int = OK

    @property
    def frequency_hz(self) -> float | None:
        return None if self.fundamental is None else self.fundamental.freq_hz

    def rank(self) -> tuple[float, float]:
        """Strength of the evidence: which family explains shared lines better."""
        return (-math.inf if self.score_db is None else self.score_db, self.modulation)

    def level_rank(self) -> tuple:
        """Ordering used to pick the most alarming band."""
        return (self.raise_level, self.hold_level) + self.rank()

    def lines(self) -> list[Line]:
        out = [self.fundamental] + list(self.harmonics) + [sb for _, sb in self.sidebands]
        return [ln for ln in out if ln is not None]

    def as_dict(self) -> dict:
        return {
            "fault": self.fault,
            "nominal_hz": round(self.nominal_hz, 3),
            "frequency_hz": None
            if self.fundamental is None
            else round(self.fundamental.freq_hz, 3),
            "score_db": None if self.score_db is None else round(self.score_db, 2),
            "modulation": round(self.modulation, 4),
            "confirmed": self.confirmed,
            "band_hz": [round(self.band[0], 1), round(self.band[1], 1)],
            "harmonics": [
                None if h is None else h.as_dict() for h in ([self.fundamental] + self.harmonics)
            ],
            "sidebands": [{"which": lab, **ln.as_dict()} for lab, ln in self.sidebands],
            "sideband_db": None if self.sideband_db is None else round(self.sideband_db, 2),
            "note": self.note,
        }


def noise_floor(P: np.ndarray, width: int) -> np.ndarray:
    """Local noise floor of a power spectrum: moving median over ``width`` bins."""
    fl = median_filter(np.asarray(P, dtype=float), size=int(width), mode="nearest")
    pos = P[P > 0]
    tiny = (pos.min() if pos.size else 1.0) * 1e-12
    return np.maximum(fl, tiny)


class _Claims:
    """Sorted frequencies already explained by stronger families; fast proximity test."""

    __slots__ = ("_f",)

    def __init__(self, freqs: Iterable[float] = ()) -> None:
        self._f = sorted(float(g) for g in freqs)

    def __bool__(self) -> bool:
        return bool(self._f)

    def extend(self, freqs: Iterable[float]) -> None:
        self._f = sorted(self._f + [float(g) for g in freqs])

    def near(self, f: float, df: float) -> bool:
        """True if a claimed frequency is within the line tolerance of ``f``."""
        fl = self._f
        i = bisect_left(fl, f)
        for j in (i - 2, i - 1, i, i + 1):
            if 0 <= j < len(fl):
                g = fl[j]
                if abs(f - g) <= max(1.5 * df, 0.003 * g):
                    return True
        return False


class _Spec:
    """One spectrum prepared for line searches (local maxima; floor and log power on demand).

    The noise floor is needed only at the bins of the lines found (a handful per family), so it
    is computed there, lazily, exactly as :func:`noise_floor` would (the same window and rank as
    ``median_filter(mode="nearest")``) instead of a moving median over every bin per band and
    evaluation (issue 18: that was the largest single cost of an evaluation).
    """

    __slots__ = ("P", "mean_e", "df", "n", "fr", "_P", "_max", "_w", "_tiny", "_fl", "_given")

    def __init__(self, P: np.ndarray, mean_e: float, df: float, fr: float, floor_bins: int) -> None:
        self.P = P
        self.mean_e = float(mean_e)
        self.df = float(df)
        self.fr = float(fr)
        self.n = P.shape[0]
        m = np.zeros(self.n, dtype=bool)
        m[1:-1] = (P[1:-1] >= P[:-2]) & (P[1:-1] >= P[2:]) & (P[1:-1] > 0)
        # plain Python lists: the searches below touch a handful of bins each
        self._max = np.flatnonzero(m).tolist()
        self._P = P.tolist()
        self._w = int(floor_bins)
        self._tiny: float | None = None
        self._fl: dict[int, float] = {}
        self._given: np.ndarray | None = None

    @property
    def floor(self) -> np.ndarray:
        """The whole noise floor (:func:`noise_floor`), for tools and plots."""
        if self._given is not None:
            return self._given
        return noise_floor(self.P, self._w)

    @floor.setter
    def floor(self, fl: np.ndarray) -> None:
        self._given = np.asarray(fl, dtype=float)

    def floor_at(self, i: int) -> float:
        """``noise_floor(P, floor_bins)[i]`` without filtering the whole spectrum."""
        if self._given is not None:
            return float(self._given[i])
        v = self._fl.get(i)
        if v is None:
            w, n = self._w, self.n
            lo = i - w // 2
            hi = lo + w  # exclusive; same window as median_filter(size=w, origin 0)
            P = self._P
            if lo >= 0 and hi <= n:
                win = sorted(P[lo:hi])
            else:
                win = sorted(P[min(max(j, 0), n - 1)] for j in range(lo, hi))
            v = win[w // 2]  # median_filter's rank (the upper median for an even width)
            if self._tiny is None:
                pos = self.P[self.P > 0]
                self._tiny = float(pos.min() if pos.size else 1.0) * 1e-12
            v = max(v, self._tiny)
            self._fl[i] = v
        return v

    def find(self, lo_hz: float, hi_hz: float, exclude: _Claims | None = None) -> Line | None:
        """Strongest local maximum in ``[lo_hz, hi_hz]`` that is not a shaft harmonic nor within
        tolerance of a frequency in ``exclude`` (a :class:`_Claims`); a :class:`Line` or None."""
        df = self.df
        i0 = max(1, int(math.floor(lo_hz / df)))
        i1 = min(self.n - 2, int(math.ceil(hi_hz / df)))
        if i1 < i0:
            return None
        mx = self._max
        cand = mx[bisect_left(mx, i0) : bisect_right(mx, i1)]
        if not cand:
            return None
        P = self._P
        if len(cand) > 1:
            cand.sort(key=P.__getitem__, reverse=True)
        fr = self.fr
        log = math.log
        for i in cand:
            lm = log(max(P[i - 1], 1e-300))
            l0 = log(max(P[i], 1e-300))
            lp = log(max(P[i + 1], 1e-300))
            den = lm - 2.0 * l0 + lp
            delta = 0.0 if den >= 0 else max(-0.5, min(0.5, 0.5 * (lm - lp) / den))
            f = (i + delta) * df
            if f < lo_hz - 0.5 * df or f > hi_hz + 0.5 * df:
                continue
            tol = max(1.5 * df, 0.003 * f)
            if fr > 0:
                nh = round(f / fr)
                if nh >= 1 and abs(f - nh * fr) <= tol:
                    continue  # a shaft harmonic: not a bearing line
            if exclude and exclude.near(f, df):
                continue
            p = P[i]
            score = 10.0 * math.log10(p / self.floor_at(i))
            mod = math.sqrt(p) / self.mean_e if self.mean_e > 0 else 0.0
            return Line(f, score, mod, i)
        return None


def find_line(
    P: np.ndarray,
    floor: np.ndarray | None,
    mean_e: float,
    df: float,
    lo_hz: float,
    hi_hz: float,
    exclude: Iterable[float] = (),
    fr: float = 0.0,
) -> Line | None:
    """Strongest local maximum of ``P`` in ``[lo_hz, hi_hz]`` (see :class:`_Spec`); for tests
    and tools. ``floor`` is ignored if None (the moving median of 31 bins is used)."""
    sp = _Spec(np.asarray(P, dtype=float), mean_e, df, fr, 31)
    if floor is not None:
        sp.floor = np.asarray(floor, dtype=float)
    return sp.find(lo_hz, hi_hz, _Claims(exclude))


def _series(
    fault: str, F: float, sp: _Spec, th: Any, band: tuple, claimed: _Claims
) -> FamilyResult:
    """Fundamental + coherent harmonics of one family (no sidebands, no levels yet)."""
    tol = th.harmonic_tol
    df = sp.df
    res = FamilyResult(fault=fault, nominal_hz=F, band=band)
    K = th.n_harmonics
    if F <= 3 * df or F * (1 + tol) * K > (sp.n - 2) * df:
        res.note = "fault frequency outside the resolvable envelope range"
        res.harmonics = [None] * (K - 1)
        return res
    f1 = sp.find(F * (1 - tol), F * (1 + tol), claimed)
    res.fundamental = f1
    if f1 is None:
        res.harmonics = [None] * (K - 1)
        res.note = "no line near the fundamental"
        return res
    if f1.score_db < th.line_warn_db - th.hysteresis_db:
        # the series score is min(s1, best harmonic) <= s1: below the hold threshold no level
        # is possible, so the harmonics are not searched (issue 18: most families of a healthy
        # machine stop here). Score and modulation are the fundamental's (upper bounds).
        res.harmonics = [None] * (K - 1)
        res.score_db = f1.score_db
        res.modulation = f1.modulation
        res.note = "harmonics not searched: the fundamental is below the hold threshold"
        return res
    harm = []
    for k in range(2, K + 1):
        c = k * f1.freq_hz
        w = max(2.0 * df, 0.004 * c)
        lo, hi = max(c - w, k * F * (1 - tol)), min(c + w, k * F * (1 + tol))
        harm.append(sp.find(lo, hi, claimed) if hi > lo else None)
    res.harmonics = harm
    best_h = max((h.score_db for h in harm if h is not None), default=None)
    res.score_db = None if best_h is None else min(f1.score_db, best_h)
    best_m = max((h.modulation for h in harm if h is not None), default=0.0)
    res.modulation = min(f1.modulation, best_m)
    return res


def _sidebands(res: FamilyResult, sp: _Spec, spacing: float, claimed: _Claims) -> None:
    """Lines at +-``spacing`` around every series line found."""
    df = sp.df
    sbs = []
    for k, ln in enumerate([res.fundamental] + res.harmonics, start=1):
        if ln is None:
            continue
        for sign, lab in ((-1, "-"), (1, "+")):
            c = ln.freq_hz + sign * spacing
            w = max(2.0 * df, 0.004 * c)
            s = sp.find(c - w, c + w, claimed)
            if s is not None:
                sbs.append((f"{k}F{lab}", s))
    res.sidebands = sbs
    res.sideband_db = max((s.score_db for _, s in sbs), default=None)


def _levels(res: FamilyResult, th: Any, needs: str | None) -> tuple[int, int]:
    """Raise/hold levels of a family result. ``needs``: 'sidebands', 'clean' or None."""
    s, m = res.score_db, res.modulation
    if s is None:
        return OK, OK

    def level(d_db: float, k_mod: float) -> tuple[int, bool]:
        if needs in ("sidebands", "own_sidebands"):
            conf = res.sideband_db is not None and res.sideband_db >= th.sideband_db - d_db
        else:  # outer race / cage: confirmed unless lines were lost to a stronger family
            conf = not res.lost_lines
        lv = OK
        if needs == "own_sidebands" and not conf:
            return lv, conf  # ball: no alarm at all without its cage-rate sidebands
        if s >= th.line_warn_db - d_db and m >= th.modulation_warn * k_mod:
            lv = WARN
            if conf and s >= th.line_error_db - d_db and m >= th.modulation_error * k_mod:
                lv = ERROR
        return lv, conf

    raise_lv, conf = level(0.0, 1.0)
    hold_lv, _ = level(th.hysteresis_db, th.hysteresis_modulation)
    res.confirmed = bool(conf)
    return raise_lv, max(hold_lv, raise_lv)


_NEEDS = {"outer_race": None, "inner_race": "sidebands", "ball": "own_sidebands", "cage": None}
_RACES = ("outer_race", "inner_race")


def _evaluate(
    f: str, F: float, sb: float | None, sp: _Spec, th: Any, band: tuple, claimed: _Claims
) -> FamilyResult:
    r = _series(f, F, sp, th, band, claimed)
    # sidebands only matter (and are only searched) once the series itself would alarm
    if (
        sb
        and r.score_db is not None
        and r.score_db >= th.line_warn_db - th.hysteresis_db
        and r.modulation >= th.modulation_warn * th.hysteresis_modulation
    ):
        _sidebands(r, sp, sb, claimed)
    r.raise_level, r.hold_level = _levels(r, th, _NEEDS.get(f))
    return r


def analyze_spectrum(
    P: np.ndarray,
    mean_e: float,
    df: float,
    fr: float,
    families: dict,
    th: Any,
    band: tuple = (0.0, 0.0),
) -> dict:
    """Score every family in one squared-envelope spectrum.

    Parameters
    ----------
    P : ndarray
        Amplitude-squared spectrum (bins ``k * df``).
    mean_e : float
        Mean squared envelope (for the modulation).
    df : float
        Bin spacing (Hz).
    fr : float
        Shaft speed (Hz).
    families : dict
        ``{fault: (F_hz, sideband_spacing_hz or None)}``.
    th : BearingThresholds
    band : (float, float)
        Demodulation band (evidence only).

    Returns
    -------
    dict
        ``{fault: FamilyResult}`` with levels set.
    """
    sp = _Spec(P, mean_e, df, fr, th.floor_bins)
    none = _Claims()
    first = {f: _evaluate(f, F, sb, sp, th, band, none) for f, (F, sb) in families.items()}
    if "ball" in first:
        # a ball alarm needs its own evidence: lines on the 1x comb of a race line that stands
        # out (e.g. BPFI - 1x, 1 % from 2 x BSF for the SKF 6203) are race evidence, not ball
        race = _Claims()
        for f in _RACES:
            r = first.get(f)
            if (
                r is not None
                and r.fundamental is not None
                and (r.fundamental.score_db >= th.line_warn_db - th.hysteresis_db)
            ):
                race.extend(_comb(r, fr, sp.n * df))
        if race:
            F, sb = families["ball"]
            first["ball"] = _evaluate("ball", F, sb, sp, th, band, race)
    # exclusivity: stronger detected families claim their lines
    order = sorted(first, key=lambda f: first[f].rank(), reverse=True)
    final, claimed = {}, _Claims()
    for f in order:
        r = first[f]
        if claimed:
            own = [r.fundamental] + list(r.harmonics)
            lost = [ln.freq_hz for ln in own if ln is not None and claimed.near(ln.freq_hz, df)]
            if lost:
                F, sb = families[f]
                r = _evaluate(f, F, sb, sp, th, band, claimed)
                r.lost_lines = lost
                r.note = (
                    (r.note + "; " if r.note else "")
                    + "lines explained by a stronger family: "
                    + ", ".join(f"{g:.1f} Hz" for g in lost)
                )
                r.raise_level, r.hold_level = _levels(r, th, _NEEDS.get(f))
        final[f] = r
        if r.hold_level > OK:
            new = [ln.freq_hz for ln in r.lines()]
            if families[f][1] and abs(families[f][1] - fr) < 1e-9 * max(fr, 1.0):
                new += _comb(r, fr, sp.n * df)
            claimed.extend(new)
    return {f: final[f] for f in families}


def _comb(r: FamilyResult, fr: float, f_top: float) -> list[float]:
    """The 1x comb of a race family: ``|m f1 + k fr|`` for its harmonics ``m`` and every ``k``.

    A race defect modulated at 1x has sidebands of many orders; since BPFO + BPFI = N fr, the
    order-N sideband of one race's series folds onto the other race's series, so the comb of
    the detected (stronger) race explains those lines.
    """
    if r.fundamental is None or fr <= 0:
        return []
    kmax = int(math.ceil(f_top / fr)) + 1
    f1 = r.fundamental.freq_hz
    # one array operation (issue 18): the same IEEE products and sums as the loops
    # ``abs(m * f1 + k * fr)`` over m = 1 .. len(harmonics) + 1 and k = -kmax .. kmax, m-major
    c0 = np.arange(1, len(r.harmonics) + 2, dtype=np.float64)[:, None] * f1
    c = np.abs(c0 + np.arange(-kmax, kmax + 1, dtype=np.float64)[None, :] * fr).ravel()
    out: list[float] = c[(c > 0) & (c <= f_top)].tolist()
    return out
