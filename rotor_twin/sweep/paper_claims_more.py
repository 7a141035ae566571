"""Claims 4-5, the healthy run-up and the chaos check (a mixin of
:class:`rotor_twin.sweep.paper_claims.Claims`)."""

from __future__ import annotations

import math

import numpy as np

from rotor_twin.sweep.paper import ECC, KC
from rotor_twin.sweep.paper_fmt import PAPER_PEAKS, _um


class MoreClaims:
    """Needs ``m``, ``params_of``, ``keys``, ``rows``, ``details``, ``runup``, ``div``, ``st``
    and ``_healthy_1x`` from the class it is mixed into."""

    def peaks(self):
        items = [
            ("4a", "healthy disk peak", "healthy", ("rub_ecc", "e0: no rub, e = 0.05 mm")),
            ("4b", "disk peak with rub (k_1 = 1e10 N/m)", "k1", ("rub_kc", "k1: k_c = 1e10 N/m")),
        ]
        lines = [
            "### Claim 4 — peak displacement of the disk (x)",
            "",
            "Largest |x − x_stator| over the recorded time (the paper's Y values of Figs 6 and "
            "9), and the largest radius "
            "from the stator centre.",
            "",
            "| case | paper [m] | ours max abs(x) [m] | ours peak radius [m] | ratio ours/paper |",
            "|---|---|---|---|---|",
        ]
        vals = {}
        for key, (sid, lab) in [
            ("healthy", ("rub_ecc", "e0: no rub, e = 0.05 mm")),
            ("k1", ("rub_kc", "k1: k_c = 1e10 N/m")),
            ("e1", ("rub_ecc", "e1: e = 0.047 mm")),
            ("e2", ("rub_ecc", "e2: e = 0.05 mm")),
            ("e3", ("rub_ecc", "e3: e = 0.06 mm")),
        ]:
            m = self.m(sid, lab)
            if m is None:
                lines.append(f"| {lab} | {PAPER_PEAKS[key]:.6f} | failed | | |")
                continue
            vals[key] = m["disk_x_peak_m"]
            lines.append(
                f"| {sid}: {lab} | {PAPER_PEAKS[key]:.6f} | {m['disk_x_peak_m']:.7f} | "
                f"{m['disk_peak_radius_m']:.7f} | "
                f"{m['disk_x_peak_m'] / PAPER_PEAKS[key]:.3f} |"
            )
        self.details += lines + [""]
        p = self.params_of[self.keys[("rub_kc", "k1: k_c = 1e10 N/m")]]
        w = 2 * math.pi * p["speed_hz"]
        f_unb = p["disk.mass_kg"] * p[ECC] * w * w
        need = p[KC] * (PAPER_PEAKS["k1"] - p["rub.clearance_m"])
        why = (
            "at 59.94 Hz the rotor runs well below its first critical speed (≈ "
            f"{self.critical_hz:.0f} Hz in our run-up), so the "
            f"healthy 1x orbit is about {_um(self._healthy_1x(), 1)} (x); 120 µm would need ≈ "
            f"{self.speed_120:.0f} Hz. With rub, 320 µm at k_c = 1e10 N/m "
            f"would need a stator force of ~{need:.2g} N against an unbalance force of "
            f"{f_unb:.0f} N; the clearance "
            "(9.5 µm) bounds our orbit. The paper's numbers are not consistent with its stated "
            "parameters (its Fig 7a "
            "k_0 orbit is said not to reach the 9.5 µm boundary while peaking at 120 µm); likely "
            "its nondimensional "
            "scaling (the dimensionally wrong K = k/(m_b1 ω) of eq. 12) or a different unit"
        )
        for rid, text, key, _ in items:
            if key in vals:
                ok = abs(vals[key] / PAPER_PEAKS[key] - 1) < 0.1
                self.rows.append(
                    (
                        rid,
                        text,
                        f"{PAPER_PEAKS[key]:.6f} m",
                        f"{vals[key]:.7f} m",
                        "yes" if ok else "no",
                        "" if ok else why,
                    )
                )
        if all(k in vals for k in ("e1", "e2", "e3")):
            ok = all(abs(vals[k] / PAPER_PEAKS[k] - 1) < 0.1 for k in ("e1", "e2", "e3"))
            trend = vals["e1"] < vals["e2"] < vals["e3"]
            self.rows.append(
                (
                    "4c",
                    "disk peaks with rub at e = 0.047 / 0.05 / 0.06 mm",
                    "0.000328 / 0.000335 / 0.000343 m",
                    " / ".join(f"{vals[k]:.7f}" for k in ("e1", "e2", "e3"))
                    + f" m (increasing: {'yes' if trend else 'no'})",
                    "yes" if ok else "no",
                    ""
                    if ok
                    else "as 4b: the clearance bounds the orbit; peaks stay at δ plus a fraction "
                    "of a µm of penetration",
                )
            )

    # -- 5: qualitative
    def qualitative(self):
        h = self.m("rub_ecc", "e0: no rub, e = 0.05 mm")
        k1 = self.m("rub_kc", "k1: k_c = 1e10 N/m")
        if h is None or k1 is None:
            return
        f = k1["features"]
        ns_h = h["disk_x_nonsync_fraction"]
        petals = (
            f["rub_class"] == "partial"
            and np.isfinite(f["contact_arcs_per_rev"])
            and f["contact_arcs_per_rev"] >= 2
        )
        delta = self.params_of[self.keys[("rub_kc", "k1: k_c = 1e10 N/m")]]["rub.clearance_m"]
        inside = (
            h["disk_peak_radius_m"] < delta
        )  # the paper's Fig 7a: the healthy ellipse stays inside the clearance
        verdict = "yes" if (petals and inside) else ("partly" if petals else "no")
        self.rows.append(
            (
                "5a",
                "rub makes the orbit flower-shaped (ellipse → petals)",
                "flower-shaped orbit (Fig 7b)",
                f"rub class {f['rub_class']}, {f['contact_arcs_per_rev']:.2f} contact arcs per "
                "revolution, contact "
                f"fraction {k1['contact_fraction']:.3f}; healthy orbit peak radius "
                f"{_um(h['disk_peak_radius_m'], 1)} "
                f"vs δ = {delta * 1e6:.1f} µm",
                verdict,
                "criterion: partial rub with ≥ 2 separate contacts per revolution (one petal tip "
                "each), starting from a "
                "healthy orbit inside the clearance. "
                + (
                    ""
                    if verdict == "yes"
                    else "The rub orbit does touch the stator several times per revolution, but "
                    "our healthy orbit already "
                    "exceeds the clearance (the paper's Fig 7a ellipse does not), so the rub "
                    "orbit is the clearance "
                    "circle with inward loops between impacts rather than petals grown out of a "
                    "small ellipse"
                    if petals
                    else "fewer than 2 contacts per revolution"
                ),
            )
        )
        cf = [
            self.m("rub_ecc", lab)
            for lab in ("e1: e = 0.047 mm", "e2: e = 0.05 mm", "e3: e = 0.06 mm")
        ]
        if all(cf):
            c = [m["contact_fraction"] for m in cf]
            arcs = [m["features"]["contact_arcs_per_rev"] for m in cf]
            cls = [m["features"]["rub_class"] for m in cf]
            fuller = c[0] < c[1] < c[2]
            full = cls[2] == "full_annular"
            self.rows.append(
                (
                    "5b",
                    "the orbit gets fuller as e grows, towards full annular rub",
                    "fuller orbit, towards full annular rub (Fig 10)",
                    f"contact fraction {c[0]:.3f} / {c[1]:.3f} / {c[2]:.3f}, contact arcs per rev "
                    f"{arcs[0]:.1f} / {arcs[1]:.1f} / {arcs[2]:.1f}, class {cls[2]} at e = 0.06 mm",
                    "yes" if (fuller and full) else ("partly" if fuller else "no"),
                    ""
                    if (fuller and full)
                    else (
                        "contact grows with e, but no full annular rub within e ≤ 0.06 mm"
                        if fuller
                        else "contact fraction does not grow monotonically with e"
                    ),
                )
            )
        sub = [self.m("rub_kc", lab) for lab in self.case_labels("rub_kc")[1:]]
        if all(sub):
            half = [m["disk_x_orders"][0.5] for m in sub]
            third = [m["disk_x_orders"][1 / 3] for m in sub]
            ns = [m["disk_x_nonsync_fraction"] for m in sub]
            rel = max(half + third) / k1["disk_x_orders"][1.0]
            appear = min(ns) > 3 * ns_h
            self.rows.append(
                (
                    "5c",
                    "rub brings sidebands and sub-harmonics into the disk spectrum",
                    "sidebands and sub-harmonics appear (Fig 8)",
                    f"non-synchronous share of the x power {ns_h * 100:.2f} % healthy → "
                    f"{', '.join(f'{v * 100:.2f}' for v in ns)} % "
                    f"at k_c = 1/2/3e10; 0.5x {', '.join(f'{v * 1e9:.2g}' for v in half)} nm, 1/3x "
                    f"{', '.join(f'{v * 1e9:.2g}' for v in third)} nm (healthy 0.5x "
                    f"{h['disk_x_orders'][0.5] * 1e9:.2g}, "
                    f"1/3x {h['disk_x_orders'][1 / 3] * 1e9:.2g} nm)",
                    "yes" if appear else "no",
                    (
                        "criterion: non-synchronous share (sidebands, sub-harmonics, broadband) "
                        "> 3x healthy at every "
                        f"k_c. They appear but stay weak (largest sub-harmonic {rel * 100:.2f} % "
                        "of 1x)"
                    )
                    if appear
                    else "criterion: non-synchronous share (sidebands, sub-harmonics, broadband) "
                    "> 3x healthy at every k_c",
                )
            )
        oc = [self.m("rub_outer_kc", lab) for lab in self.case_labels("rub_outer_kc")]
        if all(oc):
            b4 = [m["bearing_left_ax_orders"][4.0] for m in oc]
            b3 = [m["bearing_left_ax_orders"][3.0] for m in oc]
            b5 = [m["bearing_left_ax_orders"][5.0] for m in oc]
            d4 = [m["disk_x_orders"][4.0] for m in oc]
            d3 = [m["disk_x_orders"][3.0] for m in oc]
            grows = b4[2] > 1.1 * b4[0] or d4[2] > 1.1 * d4[0]
            prominent = (b4[2] > b3[2] and b4[2] > b5[2]) or (d4[2] > d3[2])
            ok = grows and prominent
            self.rows.append(
                (
                    "5d",
                    "a 4 f_r line appears in the direct spectrum at high k_c (rub + outer race)",
                    "prominent 4 f_r at k_c = 3e10 (Fig 23)",
                    f"left-bearing acceleration 4x {', '.join(f'{v:.3f}' for v in b4)} m/s² at "
                    "k_c = 1/2/3e10 (3x "
                    f"{b3[2]:.3f}, 5x {b5[2]:.3f} at 3e10); disk x 4x "
                    f"{', '.join(f'{v * 1e9:.0f}' for v in d4)} nm (3x {d3[2] * 1e9:.0f} nm)",
                    "yes" if ok else "no",
                    ""
                    if ok
                    else "criterion: 4x grows by > 10 % from k_c = 1e10 to 3e10 and stands above "
                    "its neighbours; "
                    "here the 4x hardly changes with k_c and the 3x dominates — as for claim 2, "
                    "the clearance, "
                    "not k_c, sets the impact geometry once k_c ≥ 1e10 N/m",
                )
            )

    def _runup_stats(self):
        self.critical_hz = self.speed_120 = math.nan
        if not self.runup:
            return
        sp = np.array([r["speed_hz"] for r in self.runup])
        ax = np.array([r["disk_x_1x_m"] for r in self.runup])
        ay = np.array([r["disk_y_1x_m"] for r in self.runup])
        self._ru = (sp, ax, ay)
        self.critical_hz = float(sp[int(np.nanargmax(ax))])
        over = np.nonzero(ax >= PAPER_PEAKS["healthy"])[0]
        if over.size and over[0] > 0:
            j = over[0]
            self.speed_120 = float(
                np.interp(PAPER_PEAKS["healthy"], ax[j - 1 : j + 1], sp[j - 1 : j + 1])
            )

    def runup_section(self):
        """Healthy 1x amplitude against speed: where the first critical speed is, and where
        120 um would be reached."""
        lines = ["### Healthy run-up (context for claims 2 and 4)", ""]
        if not self.runup:
            self.details += lines + ["not available", ""]
            return
        sp, ax, ay = self._ru
        i = int(np.nanargmax(ax))
        lines += [
            f"Preset `healthy`, speed swept {sp[0]:g}–{sp[-1]:g} Hz ({len(sp)} runs of "
            f"{self.st.runup_duration_s:g} s): the disk's "
            f"1x amplitude peaks at {ax[i] * 1e6:.0f} µm near {sp[i]:g} Hz (first critical "
            "speed, within the "
            f"{sp[1] - sp[0]:g} Hz grid), and reaches the paper's healthy 120 µm only at "
            f"≈ {self.speed_120:.0f} Hz, not at 59.94 Hz.",
            "",
            "| speed [Hz] | " + " | ".join(f"{v:g}" for v in sp) + " |",
            "|---|" + "---|" * len(sp),
            "| 1x x [µm] | " + " | ".join(f"{v * 1e6:.1f}" for v in ax) + " |",
            "| 1x y [µm] | " + " | ".join(f"{v * 1e6:.1f}" for v in ay) + " |",
            "",
        ]
        self.details += lines

    def chaos(self):
        d = self.div
        lines = ["### Chaos check", ""]
        if d.get("status") != "ok":
            lines.append(f"failed: {d.get('error')}")
        else:
            lam = d["lambda_per_s"]
            lines += [
                "Two rub runs (preset `rub`) from the same static equilibrium whose "
                "eccentricities differ by 1 part in "
                f"{1 / d['rel']:.0e}: per-revolution maximum of |x₁ − x₂| at the disk over "
                f"{self.st.divergence_s:g} s.",
                "",
                "| t [s] | "
                + " | ".join(f"{t:.2f}" for t in d["t_rev"][:: max(1, len(d["t_rev"]) // 10)])
                + " |",
                "|---|" + "---|" * len(d["t_rev"][:: max(1, len(d["t_rev"]) // 10)]),
                "| separation [m] | "
                + " | ".join(f"{s:.1e}" for s in d["sep_rev"][:: max(1, len(d["sep_rev"]) // 10)])
                + " |",
                "",
            ]
            if lam is not None:
                f_r = (
                    d["t_rev"].size / max(d["t_rev"][-1] - d["t_rev"][0], 1e-9)
                    if d["t_rev"].size > 1
                    else math.nan
                )
                lines.append(
                    f"The separation grows exponentially at a finite-time rate λ ≈ {lam:.0f} 1/s "
                    f"(≈ {lam / f_r:.2f} per revolution, fitted between 1e-13 and 1e-8 m) and "
                    "saturates at "
                    f"{d['max_sep_m'] * 1e6:.2f} µm, the size of the attractor: the rub response "
                    "is chaotic, so only "
                    "statistics (order amplitudes, spectra, contact statistics) are compared, "
                    "never waveforms."
                )
            else:
                lines.append(
                    "No exponential divergence to 1e-8 m within the run (largest separation "
                    f"{d['max_sep_m']:.2g} m)."
                )
        self.details += lines + [""]
