"""Reusable sub-graphs: functions that add elements and bonds to a BondGraph and return a handle."""

from .contact import SphereContact, add_sphere_contact
from .rigid_body import RigidBody, add_rigid_body, quaternion_matrix, skew

__all__ = ["RigidBody", "add_rigid_body", "quaternion_matrix", "skew", "SphereContact", "add_sphere_contact"]
