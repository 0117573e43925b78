"""Compensation and collision detection on the external wrench of a session's frames, held
whole or in blocks (:mod:`~ftlog.detect.passes`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ftlog._lazy import attach

if TYPE_CHECKING:
    from ftlog.detect.clock import (
        COARSE_STEP_S,
        ClockOffset,
        coarse_offset,
        estimate_offset,
        significant,
    )
    from ftlog.detect.compensate import (
        KNOT_S,
        BiasEstimate,
        at_rest,
        estimate_bias,
        rest_windows,
        split_windows,
        windows_of_runs,
    )
    from ftlog.detect.convention import (
        WrenchScale,
        ambiguity_warning,
        describe,
        fit_convention,
        fit_mount,
        mount_warning,
        usable,
    )
    from ftlog.detect.events import (
        DetectionSettings,
        Event,
        Thresholds,
        detect,
        detect_in,
        events_of_runs,
        levels,
        magnitude,
        margin_frames,
        median_period_s,
        moving_averages,
        near_events,
        noise_of_sample,
        reaching,
        robust_sigma,
        smooth_samples,
        sustain_samples,
        sustained,
        sustained_levels,
        thin,
        thresholds,
        true_runs,
        window_ns,
        with_sustained,
    )
    from ftlog.detect.passes import Compensation, PassSettings, Residual, residual_noise
    from ftlog.detect.residual import ResidualStats, model_excess, offset_sigma, residual_stats

__all__ = [
    "COARSE_STEP_S",
    "KNOT_S",
    "BiasEstimate",
    "ClockOffset",
    "Compensation",
    "DetectionSettings",
    "Event",
    "PassSettings",
    "Residual",
    "ResidualStats",
    "Thresholds",
    "WrenchScale",
    "ambiguity_warning",
    "at_rest",
    "coarse_offset",
    "describe",
    "detect",
    "detect_in",
    "estimate_bias",
    "estimate_offset",
    "events_of_runs",
    "fit_convention",
    "fit_mount",
    "levels",
    "magnitude",
    "margin_frames",
    "median_period_s",
    "model_excess",
    "mount_warning",
    "moving_averages",
    "near_events",
    "noise_of_sample",
    "offset_sigma",
    "reaching",
    "residual_noise",
    "residual_stats",
    "rest_windows",
    "robust_sigma",
    "significant",
    "smooth_samples",
    "split_windows",
    "sustain_samples",
    "sustained",
    "sustained_levels",
    "thin",
    "thresholds",
    "true_runs",
    "usable",
    "window_ns",
    "windows_of_runs",
    "with_sustained",
]

__getattr__, __dir__ = attach(
    __name__,
    {
        "clock": "COARSE_STEP_S ClockOffset coarse_offset estimate_offset significant",
        "compensate": (
            "KNOT_S BiasEstimate at_rest estimate_bias rest_windows split_windows windows_of_runs"
        ),
        "convention": (
            "WrenchScale ambiguity_warning describe fit_convention fit_mount mount_warning usable"
        ),
        "events": (
            "DetectionSettings Event Thresholds detect detect_in events_of_runs levels magnitude "
            "margin_frames median_period_s moving_averages near_events noise_of_sample reaching "
            "robust_sigma smooth_samples sustain_samples sustained sustained_levels thin "
            "thresholds true_runs window_ns with_sustained"
        ),
        "passes": "Compensation PassSettings Residual residual_noise",
        "residual": "ResidualStats model_excess offset_sigma residual_stats",
    },
)
