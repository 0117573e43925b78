"""A rerun recording written through rerun's native module, without its Python package.

``import rerun`` costs 0.44 s on this machine (it imports every generated archetype class,
the blueprint API and the viewer client); its native module ``rerun_bindings``, which does
the encoding and the writing, 6 ms. A one-minute ``ftlog analyze`` took 1.3 s in all, and
every worker of ``ftlog batch`` paid the import again. ftlog logs a dozen archetypes, so it
builds their Arrow components itself: the same arrays and component descriptors as rerun's
own SDK makes of the same data (``tests/export/test_rrd.py`` captures both at the native boundary
and compares them call by call), handed to the same native functions. Both come from one
wheel, ``rerun-sdk``, whose version pyproject pins to the minor release this was checked on.

Times are int64 nanoseconds since the epoch on the timeline :data:`TIMELINE`, sent as they
are (rerun's SDK rounds seconds given as floats to about 0.2 µs at today's epoch).
"""

from __future__ import annotations

import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from ftlog.errors import ExportError

TIMELINE = "time"
FLUSH_BYTES = 16 << 20  # rerun encodes on its own threads: wait for it after this much data
_F32 = pa.field("item", pa.float32(), nullable=False)
VEC3 = pa.list_(_F32, 3)
VEC4 = pa.list_(_F32, 4)
STRIP = pa.list_(pa.field("item", VEC3, nullable=False))

# (archetype, field) -> component type, as rerun's generated archetypes declare them
COMPONENT_TYPES = {
    ("Arrows3D", "colors"): "Color",
    ("Arrows3D", "labels"): "Text",
    ("Arrows3D", "origins"): "Position3D",
    ("Arrows3D", "radii"): "Radius",
    ("Arrows3D", "vectors"): "Vector3D",
    ("Boxes3D", "centers"): "Translation3D",
    ("Boxes3D", "half_sizes"): "HalfSize3D",
    ("Boxes3D", "quaternions"): "RotationQuat",
    ("Cylinders3D", "centers"): "Translation3D",
    ("Cylinders3D", "lengths"): "Length",
    ("Cylinders3D", "quaternions"): "RotationQuat",
    ("Cylinders3D", "radii"): "Radius",
    ("Ellipsoids3D", "centers"): "Translation3D",
    ("Ellipsoids3D", "colors"): "Color",
    ("Ellipsoids3D", "half_sizes"): "HalfSize3D",
    ("LineStrips3D", "colors"): "Color",
    ("LineStrips3D", "radii"): "Radius",
    ("Mesh3D", "albedo_factor"): "AlbedoFactor",
    ("Mesh3D", "triangle_indices"): "TriangleIndices",
    ("Mesh3D", "vertex_normals"): "Vector3D",
    ("Mesh3D", "vertex_positions"): "Position3D",
    ("LineStrips3D", "strips"): "LineStrip3D",
    ("Points3D", "colors"): "Color",
    ("Points3D", "positions"): "Position3D",
    ("Points3D", "radii"): "Radius",
    ("Scalars", "scalars"): "Scalar",
    ("SeriesLines", "names"): "Name",
    ("TextLog", "level"): "TextLogLevel",
    ("TextLog", "text"): "Text",
    ("Transform3D", "quaternion"): "RotationQuat",
    ("Transform3D", "translation"): "Translation3D",
}

_ROTATION_AXIS_ANGLE = pa.struct(
    [pa.field("axis", pa.list_(_F32, 3), nullable=False), pa.field("angle", pa.float32(), False)]
)
_COLOR, _RADIUS, _TEXT, _SHOW, _CLASS = (
    ("Color", pa.uint32()),
    ("Radius", pa.float32()),
    ("Text", pa.string()),
    ("ShowLabels", pa.bool_()),
    ("ClassId", pa.uint16()),
)
#: every field of the archetypes ftlog clears, (field, component type, Arrow type), as the
#: SDK's ``Archetype.cleared()`` logs them: each an empty array, so that a latest-at query
#: (the viewer's, the dataframe API's) finds nothing there from that time on
CLEARED: dict[str, tuple[tuple[str, str, pa.DataType], ...]] = {
    "Arrows3D": (
        ("vectors", "Vector3D", VEC3),
        ("origins", "Position3D", VEC3),
        ("radii", *_RADIUS),
        ("colors", *_COLOR),
        ("labels", *_TEXT),
        ("show_labels", *_SHOW),
        ("class_ids", *_CLASS),
    ),
    "LineStrips3D": (
        ("strips", "LineStrip3D", STRIP),
        ("radii", *_RADIUS),
        ("colors", *_COLOR),
        ("labels", *_TEXT),
        ("show_labels", *_SHOW),
        ("class_ids", *_CLASS),
    ),
    "Ellipsoids3D": (
        ("half_sizes", "HalfSize3D", VEC3),
        ("centers", "Translation3D", VEC3),
        ("rotation_axis_angles", "RotationAxisAngle", _ROTATION_AXIS_ANGLE),
        ("quaternions", "RotationQuat", VEC4),
        ("colors", *_COLOR),
        ("line_radii", *_RADIUS),
        ("fill_mode", "FillMode", pa.uint8()),
        ("labels", *_TEXT),
        ("show_labels", *_SHOW),
        ("class_ids", *_CLASS),
    ),
}


