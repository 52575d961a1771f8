"""Axis labels with units for campaign quantities (runs.csv columns) and metrics."""

from __future__ import annotations

FAULT = {"severity": "severity (lost effectiveness, 0-1)", "t0": "onset [s]", "duration": "ramp duration [s]",
         "amp": "sine amplitude", "omega": "sine frequency [rad/s]", "phase": "sine phase [rad]",
         "channel": "channel", "kind": "kind"}
LOAD = {"rho0": "payload rho0 [kg]", "t0": "load change time [s]", "rate": "load rate [1/s or kg/s]",
        "rho_end": "final payload [kg]", "family": "load curve"}
METRICS = {"margin_min": "smallest requirement margin", "ppf_ratio_max": "max PPF ratio |e| / (kappa mu)",
           "rms_pos_norm": "position error RMS [m]", "rms_att_norm": "attitude error RMS [rad]",
           "max_U_R_max": "max torque [N m]", "recovery_pos_max": "longest position recovery [s]",
           "noise": "disturbance bound [m/s^2, rad/s^2]", "cell": "grid cell",
           "control_rate": "control rate [Hz] (0: continuous)"}


def label(name: str) -> str:
    """A readable label with units for a runs.csv column (the name itself where none is known)."""
    head, _, rest = name.partition(".")
    if head.startswith("fault") and head[5:].isdigit() and rest in FAULT:
        return f"fault {int(head[5:]) + 1} {FAULT[rest]}"
    if head == "load" and rest in LOAD:
        return LOAD[rest]
    if head == "p0_offset":
        return f"initial {rest} offset [m]"
    if head == "gains":
        group, _, field = rest.partition(".")
        field, _, chan = field.partition(".")
        return f"gain {group}.{field}" + (f" ({chan})" if chan else "")
    return METRICS.get(name, name)
