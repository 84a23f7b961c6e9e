"""The visual geometry of the true robot: the nominal visuals moved and stretched like the
perturbed links (for the viewer; the dynamics are in :mod:`notc_pin.models.perturbation`)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from notc_pin.models.perturbation import Perturbation, _link_joint
from notc_pin.models.urdf import _frame_parent_joint


def link_axis(model: pin.Model, joint: int) -> np.ndarray | None:
    """Unit vector along the link moved by ``joint``, in that joint's frame, or None.

    The link points from its joint's origin to its farthest child joint; a link without child
    joints (the last one) points to the farthest frame fixed to it (a tool, a sub-link). None
    when there is no such point at a distance (> 1e-9 m).
    """
    points = [
        np.asarray(model.jointPlacements[jj].translation)
        for jj in range(1, model.njoints)
        if model.parents[jj] == joint
    ]
    if not points:
        points = [
            np.asarray(f.placement.translation)
            for f in model.frames
            if _frame_parent_joint(f) == joint and f.type != pin.FrameType.JOINT
        ]
    if not points:
        return None
    far = max(points, key=lambda p: float(np.linalg.norm(p)))
    n = float(np.linalg.norm(far))
    return far / n if n > 1e-9 else None


def _stretched_shape(geom, f: np.ndarray):
    """A new Coal primitive stretched by the per-axis factors ``f`` [-], or None if not one."""
    import coal

    radial = math.sqrt(f[0] * f[1]) if abs(f[0] - f[1]) < 1e-9 else 1.0
    if isinstance(geom, coal.Capsule):
        return coal.Capsule(geom.radius * radial, 2.0 * geom.halfLength * f[2])
    if isinstance(geom, coal.Cylinder):
        return coal.Cylinder(geom.radius * radial, 2.0 * geom.halfLength * f[2])
    if isinstance(geom, coal.Cone):
        return coal.Cone(geom.radius * radial, 2.0 * geom.halfLength * f[2])
    if isinstance(geom, coal.Box):
        return coal.Box(2.0 * np.asarray(geom.halfSide) * f)
    if isinstance(geom, coal.Ellipsoid):
        return coal.Ellipsoid(*(np.asarray(geom.radii) * f))
    if isinstance(geom, coal.Sphere):
        if np.ptp(f) < 1e-9:
            return coal.Sphere(geom.radius * f[0])
        return coal.Ellipsoid(*(geom.radius * f))
    return None


def perturb_visual_model(
    visual_model: pin.GeometryModel, nominal_model: pin.Model, perturbation: Perturbation
) -> pin.GeometryModel:
    """The visual geometry of the true robot: a deep copy of ``visual_model`` changed like the links.

    For every perturbed link with ``length_scale`` s != 1, and every geometry moved by that link's
    joint (``parentJoint``):

    - its placement translation [m] in the joint frame is multiplied by s, as
      :func:`apply_perturbation` does for the child joints and frames the link carries, so the
      shapes stay where the true link's parts are;
    - a geometry of the link itself (``parentFrame`` is the link's body frame; parts fixed to the
      link through a fixed joint, such as a tool, are only moved) is also stretched by s along the
      link's axis (:func:`link_axis`), other directions unchanged. In the geometry's own frame,
      with e the link axis expressed there, the per-axis factors are f_i = 1 + (s - 1) e_i^2:
      exact when the link axis is along one of the geometry's axes (as for the URDF cylinders of
      the paper arm, whose length 0.25 m / 0.15 m becomes 0.35 m / 0.30 m), the diagonal of the
      stretch otherwise. A link without an axis is scaled by s in all directions.
      Meshes get ``meshScale`` multiplied by f. Primitives are replaced by a new shape: boxes and
      ellipsoids scale their sides/radii by f; cylinders, capsules and cones scale their length by
      f_z and keep their radius unless the stretch is the same in x and y; a sphere stretched
      unevenly becomes an ellipsoid.

    Masses and inertias do not appear here: see :func:`apply_perturbation` for the true dynamics.
    Raises ConfigError if the perturbation names a link that is not in ``nominal_model``.
    """
    out = visual_model.clone()
    for link, lp in perturbation.links:
        s = lp.length_scale
        j = _link_joint(nominal_model, link)
        if s == 1.0:
            continue
        body = nominal_model.getFrameId(link)
        axis = link_axis(nominal_model, j)
        for gid in range(out.ngeoms):
            g = out.geometryObjects[gid]
            if g.parentJoint != j:
                continue
            M = g.placement
            g.placement = pin.SE3(M.rotation, np.asarray(M.translation) * s)
            if g.parentFrame == body:
                if axis is None:
                    f = np.full(3, s)
                else:
                    e = np.asarray(M.rotation).T @ axis
                    f = 1.0 + (s - 1.0) * e * e
                shape = _stretched_shape(g.geometry, f)
                if shape is not None:
                    g.geometry = shape
                else:
                    g.meshScale = np.asarray(g.meshScale) * f
            out.geometryObjects[gid] = g
    return out
