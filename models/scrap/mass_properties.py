"""Mass properties of closed triangle meshes (divergence theorem) and of assemblies of them.

Each triangle (a, b, c) of a closed, outward-wound mesh spans a signed tetrahedron with the
origin. Summing the tetrahedra's volume, first and second moments gives the exact mass
properties of the polyhedron.
"""

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class MassProperties:
    """Mass, centre of mass and rotational inertia of a rigid part."""

    # Mass [kg].
    mass: float
    # Centre of mass, shape (3,) [m], in the frame of the mesh vertices.
    center_of_mass: np.ndarray
    # Rotational inertia about the centre of mass, shape (3, 3) [kg m^2], same axes.
    inertia_about_com: np.ndarray


def ComputeMeshMassProperties(
    vertices: np.ndarray, faces: np.ndarray, density: float
) -> MassProperties:
    """Mass properties of the solid bounded by a closed, outward-wound triangle mesh.

    Args:
        vertices: Vertex positions, shape (N, 3) [m].
        faces: Triangles as vertex indices, shape (M, 3), counter-clockwise seen from outside.
        density: Uniform density [kg/m^3].

    Raises:
        ValueError: If the enclosed volume is not positive (open or inward-wound mesh).
    """
    vertices = np.asarray(vertices, dtype=float)
    corners = vertices[np.asarray(faces)]
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    six_volumes = np.einsum("ij,ij->i", a, np.cross(b, c))
    volume = six_volumes.sum() / 6.0
    if not volume > 0.0:
        raise ValueError(f"mesh encloses a non-positive volume ({float(volume):.3g} m^3)")
    corner_sums = a + b + c
    first_moment = (six_volumes[:, None] * corner_sums).sum(axis=0) / 24.0
    center_of_mass = first_moment / volume
    # Integral of x x^T over each tetrahedron (0, a, b, c): det / 120 * (sum of outer products
    # of the vertices + outer product of their sum).
    second_moment = (
        np.einsum("i,ij,ik->jk", six_volumes, a, a)
        + np.einsum("i,ij,ik->jk", six_volumes, b, b)
        + np.einsum("i,ij,ik->jk", six_volumes, c, c)
        + np.einsum("i,ij,ik->jk", six_volumes, corner_sums, corner_sums)
    ) / 120.0
    mass = density * volume
    central_second_moment = density * second_moment - mass * np.outer(
        center_of_mass, center_of_mass
    )
    inertia = np.trace(central_second_moment) * np.eye(3) - central_second_moment
    return MassProperties(
        mass=float(mass),
        center_of_mass=center_of_mass,
        inertia_about_com=0.5 * (inertia + inertia.T),
    )


def CombineMassProperties(parts: list[MassProperties]) -> MassProperties:
    """Mass properties of a rigid assembly of parts given in one common frame."""
    total_mass = sum(part.mass for part in parts)
    center_of_mass = sum(part.mass * part.center_of_mass for part in parts) / total_mass
    inertia = np.zeros((3, 3))
    for part in parts:
        offset = part.center_of_mass - center_of_mass
        inertia += part.inertia_about_com + part.mass * (
            np.dot(offset, offset) * np.eye(3) - np.outer(offset, offset)
        )
    return MassProperties(
        mass=float(total_mass), center_of_mass=center_of_mass, inertia_about_com=inertia
    )


def PrincipalAxes(inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Principal moments (ascending) and a proper rotation whose columns are the axes.

    The first axis has the smallest moment, i.e. it is the long axis of an elongated body. Axis
    signs are fixed (largest component positive, third axis = first x second) so the result does
    not depend on the eigen-solver's sign choice.
    """
    moments, axes = np.linalg.eigh(0.5 * (inertia + inertia.T))
    for column in range(2):
        largest = np.argmax(np.abs(axes[:, column]))
        if axes[largest, column] < 0.0:
            axes[:, column] = -axes[:, column]
    axes[:, 2] = np.cross(axes[:, 0], axes[:, 1])
    return moments, axes
