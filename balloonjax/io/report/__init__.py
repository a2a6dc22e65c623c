"""Reports of a study: every file a sweep, a sensitivity, stability or calibration run leaves in its
output directory (result files, summary.md, plots, a copy of the sweep file), one module per study.
Reads Datasets; computes nothing."""

from balloonjax.io.report.calibration import calibration_json, fitted_toml, write_calibration
from balloonjax.io.report.common import utilisation_text
from balloonjax.io.report.sensitivity import write_sensitivity
from balloonjax.io.report.stability import write_stability
from balloonjax.io.report.sweep import ENVELOPE_ROWS, class_counts_text, envelope_csv, write_sweep

__all__ = [
    "ENVELOPE_ROWS",
    "calibration_json",
    "class_counts_text",
    "envelope_csv",
    "fitted_toml",
    "utilisation_text",
    "write_calibration",
    "write_sensitivity",
    "write_stability",
    "write_sweep",
]
