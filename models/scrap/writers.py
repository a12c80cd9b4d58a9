"""Writers of the files of a piece: PNG texture, OBJ/MTL meshes and the SDFormat model.

Everything is written deterministically (no time stamps, no absolute paths, fixed float format)
so the same piece always produces byte-identical files.
"""

import dataclasses
import pathlib
import struct
import zlib
from xml.sax.saxutils import escape

import numpy as np

from models.scrap.hulls import HullMesh
from models.scrap.mesh import TriangleMesh


def _Float(value: float) -> str:
    """Mesh-precision float text (nanometre resolution on a metre scale)."""
    return f"{float(value):.9g}"


def _Exact(value: float) -> str:
    """Float text that parses back to exactly the same double."""
    return repr(float(value))


def _Rows(prefix: str, rows: np.ndarray) -> list[str]:
    return [prefix + " " + " ".join(_Float(value) for value in row) for row in rows]


def WritePng(path: pathlib.Path, image: np.ndarray) -> None:
    """Writes an 8-bit RGB image, shape (height, width, 3), as a PNG file."""
    height, width, _ = image.shape
    rows = np.concatenate(
        [np.zeros((height, 1), dtype=np.uint8), image.astype(np.uint8).reshape(height, -1)], axis=1
    )

    def Chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + Chunk(b"IHDR", header)
        + Chunk(b"IDAT", zlib.compress(rows.tobytes(), 9))
        + Chunk(b"IEND", b"")
    )


def WriteMtl(path: pathlib.Path, material_name: str, texture_file_name: str) -> None:
    """Writes a one-material MTL file whose diffuse colour comes from the texture."""
    path.write_text(
        "# scrapsort scrap piece material\n"
        f"newmtl {material_name}\n"
        "Ka 0 0 0\n"
        "Kd 1 1 1\n"
        "Ks 0.25 0.25 0.25\n"
        "Ns 40\n"
        "d 1\n"
        "illum 2\n"
        f"map_Kd {texture_file_name}\n"
    )


def WriteVisualObj(
    path: pathlib.Path, mesh: TriangleMesh, mtl_file_name: str, material_name: str
) -> None:
    """Writes a textured OBJ with vertex normals and UVs referencing one MTL material."""
    faces = mesh.faces + 1
    lines = [
        "# scrapsort scrap piece visual mesh",
        f"mtllib {mtl_file_name}",
        f"o {material_name}",
        *_Rows("v", mesh.vertices),
        *_Rows("vt", mesh.uvs),
        *_Rows("vn", mesh.normals),
        f"usemtl {material_name}",
        *(f"f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}" for a, b, c in faces),
    ]
    path.write_text("\n".join(lines) + "\n")


def WriteHullObj(path: pathlib.Path, hull: HullMesh) -> None:
    """Writes a convex collision hull as an untextured OBJ with flat face normals.

    Drake's convex collision shapes ignore the normals; they let the hull be shown as a visual.
    """
    corners = hull.vertices[hull.faces]
    face_normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    face_normals /= np.linalg.norm(face_normals, axis=1, keepdims=True)
    lines = [
        "# scrapsort scrap piece convex collision hull",
        "o hull",
        *_Rows("v", hull.vertices),
        *_Rows("vn", face_normals),
        *(
            f"f {a}//{normal} {b}//{normal} {c}//{normal}"
            for normal, (a, b, c) in enumerate(hull.faces + 1, start=1)
        ),
    ]
    path.write_text("\n".join(lines) + "\n")


@dataclasses.dataclass(frozen=True)
class SdfContents:
    """What goes into the SDFormat file of a piece."""

    # Model name.
    model_name: str
    # Mass [kg].
    mass: float
    # Rotational inertia about the body origin (= centre of mass), shape (3, 3) [kg m^2].
    inertia: np.ndarray
    # (visual name, OBJ file name) pairs.
    visuals: tuple[tuple[str, str], ...]
    # OBJ file names of the convex collision hulls.
    collisions: tuple[str, ...]
    # Coulomb friction (static and dynamic).
    friction: float
    # Hunt-Crossley dissipation [s/m]; negative leaves it out.
    hunt_crossley_dissipation: float
    # Point contact stiffness [N/m]; negative leaves it out (Drake then derives a default).
    point_contact_stiffness: float = -1.0
    # Compliant hydroelastic modulus [Pa] of the hulls; zero or negative leaves them point-only.
    hydroelastic_modulus: float = -1.0
    # Per hull (same order as ``collisions``): whether it is rigid hydroelastic instead.
    rigid_hulls: tuple[bool, ...] = ()
    # Hydroelastic margin [m] of the compliant hulls; zero leaves it out.
    hydroelastic_margin: float = 0.0


