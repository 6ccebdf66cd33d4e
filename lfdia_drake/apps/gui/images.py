"""Images in the Meshcat page: the verification views of Chapter 6 as panels in the scene.

Meshcat has no image widget, so a PNG becomes the texture of an unlit,
double-sided glTF quad (``KHR_materials_unlit``) standing in the scene,
turned to face the camera's side. The glTF file embeds the PNG as a data
URI and is written next to it.
"""

from __future__ import annotations

import base64
import json
import math
from pathlib import Path

import numpy as np

from lfdia_drake.common.atomic_io import atomic_write_text

ROOT = "/guidance/views"


def quad_gltf(png: bytes, width_m: float, height_m: float) -> str:
    """glTF 2.0 text of a ``width_m`` x ``height_m`` quad textured with ``png``.

    In glTF's y-up frame the quad spans x in [0, w], y in [0, h] and faces
    +z; Drake's glTF reader turns y-up into z-up, so in the object frame the
    quad stands in the x-z plane facing -y.
    """
    pos = np.array([[0, 0, 0], [width_m, 0, 0], [width_m, height_m, 0], [0, height_m, 0]], np.float32)
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)
    idx = np.array([0, 1, 2, 0, 2, 3], np.uint16)
    buf = pos.tobytes() + uv.tobytes() + idx.tobytes()
    gltf = {
        "asset": {"version": "2.0", "generator": "lfdia_drake.apps.gui.images"},
        "extensionsUsed": ["KHR_materials_unlit"], "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "material": 0}]}],
        "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "metallicFactor": 0.0},
                       "doubleSided": True, "extensions": {"KHR_materials_unlit": {}}}],
        "textures": [{"source": 0}],
        "images": [{"uri": "data:image/png;base64," + base64.b64encode(png).decode("ascii")}],
        "buffers": [{"byteLength": len(buf),
                     "uri": "data:application/octet-stream;base64," + base64.b64encode(buf).decode("ascii")}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48}, {"buffer": 0, "byteOffset": 48, "byteLength": 32},
                        {"buffer": 0, "byteOffset": 80, "byteLength": 12}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0.0, 0.0, 0.0],
             "max": [float(width_m), float(height_m), 0.0]},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"}],
    }
    return json.dumps(gltf)


def png_size(png: bytes) -> tuple:
    """(width, height) in px from a PNG header."""
    if png[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("not a PNG file")
    return int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")


def show_images(meshcat, pngs, *, p_WL, facing, height_m: float = 0.35, gap_m: float = 0.03) -> list:
    """Show PNG files side by side as panels; returns ``(path, corners (4, 3) m)`` per panel.

    ``p_WL`` (3,) m is the lower-left corner of the row; ``facing`` (3,)
    is the horizontal direction the panels face (towards the viewer). The
    previous panels are removed.
    """
    from pydrake.geometry import Mesh, Rgba
    from pydrake.math import RigidTransform, RotationMatrix

    meshcat.Delete(ROOT)
    d = np.asarray(facing, float)
    theta = math.atan2(d[0], -d[1])  # Rz(theta) turns the quad's normal -y onto facing
    R = RotationMatrix.MakeZRotation(theta)
    along = R.matrix()[:, 0]
    corner = np.asarray(p_WL, float)
    paths = []
    for k, png_path in enumerate(pngs):
        png_path = Path(png_path)
        png = png_path.read_bytes()
        w_px, h_px = png_size(png)
        width = height_m * w_px / h_px
        gltf = atomic_write_text(png_path.with_suffix(".gltf"), quad_gltf(png, width, height_m))
        path = f"{ROOT}/{k}_{png_path.stem}"
        meshcat.SetObject(path, Mesh(str(gltf)), Rgba(1, 1, 1, 1))
        meshcat.SetTransform(path, RigidTransform(R, corner))
        up = np.array([0.0, 0.0, height_m])
        paths.append((path, np.array([corner, corner + width * along, corner + width * along + up, corner + up])))
        corner = corner + (width + gap_m) * along
    return paths