def vec(x: NDArray[np.floating[Any]] | Sequence[Sequence[float]], size: int = 3) -> pa.Array:
    """Rows of ``x`` (M, size) as rerun's fixed-size float32 vectors."""
    flat = np.ascontiguousarray(np.asarray(x, np.float64).reshape(-1, size), np.float32).ravel()
    return pa.FixedSizeListArray.from_arrays(pa.array(flat), type=pa.list_(_F32, size))


def floats(x: Sequence[float] | NDArray[np.floating[Any]]) -> pa.Array:
    """Per-instance float32 values (radii, lengths)."""
    return pa.array(np.asarray(x, np.float32).ravel())


def strips(segments: Sequence[NDArray[np.floating[Any]]]) -> pa.Array:
    """Line strips, each (k, 3) points."""
    pts = [np.asarray(s, np.float64).reshape(-1, 3) for s in segments]
    offsets = np.concatenate(([0], np.cumsum([len(p) for p in pts]))).astype(np.int32)
    values = vec(np.concatenate(pts) if pts else np.zeros((0, 3)))
    return pa.ListArray.from_arrays(pa.array(offsets), values, type=STRIP)


def triangles(index: NDArray[np.integer[Any]]) -> pa.Array:
    """Triangle vertex indices (T, 3) as rerun's ``TriangleIndices``."""
    flat = np.ascontiguousarray(np.asarray(index).reshape(-1, 3), np.uint32).ravel()
    item = pa.field("item", pa.uint32(), nullable=False)
    return pa.FixedSizeListArray.from_arrays(pa.array(flat), type=pa.list_(item, 3))


def rgba(color: Sequence[int]) -> pa.Array:
    """One 8-bit RGBA colour as rerun packs it (``0xRRGGBBAA``)."""
    r, g, b, a = (int(c) & 0xFF for c in color)
    return pa.array([(r << 24) | (g << 16) | (b << 8) | a], pa.uint32())


def column(values: pa.Array, per_row: int = 1) -> pa.Array:
    """``values`` as a column of rows of ``per_row`` instances each (send_columns' layout)."""
    n = len(values) // per_row
    offsets = pa.array(np.arange(0, n * per_row + 1, per_row, dtype=np.int32))
    return pa.ListArray.from_arrays(offsets, values)


#: The recording's default layout: the 3D view of the robot with the contacts beside the
#: |F| series with its levels, the external, measured and predicted wrench and the event
#: log. (view name, class, origin, contents); uuids fixed so that every recording is alike.
VIEWS = (
    ("robot and contacts", "3D", "/", ("/robot/**", "/contact/**")),
    (
        "|F_ext| and levels",
        "TimeSeries",
        "/",
        ("/wrench/external/norm", "/wrench/external/held", "/wrench/threshold/**"),
    ),
    ("external wrench", "TimeSeries", "/", ("/wrench/external",)),
    ("measured wrench", "TimeSeries", "/", ("/wrench/measured",)),
    ("predicted wrench", "TimeSeries", "/", ("/wrench/predicted",)),
    ("events", "TextLog", "/events", ("/events",)),
)
HORIZONTAL, VERTICAL = 2, 3  # rerun.blueprint.components.ContainerKind
COLLAPSED = 2  # rerun.blueprint.components.PanelState
#: the side panels (the blueprint's tree, the selection) start collapsed, so that the 3D
#: view has the room (each opens from the viewer's top bar)
PANELS = (("blueprint_panel", COLLAPSED), ("selection_panel", COLLAPSED))