# Collision names of rigid hydroelastic hulls start with this (the station filters their pairs).
RIGID_HULL_PREFIX = "rigid_"


def _HydroelasticLines(modulus: float, rigid: bool, margin: float) -> list[str]:
    """The hydroelastic declaration of one hull (none if the modulus is not positive)."""
    if modulus <= 0.0:
        return []
    if rigid:
        return ["          <drake:rigid_hydroelastic/>"]
    lines = [
        "          <drake:compliant_hydroelastic/>",
        f"          <drake:hydroelastic_modulus>{_Float(modulus)}</drake:hydroelastic_modulus>",
    ]
    if margin > 0.0:
        lines.append(
            f"          <drake:hydroelastic_margin>{_Float(margin)}</drake:hydroelastic_margin>")
    return lines


def WriteSdf(path: pathlib.Path, contents: SdfContents) -> None:
    """Writes the SDFormat 1.9 model: one link "body" with inertia, visuals and convex hulls."""
    inertia = contents.inertia
    inertia_entries = {
        "ixx": inertia[0, 0],
        "ixy": inertia[0, 1],
        "ixz": inertia[0, 2],
        "iyy": inertia[1, 1],
        "iyz": inertia[1, 2],
        "izz": inertia[2, 2],
    }
    proximity = [
        "        <drake:proximity_properties>",
        f"          <drake:mu_dynamic>{_Float(contents.friction)}</drake:mu_dynamic>",
        f"          <drake:mu_static>{_Float(contents.friction)}</drake:mu_static>",
    ]
    if contents.hunt_crossley_dissipation >= 0.0:
        dissipation = _Float(contents.hunt_crossley_dissipation)
        proximity.append(
            f"          <drake:hunt_crossley_dissipation>{dissipation}"
            "</drake:hunt_crossley_dissipation>"
        )
    if contents.point_contact_stiffness >= 0.0:
        stiffness = _Float(contents.point_contact_stiffness)
        proximity.append(
            f"          <drake:point_contact_stiffness>{stiffness}"
            "</drake:point_contact_stiffness>"
        )
    closing = "        </drake:proximity_properties>"
    lines = [
        '<?xml version="1.0"?>',
        '<sdf version="1.9" xmlns:drake="http://drake.mit.edu">',
        f'  <model name="{escape(contents.model_name)}">',
        '    <link name="body">',
        "      <inertial>",
        "        <pose>0 0 0 0 0 0</pose>",
        f"        <mass>{_Exact(contents.mass)}</mass>",
        "        <inertia>",
        *(f"          <{key}>{_Exact(value)}</{key}>" for key, value in inertia_entries.items()),
        "        </inertia>",
        "      </inertial>",
    ]
    for visual_name, file_name in contents.visuals:
        lines += [
            f'      <visual name="{escape(visual_name)}">',
            f"        <geometry><mesh><uri>{escape(file_name)}</uri></mesh></geometry>",
            "      </visual>",
        ]
    for index, file_name in enumerate(contents.collisions):
        rigid = index < len(contents.rigid_hulls) and contents.rigid_hulls[index]
        lines += [
            f'      <collision name="{RIGID_HULL_PREFIX if rigid else ""}collision_{index}">',
            "        <geometry>",
            "          <mesh>",
            f"            <uri>{escape(file_name)}</uri>",
            "            <drake:declare_convex/>",
            "          </mesh>",
            "        </geometry>",
            *proximity,
            *_HydroelasticLines(contents.hydroelastic_modulus, rigid,
                                contents.hydroelastic_margin),
            closing,
            "      </collision>",
        ]
    lines += ["    </link>", "  </model>", "</sdf>"]
    path.write_text("\n".join(lines) + "\n")
