"""Robot models from URDF and vectorized rigid-body dynamics over all frames at once."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ftlog._lazy import attach

if TYPE_CHECKING:
    from ftlog.dynamics.consistency import is_consistent, nearest_consistent
    from ftlog.dynamics.model import RobotModel, build_model
    from ftlog.dynamics.parameter_fit import (
        CHANNELS,
        Fit,
        SessionData,
        Structure,
        base_structure,
        body_names,
        prior_scale,
        solve,
    )
    from ftlog.dynamics.payload import PayloadEstimate, estimate_payload, tool_only, with_payload
    from ftlog.dynamics.regressor import (
        N_PARAMS,
        inertial_params,
        model_params,
        params_to_inertial,
        with_params,
    )
    from ftlog.dynamics.resources import mesh_report, mesh_sources, package_paths, resolve_uri
    from ftlog.dynamics.rnea import accel_sensitivity, link_poses, sensor_wrench
    from ftlog.dynamics.sensor_link import better_links, likely_link
    from ftlog.dynamics.urdf import (
        DTD_DECLARATION,
        Geometry,
        Pose,
        Urdf,
        load_urdf,
        model_file,
        parse_urdf,
        rpy_to_matrix,
    )
    from ftlog.dynamics.xacro_run import expand, is_xacro

# regressor, a function named as its module, is imported from it
__all__ = [
    "CHANNELS",
    "DTD_DECLARATION",
    "N_PARAMS",
    "Fit",
    "Geometry",
    "PayloadEstimate",
    "Pose",
    "RobotModel",
    "SessionData",
    "Structure",
    "Urdf",
    "accel_sensitivity",
    "base_structure",
    "better_links",
    "body_names",
    "build_model",
    "estimate_payload",
    "expand",
    "inertial_params",
    "is_consistent",
    "is_xacro",
    "likely_link",
    "link_poses",
    "load_urdf",
    "mesh_report",
    "mesh_sources",
    "model_file",
    "model_params",
    "nearest_consistent",
    "package_paths",
    "params_to_inertial",
    "parse_urdf",
    "prior_scale",
    "resolve_uri",
    "rpy_to_matrix",
    "sensor_wrench",
    "solve",
    "tool_only",
    "with_params",
    "with_payload",
]

__getattr__, __dir__ = attach(
    __name__,
    {
        "consistency": "is_consistent nearest_consistent",
        "model": "RobotModel build_model",
        "parameter_fit": (
            "CHANNELS Fit SessionData Structure base_structure body_names prior_scale solve"
        ),
        "payload": "PayloadEstimate estimate_payload tool_only with_payload",
        "regressor": "N_PARAMS inertial_params model_params params_to_inertial with_params",
        "resources": "mesh_report mesh_sources package_paths resolve_uri",
        "rnea": "accel_sensitivity link_poses sensor_wrench",
        "sensor_link": "better_links likely_link",
        "urdf": "DTD_DECLARATION Geometry Pose Urdf load_urdf model_file parse_urdf rpy_to_matrix",
        "xacro_run": "expand is_xacro",
    },
)