def _uuid(k: int) -> str:
    return str(uuid.UUID(int=(0xF71 << 112) | k))


def blueprint_calls() -> list[tuple[str, dict[tuple[str, str, str], pa.Array]]]:
    """The blueprint as (entity, {(component, archetype, component type): array}) calls,
    as rerun's ``create_in_memory_blueprint`` logs them (checked in
    ``tests/export/test_rrd.py``)."""
    bp = "rerun.blueprint"
    out: list[tuple[str, dict[tuple[str, str, str], pa.Array]]] = []
    view_ids = [_uuid(k) for k in range(len(VIEWS))]
    for vid, (name, cls, origin, contents) in zip(view_ids, VIEWS, strict=True):
        out.append(
            (
                f"view/{vid}/ViewContents",
                {
                    (
                        "ViewContents:query",
                        f"{bp}.archetypes.ViewContents",
                        f"{bp}.components.QueryExpression",
                    ): pa.array(list(contents), pa.string())
                },
            )
        )
        out.append(
            (
                f"view/{vid}",
                {
                    (
                        "ViewBlueprint:class_identifier",
                        f"{bp}.archetypes.ViewBlueprint",
                        f"{bp}.components.ViewClass",
                    ): pa.array([cls], pa.string()),
                    (
                        "ViewBlueprint:display_name",
                        f"{bp}.archetypes.ViewBlueprint",
                        "rerun.components.Name",
                    ): pa.array([name], pa.string()),
                    (
                        "ViewBlueprint:space_origin",
                        f"{bp}.archetypes.ViewBlueprint",
                        f"{bp}.components.ViewOrigin",
                    ): pa.array([origin], pa.string()),
                },
            )
        )
    right, root = _uuid(100), _uuid(101)

    def container(cid: str, kind: int, items: list[str], shares: list[float] | None) -> None:
        arch = f"{bp}.archetypes.ContainerBlueprint"
        fields: dict[tuple[str, str, str], pa.Array] = {
            ("ContainerBlueprint:container_kind", arch, f"{bp}.components.ContainerKind"): pa.array(
                [kind], pa.uint8()
            ),
            ("ContainerBlueprint:contents", arch, f"{bp}.components.IncludedContent"): pa.array(
                items, pa.string()
            ),
        }
        if shares is not None:
            fields[("ContainerBlueprint:col_shares", arch, f"{bp}.components.ColumnShare")] = (
                pa.array(shares, pa.float32())
            )
        out.append((f"container/{cid}", fields))

    container(right, VERTICAL, [f"view/{v}" for v in view_ids[1:]], None)
    container(root, HORIZONTAL, [f"view/{view_ids[0]}", f"container/{right}"], [3.0, 2.0])
    root_bytes = pa.array(
        [list(uuid.UUID(root).bytes)], pa.list_(pa.field("item", pa.uint8(), nullable=False), 16)
    )
    out.append(
        (
            "viewport",
            {
                (
                    "ViewportBlueprint:root_container",
                    f"{bp}.archetypes.ViewportBlueprint",
                    f"{bp}.components.RootContainer",
                ): root_bytes
            },
        )
    )
    for panel, state in PANELS:
        arch = f"{bp}.archetypes.PanelBlueprint"
        key = ("PanelBlueprint:state", arch, f"{bp}.components.PanelState")
        out.append((panel, {key: pa.array([state], pa.uint8())}))
    return out


def blueprint_storage(bindings: Any, application_id: str = "ftlog") -> Any:
    """The default blueprint as a native memory storage (for ``save``'s
    ``default_blueprint``), logged as rerun's SDK logs a blueprint."""
    stream = bindings.new_blueprint(
        application_id=application_id,
        make_default=False,
        make_thread_default=False,
        default_enabled=True,
    )
    bindings.set_time_sequence("blueprint", 0, recording=stream)
    for entity, fields in blueprint_calls():
        comps = {
            bindings.ComponentDescriptor(c, archetype=a, component_type=t): arr
            for (c, a, t), arr in fields.items()
        }
        bindings.log_arrow_msg(entity, components=comps, static_=False, recording=stream)
    return bindings.memory_recording(recording=stream)


