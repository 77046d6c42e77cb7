"""The identification report: parameter table (JSON and text), predicted against measured
voltage and current (PNG)."""
import json

import numpy as np

from .estimate import _deriv  # noqa: F401  (same differentiation as the estimator)


def predictions(rows, task, elec, mech, diag):
    """Per run: t, measured U and I, and the identified model's prediction from the measured
    positions alone: I = Y theta / (N Kt), U = R I + L dI/dt + Kb N qd."""
    n = task.robot.n
    gear = task.motors.gear[:n]
    ev = elec.as_dict()
    R = np.array([ev[f"R{j + 1}"] for j in range(n)])
    L = np.array([ev[f"L{j + 1}"] for j in range(n)])
    Kb = np.array([ev[f"Kb{j + 1}"] for j in range(n)])
    out = []
    for r in rows:
        f = r["full"]
        T = f["t"][1] - f["t"][0]
        tau = np.einsum("knp,p->kn", f["Y"], mech.value)
        I = tau / (gear * diag["Kt"])
        dI = np.gradient(I, T, axis=0)
        U = R * I + L * dI + Kb * gear * f["qd"]
        e = r["edge"]
        sl = slice(e, len(I) - e)
        out.append({"t": f["t"], "U": f["U"], "I": f["I"], "U_pred": U, "I_pred": I,
                    "rms_U": np.sqrt(np.mean((U[sl] - f["U"][sl]) ** 2, axis=0)),
                    "rms_I": np.sqrt(np.mean((I[sl] - f["I"][sl]) ** 2, axis=0)),
                    "peak_U": np.max(np.abs(f["U"][sl]), axis=0), "peak_I": np.max(np.abs(f["I"][sl]), axis=0)})
    return out


def param_rows(elec, mech, diag, truth=None):
    rows = []
    for est in (mech, elec):
        rsd = est.rsd()
        refused = est.extra.get("refused_estimate", {})
        for i, name in enumerate(est.names):
            r = rsd[i]
            if name in refused:  # the relative deviation of the estimate refused, not of the nominal kept
                r = est.std[i] / abs(refused[name]) if refused[name] != 0 else np.inf
            row = {"name": name, "nominal": float(est.nominal[i]), "value": float(est.value[i]),
                   "std": float(est.std[i]), "rsd": float(r) if np.isfinite(r) else None,
                   "identified": bool(est.identified[i]), "note": est.reason[i]}
            if name in refused:
                row["refused_estimate"] = refused[name]
            if truth is not None and name in truth:
                row["true"] = float(truth[name])
                row["error"] = (float((est.value[i] - truth[name]) / truth[name]) if truth[name] != 0
                                else None)
            rows.append(row)
    for j, (kt, s) in enumerate(zip(diag["Kt"], diag["Kt_std"])):
        row = {"name": f"Kt{j + 1}", "nominal": None, "value": float(kt), "std": float(s),
               "rsd": float(s / kt), "identified": True,
               "note": f"= Kb{j + 1} x the nominal Kt/Kb ({diag['Kt_over_Kb'][j]:g}): Kt is not identifiable from "
                       "positions, voltages and currents"}
        if truth is not None and f"Kt{j + 1}" in truth:
            row["true"] = float(truth[f"Kt{j + 1}"])
            row["error"] = float((kt - truth[f"Kt{j + 1}"]) / truth[f"Kt{j + 1}"])
        rows.append(row)
    return rows


def table_text(rows):
    has_truth = any("true" in r for r in rows)
    head = f"{'param':<7} {'nominal':>12} {'identified':>12} {'std':>9} {'rsd':>8}"
    head += f" {'true':>12} {'error':>8}" if has_truth else ""
    lines = [head]
    for r in rows:
        nom = "" if r["nominal"] is None else f"{r['nominal']:.6g}"
        rsd = "inf" if r["rsd"] is None else f"{r['rsd'] * 100:.3g}%"
        line = f"{r['name']:<7} {nom:>12} {r['value']:>12.6g} {r['std']:>9.2g} {rsd:>8}"
        if has_truth:
            tv = f"{r['true']:.6g}" if "true" in r else ""
            err = f"{r['error'] * 100:+.3f}%" if r.get("error") is not None else ""
            line += f" {tv:>12} {err:>8}"
        if not r["identified"]:
            line += "  NOT IDENTIFIED: " + r["note"] + "; nominal kept"
        lines.append(line)
    return "\n".join(lines)


def plot(preds, files, prefix):
    """{prefix_U.png: PNG bytes, prefix_I.png: ...}: measured (grey) and predicted voltage and
    current per run and joint, rendered in memory (the caller writes them with the rest)."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = {}
    for key, unit in (("U", "V"), ("I", "A")):
        n = preds[0][key].shape[1]
        fig, axes = plt.subplots(len(preds), n, figsize=(5 * n, 2.4 * len(preds)), squeeze=False)
        for i, p in enumerate(preds):
            for j in range(n):
                ax = axes[i][j]
                ax.plot(p["t"], p[key][:, j], color="0.6", lw=0.6, label="measured")
                ax.plot(p["t"], p[f"{key}_pred"][:, j], color="C3", lw=0.8, label="identified model")
                ax.set_title(f"{files[i].split('/')[-1]}: {key}{j + 1}, rms error "
                             f"{p[f'rms_{key}'][j]:.3g} {unit}", fontsize=8)
                ax.set_xlabel("t (s)", fontsize=8)
                ax.set_ylabel(unit, fontsize=8)
                ax.tick_params(labelsize=7)
        axes[0][0].legend(fontsize=7)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, dpi=90, format="png")
        plt.close(fig)
        written[f"{prefix}_{key}.png"] = buf.getvalue()
    return written


def report_json(rows, preds, files, elec, mech, diag, settings, notes):
    return json.dumps({
        "format": "scara-identify/1",
        "logs": [{"file": f, "records": int(len(p["t"])), "rms_U": p["rms_U"].tolist(), "rms_I": p["rms_I"].tolist(),
                  "peak_U": p["peak_U"].tolist(), "peak_I": p["peak_I"].tolist()} for f, p in zip(files, preds)],
        "parameters": rows,
        "mechanical": {"rows": mech.extra["rows"], "cond": mech.extra["cond"],
                       "sigma_tau": [float(s) for s in mech.extra["sigma"]]},
        "electrical": {"rows": elec.extra["rows"], "cond": [float(c) for c in elec.extra["cond"]],
                       "sigma_U": [float(s) for s in elec.extra["sigma"]],
                       # per joint: the fitted L/R (s) and the held-voltage model's check (estimate.fit_armature)
                       "armature": [{k: float(v) for k, v in a.items()} for a in elec.extra["armature"]]},
        "settings": {"cpr": settings.cpr, "f_diff": settings.f_diff, "f_par": settings.f_par,
                     "max_rsd": settings.max_rsd, "min_records": settings.min_records},
        "notes": notes,
    }, indent=2) + "\n"