class NativeSink:
    """A recording ``recording_id`` of application ``ftlog`` saved to ``path``, logged by
    meaning (one method per kind of thing ftlog shows); see the module doc.

    Positions are metres in the entity's frame, quaternions x y z w, times int64 ns."""

    def __init__(self, recording_id: str, path: Path, application_id: str = "ftlog") -> None:
        try:
            import rerun_bindings
        except ImportError:  # pragma: no cover - rerun-sdk is a runtime dependency
            raise ExportError("rerun-sdk is not installed") from None
        self._b = rerun_bindings
        self._rec = rerun_bindings.new_recording(
            application_id=application_id,
            recording_id=recording_id,
            make_default=False,
            make_thread_default=False,
            default_enabled=True,
            send_properties=True,
            batcher_config=None,
        )
        self._b.save(
            path=str(path),
            default_blueprint=blueprint_storage(rerun_bindings, application_id),
            recording=self._rec,
            write_footer=True,
        )
        self._pending = 0  # bytes sent since the last flush

    # the native calls
    def _components(
        self, archetype: str, fields: dict[str, pa.Array], types: dict[str, str] | None = None
    ) -> dict[Any, pa.Array]:
        return {
            self._b.ComponentDescriptor(
                f"{archetype}:{name}",
                archetype=f"rerun.archetypes.{archetype}",
                component_type="rerun.components."
                + (COMPONENT_TYPES[archetype, name] if types is None else types[name]),
            ): arr
            for name, arr in fields.items()
        }

    def _log(
        self,
        entity: str,
        archetype: str,
        fields: dict[str, pa.Array],
        t_ns: int | None,
        types: dict[str, str] | None = None,
    ) -> None:
        if t_ns is not None:
            self._b.set_time_timestamp_nanos_since_epoch(TIMELINE, int(t_ns), recording=self._rec)
        self._b.log_arrow_msg(
            entity,
            components=self._components(archetype, fields, types),
            static_=t_ns is None,
            recording=self._rec,
        )

    def _columns(
        self, entity: str, t_ns: NDArray[np.int64], archetype: str, fields: dict[str, pa.Array]
    ) -> None:
        times = pa.array(np.asarray(t_ns, np.int64).astype("datetime64[ns]"), pa.timestamp("ns"))
        self._b.send_arrow_chunk(
            entity,
            timelines={TIMELINE: times},
            components=self._components(archetype, fields),
            recording=self._rec,
        )
        # a long session's chunks would otherwise queue in rerun's memory faster than its
        # threads write them (an hour at 1 kHz: +0.4 GiB of peak RSS); a one-minute session
        # stays under the limit and never waits
        self._pending += times.nbytes + sum(a.nbytes for a in fields.values())
        if self._pending > FLUSH_BYTES:
            self._b.flush(timeout_sec=1e38, recording=self._rec)
            self._pending = 0

    # what ftlog logs
    def series_names(self, entity: str, names: Sequence[str]) -> None:
        """Static names of the series of a scalar entity (``SeriesLines``)."""
        self._log(entity, "SeriesLines", {"names": pa.array(list(names), pa.string())}, None)

    def scalars(self, entity: str, t_ns: NDArray[np.int64], values: NDArray[np.float64]) -> None:
        """``values`` (N, k): k series sampled at ``t_ns`` (N,)."""
        v = np.asarray(values, np.float64)
        k = 1 if v.ndim == 1 else v.shape[1]
        self._columns(entity, t_ns, "Scalars", {"scalars": column(pa.array(v.ravel()), k)})

    def transforms(
        self,
        entity: str,
        t_ns: NDArray[np.int64],
        translation: NDArray[np.float64],
        quat_xyzw: NDArray[np.float64],
    ) -> None:
        """The entity's pose over time: ``translation`` (N, 3), ``quat_xyzw`` (N, 4)."""
        fields = {"translation": column(vec(translation)), "quaternion": column(vec(quat_xyzw, 4))}
        self._columns(entity, t_ns, "Transform3D", fields)

    def text_log(
        self, entity: str, t_ns: NDArray[np.int64], texts: Sequence[str], level: str
    ) -> None:
        """One text entry per time."""
        fields = {
            "text": column(pa.array(list(texts), pa.string())),
            "level": column(pa.array([level] * len(texts), pa.string())),
        }
        self._columns(entity, t_ns, "TextLog", fields)

    def line_strips(
        self,
        entity: str,
        segments: Sequence[NDArray[np.float64]],
        radius: float,
        t_ns: int | None = None,
        color: Sequence[int] | None = None,
    ) -> None:
        """Line strips (each (k, 3)) of one ``radius`` and, when given, one 8-bit RGBA
        ``color``; static unless ``t_ns`` is given."""
        fields = {"strips": strips(segments), "radii": floats([radius])}
        if color is not None:
            fields["colors"] = rgba(color)
        self._log(entity, "LineStrips3D", fields, t_ns)

    def box(
        self,
        entity: str,
        center: NDArray[np.float64],
        half_size: NDArray[np.float64],
        quat_xyzw: NDArray[np.float64],
    ) -> None:
        """A static box."""
        fields = {
            "half_sizes": vec(half_size),
            "centers": vec(center),
            "quaternions": vec(quat_xyzw, 4),
        }
        self._log(entity, "Boxes3D", fields, None)

    def ellipsoid(
        self,
        entity: str,
        center: NDArray[np.float64],
        half_sizes: NDArray[np.float64],
        t_ns: int | None = None,
        color: Sequence[int] | None = None,
    ) -> None:
        """An ellipsoid (a sphere: three equal half sizes), static or at time ``t_ns``, of
        one 8-bit RGBA ``color`` when given."""
        fields = {"half_sizes": vec(half_sizes), "centers": vec(center)}
        if color is not None:
            fields["colors"] = rgba(color)
        self._log(entity, "Ellipsoids3D", fields, t_ns)

    def cylinder(
        self,
        entity: str,
        length: float,
        radius: float,
        center: NDArray[np.float64],
        quat_xyzw: NDArray[np.float64],
    ) -> None:
        """A static cylinder along its local z."""
        fields = {
            "lengths": floats([length]),
            "radii": floats([radius]),
            "centers": vec(center),
            "quaternions": vec(quat_xyzw, 4),
        }
        self._log(entity, "Cylinders3D", fields, None)

    def mesh(
        self,
        entity: str,
        vertices: NDArray[np.float64],
        index: NDArray[np.integer[Any]],
        normals: NDArray[np.float64],
        color: Sequence[int],
    ) -> None:
        """A static triangle mesh: ``vertices`` (V, 3), ``index`` (T, 3), ``normals`` (V, 3),
        one 8-bit RGBA ``color``."""
        fields = {
            "vertex_positions": vec(vertices),
            "triangle_indices": triangles(index),
            "vertex_normals": vec(normals),
            "albedo_factor": rgba(color),
        }
        self._log(entity, "Mesh3D", fields, None)

    def arrow(
        self,
        entity: str,
        t_ns: int,
        origin: NDArray[np.float64],
        vector: NDArray[np.float64],
        label: str | None,
        color: Sequence[int],
        radius: float,
    ) -> None:
        """An arrow at time ``t_ns`` of one 8-bit RGBA ``color`` and ``radius``, with a
        ``label`` when given."""
        fields = {
            "vectors": vec(vector),
            "origins": vec(origin),
            "radii": floats([radius]),
            "colors": rgba(color),
        }
        if label is not None:
            fields["labels"] = pa.array([label], pa.string())
        self._log(entity, "Arrows3D", fields, t_ns)

    def points(
        self,
        entity: str,
        t_ns: int,
        positions: NDArray[np.float64],
        radius: float,
        color: Sequence[int],
    ) -> None:
        """Points ``positions`` (M, 3) at time ``t_ns``, of one ``radius`` and one 8-bit RGBA
        ``color``."""
        fields = {"positions": vec(positions), "radii": floats([radius]), "colors": rgba(color)}
        self._log(entity, "Points3D", fields, t_ns)

    def clear(self, entity: str, archetype: str, t_ns: int) -> None:
        """Nothing of ``archetype`` (one of :data:`CLEARED`) at ``entity`` from ``t_ns`` on."""
        spec = CLEARED[archetype]
        fields = {name: pa.array([], typ) for name, _, typ in spec}
        self._log(entity, archetype, fields, t_ns, {name: ct for name, ct, _ in spec})

    def close(self) -> None:
        """Flush everything to the file and end the stream."""
        self._b.flush(timeout_sec=1e38, recording=self._rec)
        self._b.disconnect(recording=self._rec)
